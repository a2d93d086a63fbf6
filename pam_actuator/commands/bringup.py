# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""``pam-actuator bringup``: the whole suite of one joint as separate processes.

Order of events:

1. every input is checked (parameters, scenario and its limits, namespace, outputs); nothing
   starts on a refused run (exit 2);
2. the children start, each in its own process group, output to ``LOG_DIR/NAME.log``:
   ``hardware_interface``, ``force_controller`` (muscle a, b), ``allocator``, and the recorder
   (``pam-actuator record``) when recording;
3. discovery: bringup waits until every node is in the graph, the allocator subscribes the
   setpoints, the recorder has subscribed every published topic and the ``enable`` service is
   there (graph state, no fixed sleeps);
   then it takes the hardware interface (a lifecycle node started with ``autostart:=false``)
   through ``configure`` (the driver opens, the safe command is written) and ``activate``
   (armed: nothing moves yet) by its ``change_state`` service;
4. with the twin driver, bringup calls ``enable`` (SetBool) until the hardware interface
   accepts (it refuses until both force controllers answer); with a real driver it waits for
   an explicit enable by the user (``hardware_state`` = enabled), or with ``--enable-real-io``
   enables it as the twin;
5. the scenario is played on the setpoint topics: on the wall clock, or in lockstep inside the
   loop (the allocator's force references pass through the player, which sends the setpoint
   of the next sample first: :class:`~pam_actuator.tools.player.LockstepRelay`); then the
   suite runs on until ``--duration`` or Ctrl-C/SIGTERM;
6. stop: the recorder first (the bag ends with the run, not with the shutdown), then
   ``enable false`` (the safe state), then the nodes: SIGINT to each group, then SIGTERM,
   then SIGKILL;
7. the hardware interface's lateness (from its diagnostics: the fractions of the enabled
   periods whose command was late or held, the longest gap between a sample and the command
   in force, ms) is printed, and plot and metrics from the bag, if asked, with the lateness
   in the ``--json``; the exit code is 1 if a child failed or the hardware interface went to
   fault during the run.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..core.files import run_temp_prefix, sweep_stale_temporaries
from ..sim.experiment import twin_probe_hz
from ..sim.scenarios import BUILTIN, Scenario, get_scenario
from ..errors import UsageError
from ..tools.suite import default_params_files
from ..tools.waiting import Abort, Waiter
from .common import (add_children_options, add_controller_option, add_duration_option,
                     add_namespace_option, add_output_options, add_recording_options,
                     add_scenario_option, add_settings_options, check_folder,
                     check_params_files, check_plot_path, check_writable, settings_from_args)

#: How long the suite may take to come up (s): node start-up and discovery on a loaded machine.
STARTUP_TIMEOUT_S = 60.0
#: How long the hardware interface may refuse ``enable`` (both controllers must answer), s.
ENABLE_TIMEOUT_S = 30.0


def add_parser(sub) -> None:
    """Register the subcommand."""
    p = sub.add_parser(
        'bringup', help='start the suite as separate processes, play, record, plot',
        description='Start hardware_interface, two force_controllers (muscle a and b) and the '
        'allocator as separate processes in one namespace, wait until they are connected, '
        'enable the hardware interface (twin driver only), optionally play a scenario on the '
        'setpoint topics and record every topic to a rosbag2 directory; Ctrl-C or the end of '
        '--duration stops every child. Built-in scenarios: ' + ', '.join(BUILTIN) + '.')
    add_settings_options(p, applies_to='every node', example='controller.rate_hz=500',
                         default='the package\'s config/pam_actuator.yaml and '
                         'config/nodes.yaml', formats='ROS 2 format')
    add_namespace_option(p)
    add_scenario_option(p)
    add_duration_option(p, of=' of play',
                        default='the scenario\'s duration; without a scenario, until Ctrl-C')
    add_recording_options(p)
    p.add_argument('--composed', action='store_true',
                   help='the four nodes in one process on one executor (lower latency; one '
                   'crash takes the whole joint)')
    p.add_argument('--enable-real-io', action='store_true',
                   help='with a real driver (e.g. driver=ioboard): enable it as the twin is, '
                   'once the suite answers, instead of waiting for an explicit enable call')
    add_controller_option(p)
    robot = p.add_argument_group('a robot of several joints (docs/robot.md)')
    robot.add_argument('--robot', metavar='FILE', default=None,
                       help='start every joint of this robot file (each its own suite and '
                       'namespace) and the robot interface; the scenario, --set and '
                       '--controller apply to every joint')
    robot.add_argument('--joints', metavar='NAMES', default=None,
                       help='with --robot: the joints to start on this host, comma-separated, '
                       'or none (default: all); the others run elsewhere on the same ROS graph')
    robot.add_argument('--no-interface', action='store_true',
                       help='with --robot: do not start the robot interface here (it runs on '
                       'the commander\'s host)')
    add_output_options(p, json='the metrics', plot='plot the recording', when='after the run, ')
    add_children_options(p, lockstep='lockstep mode: the twin steps once per answered sample, '
                         'on /clock, and the setpoints of each sample are sent before it '
                         'exists (reproducible)')
    p.set_defaults(run=run)


