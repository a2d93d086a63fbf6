# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Shared fixtures of the pam_actuator test suite, its hypothesis profiles and its markers' check.

The core fixtures build the core's objects from the one parameter spec, so that tests exercise
the defaults a user gets.  The run has one ROS domain of its own, on this host only (set
in the environment at its start), and the ROS fixtures give private rclpy contexts on it.

Hypothesis profiles (``HYPOTHESIS_PROFILE``): ``ci``, the default, draws the same examples on
every run (``derandomize``) and keeps no example database, so that a run passes or fails on the
code alone; ``random`` draws new examples on each run, for a developer looking for trouble;
``thorough`` is a long random search for a quiet machine.  None has a deadline: this machine is
shared and loaded, and a deadline would make timing, not behaviour, fail a test.

Every test has a time limit (pytest-timeout, ``timeout`` in setup.cfg); a test blocked where
the limit's signal cannot reach ends the run, with every thread's stack, a minute later.

The markers ``ros`` (rclpy in the pytest process) and ``process`` (node processes started) are
checked while the tests run: a test that initialises an rclpy Context without ``ros``, or starts
a command line that :func:`helpers.starts_nodes` recognises without ``process``, fails and says
which marker it lacks (``test_markers.py`` shows it on deliberately unmarked tests).
"""

from __future__ import annotations

import faulthandler
import functools
import os
import random
import sys
import threading
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings as hypothesis_settings

from helpers import ros_context as ros_context_on, starts_nodes
from pam_actuator.core.allocator import Allocator
from pam_actuator.core.geometry import Geometry
from pam_actuator.core.mas40 import mas40_params
from pam_actuator.core.model import MuscleModel
from pam_actuator.core.params import Settings

pytest_plugins = ('pytester',)

hypothesis_settings.register_profile(
    'ci', deadline=None, max_examples=150, derandomize=True, database=None,
    suppress_health_check=[HealthCheck.too_slow])
hypothesis_settings.register_profile(
    'random', hypothesis_settings.get_profile('ci'), derandomize=False)
hypothesis_settings.register_profile(
    'thorough', hypothesis_settings.get_profile('random'), max_examples=3000)
hypothesis_settings.load_profile(os.environ.get('HYPOTHESIS_PROFILE', 'ci'))

#: The repository root (the folder holding package.xml).
REPO_ROOT = Path(__file__).resolve().parent.parent
#: ROS domains the test runs choose from (one per pytest process): 1-101, whose DDS ports stay
#: below Linux's ephemeral range, and not 0, where a developer's own nodes run.
ROS_DOMAINS = range(1, 102)


# --- the markers' check -------------------------------------------------------------------------

#: What a running test did that needs a marker it lacks: (marker, what) per test.
_UNMARKED = pytest.StashKey[list]()
_running: list[pytest.Item] = []


def _note(marker: str, what: str) -> None:
    """Note ``what`` against the running test when it lacks ``marker``."""
    if _running and _running[-1].get_closest_marker(marker) is None:
        _running[-1].stash.setdefault(_UNMARKED, []).append((marker, what))


def _audit(event: str, args: tuple) -> None:
    # an audit hook sees every process start, however the code under test makes it
    if event == 'subprocess.Popen' and _running:
        argv = args[1]
        argv = [argv] if isinstance(argv, (str, bytes, os.PathLike)) else list(argv)
        if starts_nodes(argv):
            _note('process', f'starts nodes: {" ".join(os.fsdecode(a) for a in argv)[:160]}')


def _watch_rclpy() -> None:
    """Note every rclpy Context initialised in this process (``rclpy.init`` goes through it)."""
    try:
        from rclpy.context import Context
    except ImportError:
        return
    init = Context.init

    @functools.wraps(init)
    def noted_init(self, *args, **kwargs):
        _note('ros', 'initialises an rclpy Context in the pytest process')
        return init(self, *args, **kwargs)

    Context.init = noted_init


sys.addaudithook(_audit)
_watch_rclpy()


# --- the timeout's backstop ---------------------------------------------------------------------

#: Seconds past a test's timeout after which the whole run ends, every thread's stack printed.
#: pytest-timeout's SIGALRM fails a test that loops in Python or waits for a child, and the run
#: goes on; it cannot reach a wait blocked in rclpy's C code (a spin without a timeout), which
#: would otherwise hang the run until CI gives up.
BACKSTOP_S = 60.0


def _timeout_s(item: pytest.Item) -> float:
    """The item's pytest-timeout limit, s (marker, then ``--timeout``, then setup.cfg; 0: off)."""
    marker = item.get_closest_marker('timeout')
    if marker is not None and (marker.args or 'timeout' in marker.kwargs):
        return float(marker.args[0] if marker.args else marker.kwargs['timeout'])
    try:
        value = item.config.getoption('timeout') or item.config.getini('timeout')
    except ValueError:                          # pytest-timeout is not installed
        return 0.0
    return float(value or 0.0)


