# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Helpers that several test files share: plain functions, no fixtures (those are in conftest).

Nothing here imports rclpy at import time, so a file of core tests may import this module on a
machine without ROS.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from pathlib import Path
from typing import Callable, Iterator, Sequence

import numpy as np

#: The ``pam-actuator`` command of the venv that runs the tests.
PAM = str(Path(sys.executable).parent / 'pam-actuator')

#: Names of the node executables (console scripts) and of ``ros2``: a command line that starts
#: one of these starts ROS nodes.
NODE_EXECUTABLES = frozenset({'hardware_interface', 'force_controller', 'allocator', 'ros2'})
#: ``pam-actuator`` subcommands that start ROS nodes (the suite, a recorder, a publisher);
#: ``bench`` does too unless only its ``core`` phase is asked for.
NODE_COMMANDS = frozenset({'bringup', 'excite', 'record', 'setpoint'})
#: What Python code run with ``python -c`` calls when it starts nodes.
NODE_CODE = ('rclpy.init(', 'run_node(', 'run_nodes(', 'create_node(')


def starts_nodes(argv: Sequence[str | bytes | os.PathLike]) -> bool:
    """Tell whether a command line starts ROS nodes.

    Parameters
    ----------
    argv : sequence of str, bytes or path
        The command line as :class:`subprocess.Popen` received it (program first).

    Returns
    -------
    bool
        True for a node executable, ``ros2``, ``python -m pam_actuator.nodes.*``, a
        ``pam-actuator`` subcommand that starts nodes (``python -m pam_actuator.cli`` too), or
        ``python -c`` code that initialises rclpy or runs nodes; False where ``--help`` or
        ``-h`` asks ``pam-actuator`` for its usage only, and for ``record --recover``.
    """
    words = [os.fsdecode(w) for w in argv]
    if not words:
        return False
    program, rest = os.path.basename(words[0]), words[1:]
    if program in NODE_EXECUTABLES:
        return True
    if program.startswith('python'):
        if len(rest) >= 2 and rest[0] == '-c':
            return any(call in rest[1] for call in NODE_CODE)
        if len(rest) < 2 or rest[0] != '-m':
            return False
        if rest[1].startswith('pam_actuator.nodes.'):
            return True
        if rest[1] != 'pam_actuator.cli':
            return False
        rest = rest[2:]
    elif program != 'pam-actuator':
        return False
    if '--help' in rest or '-h' in rest:                 # argparse prints the usage only
        return False
    command = next((w for w in rest if not w.startswith('-')), None)
    if command == 'bench':
        phases = {rest[i + 1] for i, w in enumerate(rest[:-1]) if w == '--only'}
        phases |= {w.split('=', 1)[1] for w in rest if w.startswith('--only=')}
        return phases != {'core'}
    if command == 'record' and '--recover' in rest:       # rewrites a bag file, no ROS
        return False
    return command in NODE_COMMANDS


@contextlib.contextmanager
def ros_context(domain_id: int) -> Iterator[object]:
    """Yield a private, initialised rclpy Context on ``domain_id``; shut it down after.

    Tests that create nodes use a context of their own so that they do not leak into each
    other; the domain is the test run's own (the ``ros_domain_id`` fixture).
    """
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def spin_until(executor, condition: Callable[[], bool], timeout_s: float = 10.0,
               what: str = '') -> None:
    """Spin ``executor`` until ``condition()`` holds; fail after ``timeout_s`` of wall time.

    Parameters
    ----------
    executor : object with ``spin_once(timeout_sec=...)``
        An rclpy executor, or :class:`Draining` around one.
    condition : callable
        Checked before each spin.
    timeout_s : float > 0
        Wall-clock bound, s.
    what : str
        What is waited for, for the failure message.
    """
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f'timed out waiting for {what or condition}'
        executor.spin_once(timeout_sec=0.005)


class Draining:
    """An executor that delivers a :class:`~pam_actuator.nodes.local.LocalBus`'s queue after
    each callback, as ``run_nodes`` spins the composition."""

    def __init__(self, executor, bus) -> None:
        self._executor, self._bus = executor, bus

    def spin_once(self, timeout_sec: float) -> None:
        """Spin once, then deliver what the callback published in the process."""
        self._bus.spin_once(self._executor, timeout_sec)

    def __getattr__(self, name: str):
        return getattr(self._executor, name)