def _driver_of(params_files: list[str], overrides: dict[str, Any], namespace: str) -> str:
    """The ``driver`` the hardware interface will use (a node parameter, not in the core
    Settings): the files' sections for that node in order, then the overrides."""
    from ..core.params import load_parameter_file
    from ..nodes.params import NODE_SPEC
    from ..tools.suite import NODE_NAMES

    node = f'{namespace.rstrip("/")}/{NODE_NAMES["hardware_interface"]}'
    driver = NODE_SPEC['driver'].default
    for path in params_files:
        driver = load_parameter_file(path, NODE_SPEC, node).get('driver', driver)
    return str(overrides.get('driver', driver))


class Plan:
    """Everything bringup will do, checked before anything starts.

    Built from the parsed command line; raises :class:`~pam_actuator.errors.UsageError` or
    :class:`~pam_actuator.core.params.ParameterError` on bad input, before any process starts.
    :meth:`children` gives what starts, with which arguments.
    """

    def __init__(self, args: argparse.Namespace) -> None:
        from ..core.params import SPEC, parse_override
        from ..tools.rosutil import normalize_namespace
        from ..tools.suite import find_executable
        from .record import check_duration, check_new_bag_dir, stage_recording
        from .setpoint import check_profile

        self.namespace = normalize_namespace(args.namespace)
        if not args.params:
            args.params = [str(p) for p in default_params_files()]
        check_params_files(args.params)
        self.params_files = [str(Path(p).resolve()) for p in args.params]
        extra = {'controller.type': args.controller} if args.controller else {}
        self.scenario: Scenario | None = get_scenario(args.scenario) if args.scenario else None
        scenario_overrides = dict(self.scenario.overrides) if self.scenario else {}
        # the parameters every node gets on top of the files: scenario, --controller, --set
        self.overrides = dict(scenario_overrides)
        self.overrides.update(extra)
        # --set takes the nodes' own parameters too (command_timeout_periods, safe_state, ...);
        # those go to the nodes only, the core's also into the settings checked here
        from ..nodes.params import NODE_SPEC

        both = {**SPEC, **NODE_SPEC}
        for text in args.set:
            key, value = parse_override(text, both)
            self.overrides[key] = value
        core_sets = [t for t in args.set if t.split('=', 1)[0].strip() in SPEC]
        # the one precedence rule: files < the scenario's set: < --controller, --set
        self.settings = settings_from_args(argparse.Namespace(params=args.params, set=core_sets),
                                           extra, scenario_overrides,
                                           f'scenario {self.scenario.name}\'s set:'
                                           if self.scenario else '')
        if self.scenario is not None:
            check_profile(self.scenario, self.settings)
        check_duration(args.duration)
        self.duration_s = args.duration if args.duration is not None else (
            self.scenario.duration_s if self.scenario else None)
        self.lockstep = bool(args.lockstep)
        self.composed = bool(args.composed)
        self.enable_real_io = bool(args.enable_real_io)
        self.driver = _driver_of(self.params_files, self.overrides, self.namespace)
        if self.lockstep and self.driver != 'twin':
            raise UsageError(f'--lockstep: needs the twin driver (driver = {self.driver!r})')
        self.rate_hz = float(self.settings['controller.rate_hz'])
        self.overwrite = bool(args.overwrite)
        self.record_dir = (check_new_bag_dir(args.record, '--record', self.overwrite)
                           if args.record else None)
        check_folder(args.log_dir, '--log-dir')
        check_plot_path(args.plot)
        check_writable(args.json, '--json')
        self.plot, self.json = args.plot, args.json
        #: Whether the recording is this run's own, made for --plot/--json without --record.
        self.temporary_bag = False
        self.executables = {name: find_executable(name) for name in
                            ('hardware_interface', 'force_controller', 'allocator',
                             'pam-actuator')}
        # folders are made only once every check has passed
        if (self.plot or self.json) and self.record_dir is None:
            # the figure and the metrics come from a recording: make one
            # (removed after the analysis; a run killed with -9 leaves it to the next one's
            # sweep)
            sweep_stale_temporaries('bag')
            self.record_dir = Path(tempfile.mkdtemp(prefix=run_temp_prefix('bag'))) / 'bag'
            self.temporary_bag = True
        #: The previous recording that this run's replaces once the run has played.
        self.record_dir, self.replaces = stage_recording(self.record_dir)
        self.log_dir = Path(args.log_dir) if args.log_dir else Path(
            tempfile.mkdtemp(prefix='pam_actuator_bringup_'))

    def children(self) -> list[tuple[str, list[str]]]:
        """(name, argv) of every child."""
        from .. import topics
        from ..tools.player import RELAY_UPSTREAM
        from ..tools.suite import NODE_NAMES, ros_args

        common = dict(self.overrides)
        # the lifecycle transitions are driven from here (configure, activate), once the
        # suite is connected: see _lifecycle_up
        hardware = dict(common, autostart=False)
        others = dict(common)
        clock: dict[str, str] = {}
        if self.lockstep:
            hardware['lockstep'] = True
            others['use_sim_time'] = True
            if self.namespace != '/':
                # /clock is absolute: each lockstep joint gets its own, or two would mix
                clock = {'/clock': f'{self.namespace}/clock'}
        exe = self.executables
        if self.composed:
            return self._composed(hardware, others, clock) + self._recorder()
        out = [('hardware_interface', [exe['hardware_interface']] + ros_args(
            self.namespace, NODE_NAMES['hardware_interface'], self.params_files, hardware,
            clock))]
        for muscle in 'ab':
            name = f'force_controller_{muscle}'
            out.append((name, [exe['force_controller']] + ros_args(
                self.namespace, NODE_NAMES[name], self.params_files,
                dict(others, muscle=muscle), clock)))
        # lockstep: the allocator's force references go through the setpoint player, which
        # passes them on once it has sent the next setpoint (tools.player.LockstepRelay)
        remaps = dict(clock, **{topics.FORCE_REFERENCES: RELAY_UPSTREAM}) if self.lockstep \
            else None
        out.append(('allocator', [exe['allocator']] + ros_args(
            self.namespace, NODE_NAMES['allocator'], self.params_files, others, remaps)))
        return out + self._recorder()

    def _composed(self, hardware: dict, others: dict,
                  clock: dict[str, str]) -> list[tuple[str, list[str]]]:
        """The one-process composition of the four nodes (``--composed``)."""
        from .. import topics
        from ..tools.player import RELAY_UPSTREAM
        from ..tools.suite import NODE_NAMES, composed_args

        remaps = dict(clock)
        if self.lockstep:
            remaps[f'{NODE_NAMES["allocator"]}:{topics.FORCE_REFERENCES}'] = RELAY_UPSTREAM
        parameters = {NODE_NAMES['hardware_interface']: hardware,
                      NODE_NAMES['force_controller_a']: others,
                      NODE_NAMES['force_controller_b']: others,
                      NODE_NAMES['allocator']: others}
        return [('composition', [sys.executable, '-m', 'pam_actuator.nodes.composition']
                 + composed_args(self.namespace, self.params_files, parameters, remaps))]

    def _recorder(self) -> list[tuple[str, list[str]]]:
        if self.record_dir is None:
            return []
        return [('recorder', [self.executables['pam-actuator'], 'record', str(self.record_dir),
                              '--namespace', self.namespace])]


