# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""``pam-actuator bringup --robot FILE``: every joint of a robot file, and its robot interface.

Each joint is the suite ``bringup`` starts for one joint (its own namespace, parameter files,
driver, rate, processes or composition, lifecycle and, in lockstep, clock); beside them runs the
robot interface (:mod:`pam_actuator.nodes.robot_interface`) in the robot's namespace.  The
order of events is one joint's (:mod:`pam_actuator.commands.bringup`), for all of them:

1. the robot file and every joint's inputs are checked; nothing starts on a refused run;
2. the children of the joints of this host (``--joints``), the robot interface (unless
   ``--no-interface``) and, when recording, one recorder for every joint and the robot start;
3. bringup waits until every joint is connected (the remote ones too: their nodes on the
   graph) and takes the local joints through configure and activate;
4. the robot is enabled through the robot interface's ``enable`` (every joint or none); with
   ``--no-interface`` the joints stay armed and wait for an enable from elsewhere (the host of
   a robot whose commander runs on another host);
5. the joints' scenarios are played: in real time on the robot's ``joint_commands`` (one
   message for every joint, each sample), in lockstep each joint in its own loop; a joint's
   fault ends the play.  Without a scenario the robot runs on for a commander: a joint's fault
   is printed and the robot stays up to be reset and enabled again;
6. stop: the recorder, then each joint disabled, then the processes;
7. each joint's metrics from the one bag, printed and with ``--json`` written as
   ``{"joints": {name: metrics}}``; ``--plot out.png`` writes ``out_<joint>.png``.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..core.robot import JointEntry, Robot, RobotFileError, load_robot
from ..errors import UsageError
from ..tools.waiting import Abort, Waiter
from ..sim.experiment import twin_probe_hz
from .bringup import (Plan, _Session, enable_until_accepted, first_dead, print_lateness,
                      stop_recorder, wait_connected)

__all__ = ['RobotPlan', 'RobotOutcome', 'run', 'value_text']


