# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Joints of one robot per machine, and the robot's emergency stop (``bench --only robot``).

A robot of k composed twin joints at 500 Hz with its robot interface, whose ``joint_states``
this process subscribes as a whole-body controller would, for k = 1, 2, ... until a joint misses
more than 1 % of its deadlines (``robot_max_joints_500hz``), with the CPU each joint and the
interface take.  At the end of each window the robot's ``emergency_stop`` service is called
and the time until this process sees every joint's ``hardware_state`` at ``fault`` is taken:
the way there (the call, the interface, each joint's e-stop topic) and back (the state), on
one machine (``robot_estop_ms_max``; the transport's share is in the latency phase's floor).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from . import ros

__all__ = ['robot_max_joints']

ROBOT = 'bench_robot'


def _robot_file(folder: Path, namespaces: list[str]) -> Path:
    path = folder / 'robot.yaml'
    joints = ''.join(f'  - {{name: j{i}, namespace: {ns}, composed: true}}\n'
                     for i, ns in enumerate(namespaces, 1))
    path.write_text(f'robot: {{name: {ROBOT}, state_rate_hz: 100}}\njoints:\n{joints}')
    return path


class _EStop:
    """Subscribes the robot's state (before the window); calls its e-stop (after it)."""

    def __init__(self, namespaces: list[str]) -> None:
        self.namespaces = namespaces
        self.robot_states = 0

    def start(self, observer) -> None:
        from sensor_msgs.msg import JointState
        from std_srvs.srv import Trigger

        from ..nodes.common import qos_sample

        def on_state(msg) -> None:
            self.robot_states += 1
        observer.node.create_subscription(JointState, f'/{ROBOT}/joint_states', on_state,
                                          qos_sample())
        self.client = observer.node.create_client(Trigger, f'/{ROBOT}/emergency_stop')

    def finish(self, observer) -> dict:
        from std_srvs.srv import Trigger

        out = {'robot_states_received': self.robot_states}
        if not observer.spin_until(self.client.service_is_ready, 10.0):
            out['error'] = 'no robot e-stop service'
            return out
        before = {ns: len(observer.states[ns]) for ns in self.namespaces}
        seen: dict[str, float] = {}
        t0 = time.monotonic()
        future = self.client.call_async(Trigger.Request())

        def all_fault() -> bool:
            for ns in self.namespaces:
                if ns not in seen and 'fault' in observer.states[ns][before[ns]:]:
                    seen[ns] = time.monotonic() - t0
            return len(seen) == len(self.namespaces) and future.done()
        observer.spin_until(all_fault, 10.0)
        if len(seen) < len(self.namespaces):
            out['error'] = 'e-stop: not every joint reached fault within 10 s'
        else:
            out['estop_ms_max'] = 1e3 * max(seen.values())
            out['estop_ms'] = {ns: round(1e3 * s, 2) for ns, s in seen.items()}
        return out


def robot_max_joints(duration_s: float, rate_hz: float = 500.0, limit: int = 4,
                     miss_limit: float = 0.01) -> dict:
    """Robots of 1, 2, ... composed joints and their robot interface until a joint misses
    more than ``miss_limit`` of its deadlines (module docs)."""
    from ..nodes.robot_interface import NODE_NAME
    from ..tools.suite import find_executable, ros_args

    best = 0
    trials = []
    estop = None
    errors: list[str] = []
    with tempfile.TemporaryDirectory(prefix='pam_actuator_bench_robot_') as folder:
        for k in range(1, limit + 1):
            names = [f'/bench_robot_j{i}' for i in range(1, k + 1)]
            path = _robot_file(Path(folder), names)
            groups = {ns: ros._joint_children(ns, rate_hz, composed=True) for ns in names}
            groups[names[0]] = groups[names[0]] + [(
                'robot_interface', [find_executable('robot_interface')] + ros_args(
                    f'/{ROBOT}', NODE_NAME, [], {'robot_file': str(path)}))]
            hook = _EStop(names)
            r = ros._run(groups, {ns: rate_hz for ns in names}, duration_s, ros._log_dir(),
                         hook)
            misses = [r[ns]['deadline_miss_fraction'] if ns in r else 1.0 for ns in names]
            worst = max(misses)
            h = r.get('hook', {})
            cpu = {ns: r[ns]['cpu_percent'] for ns in names if ns in r}
            trials.append({'joints': k, 'worst_deadline_miss_fraction': worst,
                           'cpu_percent': cpu, 'estop_ms': h.get('estop_ms'),
                           'robot_states_received': h.get('robot_states_received'),
                           'errors': r['errors'] + ([h['error']] if 'error' in h else [])})
            if h.get('estop_ms_max') is not None:
                estop = h['estop_ms_max']
            if worst > miss_limit or r['errors']:
                errors += r['errors']
                break
            best = k
    per_joint = [t['cpu_percent'] for t in trials]
    return {'robot_max_joints_500hz': best, 'robot_trials': trials,
            'robot_estop_ms_max': estop, 'robot_cpu_percent': per_joint[-1] if per_joint
            else None, 'errors': errors}