def run(args: argparse.Namespace) -> int:
    """Bring the suite up, play, record, stop, analyse."""
    from ..tools.suite import run_children

    from ..tools.rosutil import namespace_in_use

    if args.robot is not None:
        from .robot_bringup import run as run_robot

        return run_robot(args)
    if args.joints is not None or args.no_interface:
        raise UsageError('--joints and --no-interface: only with --robot FILE')
    plan = Plan(args)
    taken = namespace_in_use(plan.namespace)
    if taken:
        # a second suite would configure the first one's nodes and pair with its publishers
        print(f'pam-actuator bringup: error: namespace {plan.namespace} is in use by '
              f'{", ".join(taken)}: stop that suite or give another --namespace',
              file=sys.stderr)
        return 2
    print(f'suite in {plan.namespace}: driver {plan.driver}, '
          f'{"lockstep" if plan.lockstep else "real time"} at {plan.rate_hz:g} Hz, '
          f'{plan.settings["controller.type"]} controllers; logs in {plan.log_dir}', flush=True)
    outcome, children, codes = run_children('pam-actuator bringup', plan.children(),
                                            plan.log_dir, lambda kids: _drive(plan, kids))
    failed = {name: code for name, code in codes.items() if code != 0}
    if plan.record_dir is not None:
        from .record import place_recording

        plan.record_dir = place_recording(plan.record_dir, plan.replaces, outcome.played)
    if outcome.lateness:
        print_lateness('lateness', outcome.lateness)
    metrics = None
    if plan.record_dir is not None and (plan.record_dir / 'metadata.yaml').is_file():
        if not plan.temporary_bag:
            print(f'bag: {plan.record_dir}')
        if (plan.plot or plan.json) and outcome.played:
            from .plot import DEFAULT_SETTLE_S, analyse

            settle = plan.scenario.settle_s if plan.scenario else DEFAULT_SETTLE_S
            end = plan.duration_s
            try:
                metrics = analyse(plan.record_dir, settle, end, plan.namespace, plan.plot,
                                  plan.json, extra={**_run_info(plan), **outcome.lateness},
                                  probe_hz=twin_probe_hz(plan.settings))
            except UsageError as e:
                if not (outcome.fault or outcome.error):
                    raise
                # a fault right after enable leaves a bag too short to analyse: the fault is
                # the news, reported below
                print(f'pam-actuator bringup: no metrics: {e}', file=sys.stderr)
    if plan.temporary_bag:
        import shutil

        shutil.rmtree(plan.record_dir.parent, ignore_errors=True)
    if outcome.error:
        print(f'pam-actuator bringup: {outcome.error}', file=sys.stderr)
        return 1
    if outcome.fault:
        hardware = next(c for c in children if c.name in ('hardware_interface', 'composition'))
        try:
            lines = Path(hardware.log_path).read_text(errors='replace').splitlines()
        except OSError:
            lines = []
        reason = next((line for line in reversed(lines) if '-> fault' in line), '')
        print(f'pam-actuator bringup: the hardware interface went to fault during the run '
              f'(safe state): {reason or "see its log"}; log {hardware.log_path}',
              file=sys.stderr)
        return 1
    if failed:
        return 1
    if metrics is not None and metrics.get('stable') is False:
        print('pam-actuator bringup: the run was not stable (see the metrics)', file=sys.stderr)
    return 130 if outcome.interrupted and not outcome.played else 0