def value_text(value: Any) -> str:
    """A parameter value as ``--set KEY=VALUE`` spells it."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    return repr(value) if isinstance(value, float) else str(value)


def _joint_args(args: argparse.Namespace, entry: JointEntry, log_dir: Path) -> argparse.Namespace:
    """The one-joint bringup command line that this robot file's entry stands for; the
    command line's own --set and --controller win over the file's."""
    sets = [f'{key}={value_text(value)}' for key, value in entry.parameters().items()]
    return argparse.Namespace(
        namespace=entry.namespace, params=list(entry.params) or list(args.params or []),
        controller=args.controller, scenario=entry.scenario or args.scenario,
        set=sets + list(args.set), duration=args.duration, lockstep=args.lockstep,
        composed=entry.composed, enable_real_io=args.enable_real_io, record=None,
        overwrite=False, log_dir=str(log_dir), plot=None, json=None)


class RobotPlan:
    """Everything ``bringup --robot`` will do, checked before anything starts."""

    def __init__(self, args: argparse.Namespace) -> None:
        from ..core.params import SPEC
        from ..nodes.params import NODE_SPEC
        from ..tools.suite import find_executable
        from .common import check_folder, check_plot_path, check_writable
        from .record import check_new_bag_dir, stage_recording

        if args.namespace not in (None, '/'):
            raise UsageError('--namespace: not with --robot (each joint\'s namespace is in the '
                             'robot file)')
        try:
            self.robot: Robot = load_robot(args.robot, {**SPEC, **NODE_SPEC})
            self.local: tuple[JointEntry, ...] = self.robot.select(args.joints)
        except RobotFileError as e:
            raise UsageError(str(e)) from None
        self.interface = not args.no_interface
        if not self.local and not self.interface:
            raise UsageError('--joints none with --no-interface: nothing to start')
        check_folder(args.log_dir, '--log-dir')
        self.log_dir = Path(args.log_dir) if args.log_dir else Path(
            tempfile.mkdtemp(prefix='pam_actuator_robot_'))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        #: One bringup plan per joint of the robot (local or not), in the file's order.
        self.plans: dict[str, Plan] = {}
        for entry in self.robot.joints:
            try:
                self.plans[entry.name] = Plan(_joint_args(args, entry, self.log_dir))
            except (UsageError, ValueError) as e:
                raise type(e)(f'joint {entry.name}: {e}') from None
        self.lockstep = bool(args.lockstep)
        if self.lockstep and len(self.local) != len(self.robot.joints):
            # each lockstep joint's loop runs through its bringup's relay: one process only
            raise UsageError('--lockstep: every joint must run on this host (--joints all)')
        scenarios = [p.scenario for p in self.plans.values()]
        if any(s is not None for s in scenarios) and not all(s is not None for s in scenarios):
            missing = [n for n, p in self.plans.items() if p.scenario is None]
            raise UsageError(f'--robot: the joints {", ".join(missing)} have no scenario while '
                             'others do: give each joint a scenario in the robot file, or '
                             '--scenario for the joints without one')
        self.play = all(s is not None for s in scenarios)
        if self.play and not self.lockstep and not self.interface:
            raise UsageError('--no-interface: a scenario is played through the robot interface '
                             'in real time; leave --no-interface out, or play from the host '
                             'that runs the interface')
        self.duration_s = args.duration if args.duration is not None else (
            max(p.duration_s for p in self.plans.values()) if self.play else None)
        self.record_dir = (check_new_bag_dir(args.record, '--record', args.overwrite)
                           if args.record else None)
        check_plot_path(args.plot)
        check_writable(args.json, '--json')
        self.plot, self.json = args.plot, args.json
        self.temporary_bag = False
        if (self.plot or self.json) and self.record_dir is None:
            from ..core.files import run_temp_prefix, sweep_stale_temporaries

            sweep_stale_temporaries('bag')
            self.record_dir = Path(tempfile.mkdtemp(prefix=run_temp_prefix('bag'))) / 'bag'
            self.temporary_bag = True
        self.record_dir, self.replaces = stage_recording(self.record_dir)
        self.executables = {name: find_executable(name)
                            for name in ('robot_interface', 'pam-actuator')}

    def children(self) -> list[tuple[str, list[str]]]:
        """(name, argv) of every child: each local joint's (named ``joint.child``), the robot
        interface, the recorder."""
        from ..nodes.robot_interface import NODE_NAME
        from ..tools.suite import ros_args

        out: list[tuple[str, list[str]]] = []
        for entry in self.local:
            out += [(f'{entry.name}.{name}', argv)
                    for name, argv in self.plans[entry.name].children()]
        if self.interface:
            out.append(('robot_interface', [self.executables['robot_interface']] + ros_args(
                self.robot.namespace, NODE_NAME, [], {'robot_file': self.robot.path})))
        if self.record_dir is not None:
            first, *others = [j.namespace for j in self.robot.joints]
            argv = [self.executables['pam-actuator'], 'record', str(self.record_dir),
                    '--namespace', first, '--robot', self.robot.namespace]
            for ns in others:
                argv += ['--also', ns]
            out.append(('recorder', argv))
        return out


@dataclass
class RobotOutcome:
    """What happened during one run of a robot."""

    played: bool = False
    interrupted: bool = False
    error: str | None = None
    #: The joints that went to fault after enable.
    faulted: list[str] = field(default_factory=list)
    #: Each joint's lateness (:data:`~pam_actuator.commands.bringup.LATENESS_KEYS`).
    lateness: dict[str, dict[str, float]] = field(default_factory=dict)


def run(args: argparse.Namespace) -> int:
    """Bring the robot up, play, record, stop, analyse."""
    from ..tools.rosutil import namespace_in_use
    from ..tools.suite import run_children

    plan = RobotPlan(args)
    spaces = [j.namespace for j in plan.local] + (
        [plan.robot.namespace] if plan.interface else [])
    taken = namespace_in_use(spaces)                  # one probe for every namespace
    if taken:
        print(f'pam-actuator bringup: error: a namespace of the robot is in use by '
              f'{", ".join(taken)}: stop that suite or give another namespace in the robot '
              'file', file=sys.stderr)
        return 2
    remote = [j.name for j in plan.robot.joints if j not in plan.local]
    print(f'robot {plan.robot.name}: joints here {", ".join(j.name for j in plan.local) or "none"}'
          + (f', elsewhere {", ".join(remote)}' if remote else '')
          + f'; {"lockstep" if plan.lockstep else "real time"}; robot interface '
          f'{"here" if plan.interface else "elsewhere"}; logs in {plan.log_dir}', flush=True)
    for entry in plan.local:
        p = plan.plans[entry.name]
        print(f'  {entry.name} in {p.namespace}: driver {p.driver}, {p.rate_hz:g} Hz, '
              f'{"composed" if p.composed else "four processes"}, '
              f'{p.settings["controller.type"]} controllers', flush=True)
    outcome, children, codes = run_children('pam-actuator bringup', plan.children(),
                                            plan.log_dir, lambda kids: _drive(plan, kids))
    failed = {name: code for name, code in codes.items() if code != 0}
    if plan.record_dir is not None:
        from .record import place_recording

        plan.record_dir = place_recording(plan.record_dir, plan.replaces, outcome.played)
    for name, late in outcome.lateness.items():
        if late:
            print_lateness(f'{name} lateness', late)
    unstable = _analyse(plan, outcome)
    if plan.temporary_bag:
        import shutil

        shutil.rmtree(plan.record_dir.parent, ignore_errors=True)
    if outcome.error:
        print(f'pam-actuator bringup: {outcome.error}', file=sys.stderr)
        return 1
    if outcome.faulted:
        print(f'pam-actuator bringup: joint(s) {", ".join(outcome.faulted)} went to fault '
              f'during the run (safe state); logs in {plan.log_dir}', file=sys.stderr)
        return 1
    if failed:
        return 1
    if unstable:
        print(f'pam-actuator bringup: the run was not stable on {", ".join(unstable)} (see the '
              'metrics)', file=sys.stderr)
    return 130 if outcome.interrupted and not outcome.played else 0


def _analyse(plan: RobotPlan, outcome: RobotOutcome) -> list[str]:
    """Each joint's metrics from the bag (printed; --plot, --json); the unstable joints."""
    if plan.record_dir is None or not (plan.record_dir / 'metadata.yaml').is_file():
        return []
    if not plan.temporary_bag:
        print(f'bag: {plan.record_dir}')
    if not ((plan.plot or plan.json) and outcome.played and plan.play):
        return []
    from .bringup import _run_info
    from .common import write_json
    from .plot import analyse

    out: dict[str, Any] = {}
    for entry in plan.robot.joints:
        p = plan.plans[entry.name]
        plot = None
        if plan.plot:
            path = Path(plan.plot)
            plot = str(path.with_name(f'{path.stem}_{entry.name}{path.suffix}'))
        print(f'joint {entry.name}:')
        try:
            out[entry.name] = analyse(
                plan.record_dir, p.scenario.settle_s, plan.duration_s, p.namespace, plot, None,
                extra={**_run_info(p), **outcome.lateness.get(entry.name, {})},
                probe_hz=twin_probe_hz(p.settings))
        except UsageError as e:
            if not (outcome.faulted or outcome.error):
                raise
            print(f'pam-actuator bringup: {entry.name}: no metrics: {e}', file=sys.stderr)
    if plan.json:
        write_json(plan.json, {'robot': plan.robot.name, 'joints': out})
        print(f'metrics written to {plan.json}')
    return [name for name, m in out.items() if m.get('stable') is False]