def tick(node, ticks: int, command_pa: Sequence[float], answer: bool = True) -> list:
    """Run ``ticks`` control periods of a lockstep ``hardware_interface`` by hand.

    Before each tick the test answers the newest sample as the force controllers would: one
    constant pressure command per muscle (``command_pa``, Pa), stamped with the sample.

    Returns
    -------
    list of tuple
        The driver writes of these ticks: (stamp ns, P_a Pa, P_b Pa, state).
    """
    from sensor_msgs.msg import FluidPressure

    start = len(node.written)
    for _ in range(ticks):
        sample = node.supervisor.sample
        if answer and sample is not None:
            for subscription, p in zip(node.sub_cmd, command_pa):
                msg = FluidPressure()
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(sample.stamp_ns, 10 ** 9)
                msg.fluid_pressure = p
                subscription.callback(msg)
        node.tick()
    return list(node.written)[start:]


def pressures(rows) -> np.ndarray:
    """The (P_a, P_b) columns of driver writes, Pa."""
    return np.array([[r[1], r[2]] for r in rows])


def assert_vent_ramp(rows, label: str, ramp_ticks: int) -> None:
    """The writes of a stop: each labelled ``label``, the vent ramp of ``ramp_ticks`` periods
    (down only) and 0 Pa last."""
    p = pressures(rows)
    assert all(r[3] == label for r in rows) and len(p) == ramp_ticks + 1
    assert np.all(np.diff(p, axis=0) <= 1e-9)
    np.testing.assert_array_equal(p[-1], 0.0)


def group_alive(pgid: int) -> bool:
    """Tell whether any process of the process group ``pgid`` is left."""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def assert_safe(rows, ramp_ticks: int, ramp_done: bool = False) -> None:
    """Only the vent ramp: never enabled, never up, 0 Pa after ``ramp_ticks`` (or at once)."""
    assert rows, 'no write to check'
    assert all(r[3] != 'enabled' for r in rows)
    p = pressures(rows)
    assert np.all(np.diff(p, axis=0) <= 1e-9)
    if ramp_done:
        np.testing.assert_array_equal(p, 0.0)
    elif len(p) > ramp_ticks + 1:
        np.testing.assert_array_equal(p[ramp_ticks + 1:], 0.0)


def short_fig7(name: str, duration_s: float, settle_s: float) -> str:
    """A short Fig. 7 scenario file's text: torque 2.2 Hz +-15 N m with stiffness 60 +-15
    N m/rad at 0.37 Hz, the link locked."""
    return (f'name: {name}\nduration_s: {duration_s}\nsettle_s: {settle_s}\n'
            'torque: {type: sine, amplitude: 15, frequency_hz: 2.2}\n'
            'stiffness:\n'
            '  - {type: constant, value: 60}\n'
            '  - {type: sine, amplitude: 15, frequency_hz: 0.37}\n'
            'set:\n'
            '  twin.link_locked: true\n')


class Emulator:
    """``pam-actuator emulate`` in a process (``args``: its transport and faults), its output
    and the driver_config it wrote, with the link timeout raised to 400 ms for a shared
    machine, where a test may pause the link for tens of ms without it being dead, and the
    board's watchdog at ``board_watchdog_ms``."""

    def __init__(self, tmp_path: Path, *args: str, rate_hz: float = 500,
                 board_watchdog_ms: int = 300) -> None:
        import subprocess

        self.config = tmp_path / 'board.yaml'
        self.log = tmp_path / 'emulate.log'
        self.proc = subprocess.Popen(
            [sys.executable, '-m', 'pam_actuator.cli', 'emulate', *args, '--set',
             f'controller.rate_hz={rate_hz:g}', '--write-config', str(self.config),
             '--duration', '120'],
            stdout=self.log.open('w'), stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 30
        while not self.config.exists():
            assert self.proc.poll() is None, self.log.read_text()
            assert time.monotonic() < deadline, 'the emulator wrote no driver_config'
            time.sleep(0.05)
        text = self.config.read_text()
        self.config.write_text(
            text.replace('link_timeout: 100 ms', 'link_timeout: 400 ms')
            .replace('board_watchdog: 100 ms', f'board_watchdog: {board_watchdog_ms} ms'))

    def wait_for(self, text: str, timeout_s: float = 30.0) -> bool:
        """True once ``text`` is in the emulator's output (within ``timeout_s``)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.log.read_text():
                return True
            time.sleep(0.1)
        return False

    def close(self) -> None:
        """Stop the emulator."""
        self.proc.terminate()
        self.proc.wait(10)