def print_lateness(label: str, late: dict[str, float]) -> None:
    """One line of :data:`LATENESS_KEYS`, after ``label``."""
    print(f'{label}: late_fraction {late["late_fraction"]:.4g}, held_fraction '
          f'{late["held_fraction"]:.4g}, longest gap {late["longest_gap_ms"]:.3g} ms '
          f'(of {late["enabled_periods"]:.0f} enabled periods)', flush=True)


def first_dead(children, when: str = 'during start-up') -> str | None:
    """The first of ``children`` that exited, with the tail of its log, or None."""
    for c in children:
        code = c.poll()
        if code is not None:
            return f'{c.name} exited {when} with code {code}:\n{c.log_tail()}'
    return None


def wait_connected(waiter: Waiter, missing, children, what: str) -> None:
    """Wait until ``missing()`` is None (``what`` names the whole in the messages: suite,
    robot), then mark every child up."""
    waiting_for: list[str | None] = [None]

    def connected() -> bool:
        waiting_for[0] = missing()
        return waiting_for[0] is None

    start = time.monotonic()
    waiter.wait_until(connected, STARTUP_TIMEOUT_S,
                      lambda: f'the {what} did not come up within {STARTUP_TIMEOUT_S:g} s: '
                      f'waiting for {waiting_for[0]}')
    print(f'{what} up in {time.monotonic() - start:.1f} s', flush=True)
    for child in children:
        child.up = True