def _end_the_run(item: pytest.Item, limit_s: float) -> None:
    capture = item.config.pluginmanager.getplugin('capturemanager')
    if capture is not None:
        capture.suspend_global_capture(in_=True)
    sys.stderr.write(f'\n{item.nodeid}: still running {BACKSTOP_S:g} s after its timeout of '
                     f'{limit_s:g} s, where SIGALRM cannot reach; ending the run. Threads:\n')
    sys.stderr.flush()
    faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
    sys.stderr.flush()
    os._exit(1)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem):
    """Keep the running test where the checks can find it (setup, call and teardown), and
    start the timeout's backstop."""
    _running.append(item)
    limit_s = _timeout_s(item)
    backstop = None
    if limit_s > 0:
        backstop = threading.Timer(limit_s + BACKSTOP_S, _end_the_run, (item, limit_s))
        backstop.daemon = True
        backstop.start()
    try:
        return (yield)
    finally:
        if backstop is not None:
            backstop.cancel()
        _running.pop()


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item: pytest.Item):
    """Fail a test that passed but did what a marker it lacks says (its setup included)."""
    result = yield
    unmarked = item.stash.get(_UNMARKED, [])
    if unmarked:
        lines = [f'  {what}: mark it @pytest.mark.{marker}' for marker, what in unmarked[:5]]
        pytest.fail(f'{item.nodeid} lacks a marker it needs (setup.cfg lists them):\n'
                    + '\n'.join(lines), pytrace=False)
    return result


# --- fixtures -----------------------------------------------------------------------------------

@pytest.fixture(scope='session')
def repo_root() -> Path:
    """Return the repository root."""
    return REPO_ROOT


@pytest.fixture(scope='session')
def venv_bin() -> Path:
    """Return the folder of the running interpreter's console scripts (the venv's bin/)."""
    return Path(sys.executable).parent


@pytest.fixture
def default_settings() -> Settings:
    """Build settings with every parameter at its spec default."""
    return Settings()


@pytest.fixture(scope='session')
def nominal_model() -> MuscleModel:
    """Build the controller's model of a MAS-40 muscle (smoothed sign, the spec's v_s and zeta)."""
    s = Settings()
    return MuscleModel(mas40_params(), s['model.friction_smoothing_mps'], s['model.zeta_pa'])


@pytest.fixture(scope='session')
def geometry() -> Geometry:
    """Build the module's default pulley and muscle lengths."""
    return Geometry.from_settings(Settings())


@pytest.fixture(scope='session')
def allocator() -> Allocator:
    """Build the allocator with every default (controller model, limits)."""
    return Allocator.from_settings(Settings())


_SAVED_ENV: dict[str, str | None] = {}
#: The run's index into ROS_DOMAINS, handed to the workers of a parallel run (pytest -n).
_DOMAIN_INDEX = 'PAM_ACTUATOR_TEST_DOMAIN_INDEX'


def pytest_configure(config: pytest.Config) -> None:
    """Put the whole run on a ROS domain of its own, discovery on this host only.

    Set before any test runs, so that every rclpy Context of the run and every process it
    starts is on it, whether the test asks for a ROS fixture or not, and no other run's node
    (another developer's, a parallel run) is on it.
    """
    for key in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', _DOMAIN_INDEX):
        _SAVED_ENV[key] = os.environ.get(key)
    worker = os.environ.get('PYTEST_XDIST_WORKER', '')        # gw0, gw1, ... under -n
    if worker and os.environ.get(_DOMAIN_INDEX):
        # a worker of a parallel run: the domains after its controller's, one per worker
        index = int(os.environ[_DOMAIN_INDEX]) + 1 + int(worker[2:])
    else:
        index = random.Random(os.getpid()).randrange(len(ROS_DOMAINS))
        os.environ[_DOMAIN_INDEX] = str(index)
    os.environ.update(ROS_DOMAIN_ID=str(ROS_DOMAINS[index % len(ROS_DOMAINS)]),
                      ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')


def pytest_unconfigure(config: pytest.Config) -> None:
    """Give the environment back as the run found it."""
    for key, value in _SAVED_ENV.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value


@pytest.fixture(scope='session')
def ros_domain_id() -> int:
    """Return the ROS domain of this test run (in the environment since the run began)."""
    return int(os.environ['ROS_DOMAIN_ID'])


@pytest.fixture(scope='session')
def ros_env(ros_domain_id) -> dict[str, str]:
    """Return the environment for a started process: this run's domain, this host only.

    One dict for the run: pass ``dict(ros_env, KEY=value)`` to change a variable for a child.
    """
    return dict(os.environ)


@pytest.fixture
def ros_context(ros_domain_id):
    """Yield a private rclpy Context on this run's domain, shut down after the test."""
    pytest.importorskip('rclpy')
    with ros_context_on(ros_domain_id) as ctx:
        yield ctx


@pytest.fixture(scope='module')
def module_ros_context(ros_domain_id):
    """Yield a private rclpy Context on this run's domain for a module's nodes."""
    pytest.importorskip('rclpy')
    with ros_context_on(ros_domain_id) as ctx:
        yield ctx