def _drive(plan: RobotPlan, children) -> RobotOutcome:
    """Discovery, lifecycle, enable, play, run on; what happened (never raises on a stop)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from ..tools.player import PLAYER_NODE_NAME
    from ..tools.rosutil import StopSignal, ros_context

    outcome = RobotOutcome()
    with StopSignal() as stop, ros_context() as context:
        executor = SingleThreadedExecutor(context=context)
        nodes = []
        sessions: dict[str, _Session] = {}
        for entry in plan.robot.joints:
            node = rclpy.create_node(f'{PLAYER_NODE_NAME}_bringup', namespace=entry.namespace,
                                     context=context, start_parameter_services=False)
            executor.add_node(node)
            nodes.append(node)
            mine = [c for c in children if c.name.startswith(entry.name + '.')]
            session = sessions[entry.name] = _Session(plan.plans[entry.name], mine, node,
                                                      executor)
            if session.relay is not None and plan.record_dir is not None:
                # several loops outrun one recorder: each waits until its setpoints are had
                session.relay.paced_by = session.setpoints
        robot_node = rclpy.create_node(f'{PLAYER_NODE_NAME}_bringup',
                                       namespace=plan.robot.namespace, context=context,
                                       start_parameter_services=False)
        executor.add_node(robot_node)
        nodes.append(robot_node)
        session = _RobotSession(plan, children, robot_node, sessions)
        try:
            starting = Waiter(session.spin, stop, session.dead)
            session.connect(starting)
            session.lifecycle_up(starting)
            session.enable(starting)
            outcome.played = True
            session.play(stop)
            if stop.is_set():
                outcome.interrupted = True
                print('stopping (signal)', flush=True)
        except Abort as e:
            outcome.error, outcome.interrupted = e.error, e.interrupted
        finally:
            for s in sessions.values():
                s.hardware.finishing = True
            session.finish()
            outcome.faulted = [n for n, s in sessions.items() if s.hardware.faulted]
            outcome.lateness = {n: s.hardware.lateness for n, s in sessions.items()
                                if s.hardware.lateness}
            for node in nodes:
                executor.remove_node(node)
                node.destroy_node()
    return outcome


class _RobotSession:
    """The robot's steps over the joints' :class:`~pam_actuator.commands.bringup._Session`
    (one per joint of the robot; the remote joints' are only watched)."""

    def __init__(self, plan: RobotPlan, children, node, sessions: dict[str, _Session]) -> None:
        from std_srvs.srv import SetBool

        from ..tools.player import RobotCommandPublisher

        self.plan, self.children, self.node, self.sessions = plan, children, node, sessions
        self.local = {j.name for j in plan.local}
        self.enable_client = node.create_client(SetBool, 'enable')
        self.commands = (RobotCommandPublisher(node, plan.robot.namespace,
                                               len(plan.robot.joints))
                         if plan.play and not plan.lockstep else None)
        self.failure: str | None = None

    def spin(self, timeout_s: float) -> None:
        """Process every node's callbacks for up to ``timeout_s`` (s)."""
        next(iter(self.sessions.values())).spin(timeout_s)

    def dead(self, when: str = 'during start-up') -> str | None:
        """The first child that exited, with the tail of its log, or None."""
        return first_dead(self.children, when)

    def missing(self) -> str | None:
        """What is still missing, or None when every joint and the robot are connected."""
        from ..nodes.robot_interface import NODE_NAME
        from .. import topics
        from ..tools.recorder import recorder_missing

        for name, s in self.sessions.items():
            what = s.missing()
            if what is not None:
                return f'{name}: {what}'
        if self.plan.interface or self.commands is not None:
            present = {n for n, ns in self.node.get_node_names_and_namespaces()
                       if ns == self.plan.robot.namespace}
            if NODE_NAME not in present:
                return f'the robot interface in {self.plan.robot.namespace}'
            if not self.enable_client.service_is_ready():
                return 'the robot interface\'s enable service'
            if self.commands is not None and not self.commands.matched():
                return 'the robot interface\'s joint_commands subscription'
        if self.plan.record_dir is not None:
            for entry in self.plan.robot.joints:
                what = recorder_missing(self.node, entry.namespace)
                if what:
                    return what
            return recorder_missing(self.node, self.plan.robot.namespace, topics.ROBOT_TYPES)
        return None

    def connect(self, waiter: Waiter) -> None:
        """Wait until every joint and the robot interface are up and connected."""
        wait_connected(waiter, self.missing, self.children, 'robot')

    def lifecycle_up(self, waiter: Waiter) -> None:
        """Configure and activate the joints of this host (the others' hosts do theirs)."""
        for name, s in self.sessions.items():
            if name in self.local:
                print(f'{name}:', end=' ', flush=True)
                s.lifecycle_up(waiter)

    def enable(self, waiter: Waiter) -> None:
        """Enable the robot through its interface (repeat until every joint accepts), or,
        without an interface here, wait for an enable from elsewhere."""
        plans = list(self.plan.plans.values())
        real_io = any(p.driver != 'twin' for p in plans) and not plans[0].enable_real_io
        if not self.plan.interface or real_io:
            print(f'waiting for an explicit enable, e.g. ros2 service call '
                  f'{self.plan.robot.namespace}/enable std_srvs/srv/SetBool "{{data: true}}"',
                  flush=True)
            waiter.wait_until(lambda: all(s.hardware.current == 'enabled'
                                          for s in self.sessions.values()), math.inf)
        else:
            enable_until_accepted(waiter, self.enable_client, 10.0, 'robot enable')
            print(f'robot {self.plan.robot.name} enabled', flush=True)
        for s in self.sessions.values():
            s.hardware.enabled_once = True

    def failed(self) -> bool:
        """A child exited (kept as :attr:`failure`), or a joint went to fault."""
        self.failure = self.dead('while running')
        return self.failure is not None or any(s.hardware.faulted
                                               for s in self.sessions.values())

    def play(self, stop) -> None:
        """Play every joint's scenario, or run on for the duration or until a stop."""
        from ..tools.player import MIN_RATE_HZ, play_lockstep_joints, play_robot

        plan = self.plan
        rate = max(max(p.rate_hz for p in plan.plans.values()), MIN_RATE_HZ)
        if plan.play and plan.lockstep:
            print(f'playing {", ".join(p.scenario.name for p in plan.plans.values())} for '
                  f'{plan.duration_s:g} s, each joint in its own loop', flush=True)
            plays = [(s.setpoints, s.plan.scenario, s.relay) for s in self.sessions.values()]
            play_lockstep_joints(self.node, plays, rate, stop, self.spin,
                                 duration_s=plan.duration_s, watch=self.failed,
                                 lead_s=1.0 / rate)
        elif plan.play:
            print(f'playing {", ".join(p.scenario.name for p in plan.plans.values())} for '
                  f'{plan.duration_s:g} s at {rate:g} Hz on {plan.robot.namespace}/joint_commands',
                  flush=True)
            play_robot(self.commands, [p.scenario for p in plan.plans.values()], rate, stop,
                       self.spin, duration_s=plan.duration_s, watch=self.failed)
        else:
            # serving a commander: a joint's fault is reported and the robot stays up, to be
            # reset and enabled again; only a child that exits ends the run
            print('running; Ctrl-C stops the robot' if plan.duration_s is None
                  else f'running for {plan.duration_s:g} s', flush=True)
            seen = {name: s.hardware.current for name, s in self.sessions.items()}

            def ended() -> bool:
                for name, s in self.sessions.items():
                    if s.hardware.current != seen[name]:
                        seen[name] = s.hardware.current
                        print(f'{name}: {seen[name]}', flush=True)
                self.failure = self.dead('while running')
                return stop.is_set() or self.failure is not None

            Waiter(self.spin).wait_until(ended, plan.duration_s or math.inf)
        if self.failure:
            raise Abort(self.failure)

    def finish(self) -> None:
        """The recorder first, then every joint disabled (each by its own enable service)."""
        stop_recorder(self.children, self.spin)
        for name, s in self.sessions.items():
            s.finish()