def enable_until_accepted(waiter: Waiter, client, call_timeout_s: float, what: str) -> None:
    """Call ``client`` (SetBool, true) until it accepts, for up to :data:`ENABLE_TIMEOUT_S`;
    :class:`~pam_actuator.tools.waiting.Abort` with the last refusal after that."""
    from std_srvs.srv import SetBool

    deadline = time.monotonic() + ENABLE_TIMEOUT_S
    reason = ''
    while time.monotonic() < deadline:
        waiter.check()
        answer = waiter.call_service(client, SetBool.Request(data=True), call_timeout_s)
        if answer is not None and answer.success:
            return
        reason = answer.message if answer is not None else reason
        waiter.check()
        waiter.stop.wait(0.2)
    raise Abort(f'{what} refused for {ENABLE_TIMEOUT_S:g} s: {reason or "no answer"}')


def stop_recorder(children, spin) -> None:
    """SIGINT to the child ``recorder`` (if any), spinning ``spin`` meanwhile (in lockstep
    the loop runs through this process), then escalate if it did not end within 10 s."""
    from ..tools.suite import stop_children

    recorder = [c for c in children if c.name == 'recorder']
    for child in recorder:
        child.interrupt()
        Waiter(spin, period_s=0.02).wait_until(lambda: child.poll() is not None, 10.0)
    stop_children(recorder)


def _run_info(plan: Plan) -> dict[str, Any]:
    return {'scenario': plan.scenario.name if plan.scenario else None,
            'controller': plan.settings['controller.type'],
            'control_rate_hz': plan.rate_hz,
            'mode': 'lockstep' if plan.lockstep else 'real time'}


@dataclass
class Outcome:
    """What happened during one run of the suite (what :func:`run` reports and exits with)."""

    #: The suite was enabled and the play (or the run on) began.
    played: bool = False
    #: A stop signal (Ctrl-C, SIGTERM) ended the run.
    interrupted: bool = False
    #: The hardware interface went to fault after it was enabled.
    fault: bool = False
    #: What ended the run early: a child exited, a timeout, a refusal (None: nothing).
    error: str | None = None
    #: The hardware interface's last reported lateness (:data:`LATENESS_KEYS`; empty: none).
    lateness: dict[str, float] = field(default_factory=dict)


#: What bringup takes from the hardware interface's diagnostics about late commands.
LATENESS_KEYS = ('late_fraction', 'held_fraction', 'longest_gap_ms', 'enabled_periods')


class _HardwareState:
    """Follows ``hardware_state``; a fault after enable spoils the run.

    The state topic keeps only its newest message: an enable followed at once by a fault can
    arrive as 'fault' alone, so a successful enable call counts too (:attr:`enabled_once`).
    """

    def __init__(self) -> None:
        self.current: str | None = None
        self.enabled_once = False
        self.faulted = False
        #: The newest of :data:`LATENESS_KEYS` from the hardware's diagnostics.
        self.lateness: dict[str, float] = {}
        #: Set while the suite is being stopped: the disable's own transitions are no fault.
        self.finishing = False

    def on_message(self, msg) -> None:
        """Take one state message."""
        if ((self.current == 'enabled' or self.enabled_once) and msg.data == 'fault'
                and not self.finishing):
            self.faulted = True
        self.current = msg.data

    def on_diagnostics(self, msg) -> None:
        """Keep the hardware interface's newest lateness figures."""
        for st in msg.status:
            if st.name.endswith(': hardware'):
                values = {kv.key: kv.value for kv in st.values}
                try:
                    self.lateness = {k: float(values[k]) for k in LATENESS_KEYS}
                except (KeyError, ValueError):
                    pass


def _drive(plan: Plan, children) -> Outcome:
    """Discovery, enable, play, run on; returns what happened (never raises on a stop)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from ..tools.player import PLAYER_NODE_NAME
    from ..tools.rosutil import StopSignal, ros_context

    outcome = Outcome()
    with StopSignal() as stop, ros_context() as context:
        node = rclpy.create_node(f'{PLAYER_NODE_NAME}_bringup', namespace=plan.namespace,
                                 context=context, start_parameter_services=False)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        session = _Session(plan, children, node, executor)
        try:
            starting = Waiter(session.spin, stop, session.dead)
            session.connect(starting)
            session.lifecycle_up(starting)
            session.recorder_on_every_topic(starting)
            session.enable(starting)
            outcome.played = True
            session.play(stop)
            # the 'fault' message can arrive before the enable call's answer and so be passed
            # over by on_message; the state last seen settles it
            if session.hardware.current == 'fault':
                session.hardware.faulted = True
            if stop.is_set():
                outcome.interrupted = True
                print('stopping (signal)', flush=True)
        except Abort as e:
            outcome.error, outcome.interrupted = e.error, e.interrupted
        finally:
            session.hardware.finishing = True
            session.finish()
            outcome.fault = session.hardware.faulted
            outcome.lateness = session.hardware.lateness
            executor.remove_node(node)
            node.destroy_node()
    return outcome


class _Session:
    """Bringup's own node in the suite's namespace: what it watches and the calls it makes.

    Each step waits through a :class:`~pam_actuator.tools.waiting.Waiter` and raises
    :class:`~pam_actuator.tools.waiting.Abort` when it cannot go on.
    """

    def __init__(self, plan: Plan, children, node, executor) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from std_msgs.msg import String
        from std_srvs.srv import SetBool

        from .. import topics
        from ..nodes.common import qos_diagnostics, qos_latched
        from ..tools.player import LockstepRelay, SetpointPublisher
        from ..tools.recorder import RECORDER_NODE_NAME
        from ..tools.suite import NODE_NAMES

        self.plan, self.children, self.node, self.executor = plan, children, node, executor
        self.hardware = _HardwareState()
        node.create_subscription(String, topics.HARDWARE_STATE, self.hardware.on_message,
                                 qos_latched(depth=10))
        node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS,
                                 self.hardware.on_diagnostics, qos_diagnostics())
        self.setpoints = SetpointPublisher(node)
        self.relay = LockstepRelay(node) if plan.lockstep else None
        self.enable_client = node.create_client(SetBool, 'enable')
        self.expected_nodes = set(NODE_NAMES.values())
        if plan.record_dir is not None:
            self.expected_nodes.add(RECORDER_NODE_NAME)
        #: A child that exited while the suite ran (the error of the run), or None.
        self.failure: str | None = None

    def spin(self, timeout_s: float) -> None:
        """Process this node's callbacks for up to ``timeout_s`` (s)."""
        self.executor.spin_once(timeout_sec=timeout_s)

    def dead(self, when: str = 'during start-up') -> str | None:
        """The first child that exited, with the tail of its log, or None."""
        return first_dead(self.children, when)

    def missing(self) -> str | None:
        """What is still missing, or None when the suite is connected."""
        from ..tools.recorder import recorder_missing
        from ..tools.suite import NODE_NAMES

        plan, node, relay = self.plan, self.node, self.relay
        present = {n for n, ns in node.get_node_names_and_namespaces() if ns == plan.namespace}
        if not self.expected_nodes <= present:
            return 'nodes ' + ', '.join(sorted(self.expected_nodes - present))
        if not self.setpoints.matched(subscriber=NODE_NAMES['allocator']):
            return 'the allocator\'s setpoint subscriptions'
        if not self.enable_client.service_is_ready():
            return 'the enable service'
        if relay is not None and (relay.downstream.get_subscription_count() < 2
                                  or node.count_publishers(relay.upstream.topic_name) < 1):
            return 'the force references through the lockstep relay'
        if plan.record_dir is not None:
            return recorder_missing(node, plan.namespace)
        return None

    def connect(self, waiter: Waiter) -> None:
        """Wait until every node is up and connected (graph state, no fixed sleeps)."""
        wait_connected(waiter, self.missing, self.children, 'suite')

    def recorder_on_every_topic(self, waiter: Waiter) -> None:
        """With a recording: wait until the recorder is on the topics that configure made
        (the twin's ``twin/truth`` and ``twin/stiffness_true``), so that the bag holds them
        from the first sample as it holds ``joint_states``."""
        from ..tools.recorder import recorder_missing

        if self.plan.record_dir is None:
            return
        waiter.wait_until(lambda: recorder_missing(self.node, self.plan.namespace) is None,
                          STARTUP_TIMEOUT_S, lambda: 'the recorder did not subscribe within '
                          f'{STARTUP_TIMEOUT_S:g} s: '
                          f'{recorder_missing(self.node, self.plan.namespace)}')

    def lifecycle_up(self, waiter: Waiter) -> None:
        """Take the hardware interface (started with ``autostart:=false``) through configure
        and activate by its ``change_state`` service (as ``ros2 lifecycle set`` does).  Active
        means armed only: the motion still needs ``enable``."""
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        from ..tools.suite import NODE_NAMES

        client = self.node.create_client(
            ChangeState, f'{NODE_NAMES["hardware_interface"]}/change_state')
        try:
            waiter.wait_until(client.service_is_ready, STARTUP_TIMEOUT_S,
                              f'no service {client.srv_name} within {STARTUP_TIMEOUT_S:g} s')
            for label, tid in (('configure', Transition.TRANSITION_CONFIGURE),
                               ('activate', Transition.TRANSITION_ACTIVATE)):
                answer = waiter.call_service(
                    client, ChangeState.Request(transition=Transition(id=tid)), 10.0)
                if answer is None or not answer.success:
                    raise Abort(f'hardware interface: lifecycle {label} '
                                + ('not answered within 10 s' if answer is None
                                   else 'refused (see its log)'))
                print(f'hardware interface: {label} done', flush=True)
        finally:
            self.node.destroy_client(client)

    def enable(self, waiter: Waiter) -> None:
        """Enable the twin (repeat until accepted), or wait for the user's enable of real I/O."""
        client = self.enable_client
        if self.plan.driver != 'twin' and not self.plan.enable_real_io:
            print(f'driver {self.plan.driver}: waiting for an explicit enable, e.g. ros2 '
                  f'service call {client.srv_name} std_srvs/srv/SetBool "{{data: true}}"',
                  flush=True)
            waiter.wait_until(lambda: self.hardware.current == 'enabled', math.inf)
            return
        enable_until_accepted(waiter, client, 5.0, 'enable')
        print('hardware interface enabled', flush=True)
        self.hardware.enabled_once = True

    def failed(self) -> bool:
        """A child exited (kept as :attr:`failure`), or the hardware went to fault."""
        self.failure = self.dead('while running')
        return self.failure is not None or self.hardware.faulted

    def play(self, stop) -> None:
        """Play the scenario, or run on for the duration or until a stop; a child that exits
        or a fault ends it early."""
        from ..tools.player import MIN_RATE_HZ, play_scenario

        plan = self.plan
        if plan.scenario is not None:
            rate = max(plan.rate_hz, MIN_RATE_HZ)
            print(f'playing {plan.scenario.name} for {plan.duration_s:g} s at {rate:g} Hz',
                  flush=True)
            play_scenario(self.node, self.setpoints, plan.scenario, rate, stop,
                          'sim' if plan.lockstep else 'wall', self.spin,
                          duration_s=plan.duration_s, watch=self.failed,
                          lead_s=1.0 / plan.rate_hz, relay=self.relay)
        else:
            print('running; Ctrl-C stops the suite' if plan.duration_s is None
                  else f'running for {plan.duration_s:g} s', flush=True)
            Waiter(self.spin).wait_until(lambda: stop.is_set() or self.failed(),
                                         plan.duration_s or math.inf)
        if self.failure:
            raise Abort(self.failure)

    def finish(self) -> None:
        """End of the run: close the recording first (it ends with the run, not with the
        shutdown), then disable the hardware interface (safe state, the commands stop
        mattering) before its force controllers are stopped."""
        from std_srvs.srv import SetBool

        stop_recorder(self.children, self.spin)
        if self.hardware.current != 'enabled' or not self.enable_client.service_is_ready():
            return
        answer = Waiter(self.spin).call_service(self.enable_client, SetBool.Request(data=False),
                                                3.0)
        if answer is not None and answer.success:
            print('hardware interface disabled', flush=True)
