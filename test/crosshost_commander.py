# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""The commander of test_crosshost_process.py: a whole-body controller on its own host.

Run inside the commander's namespace: ``python crosshost_commander.py ROBOT_NS NAME=NS ...``
(the robot interface's namespace, then each joint's name and namespace in the robot file's
order).  It commands through the robot interface (``joint_commands``, ``enable``, ``reset``,
``emergency_stop``, ``joint_states``) and watches each joint's own ``hardware_state`` and
``diagnostics``.  One command a line on stdin, one JSON object a line on stdout (monotonic
times, s):

``setpoints T1 K1 T2 K2 ...``  publish these on joint_commands at 50 Hz from now on
                               (N m, N m/rad; ``setpoints none``: stop)
``enable`` / ``reset``         call the robot's service (enable retried up to 10 s)
``estop``                      call the robot's emergency_stop; answers when every joint's
                               hardware_state says fault, with the times
``track S``                    per joint: the measured torque (the robot's joint_states) over
                               the last S s against the torque sent: mean, RMS error, samples
``status``                     per joint: hardware_state and its newest diagnostics message
``wait_setpoints``             until every joint's diagnostics say a setpoint arrived within
                               0.2 s (``setpoint_age_s``): the setpoints reach the joints
"""

from __future__ import annotations

import json
import math
import queue
import sys
import threading
import time
from collections import deque


def say(**values) -> None:
    sys.stdout.write(json.dumps(values) + '\n')
    sys.stdout.flush()


def main(robot_ns: str, joint_args: list[str]) -> int:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from std_srvs.srv import SetBool, Trigger

    from pam_actuator.nodes.common import qos_diagnostics, qos_latched, qos_sample
    from pam_actuator.tools.player import RobotCommandPublisher

    rclpy.init()
    node = rclpy.create_node('crosshost_commander')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    names = [a.split('=', 1)[0] for a in joint_args]
    joints = {name: {'state': None, 'diag': '', 'age': None, 'efforts': deque(maxlen=5000)}
              for name in names}
    commands = RobotCommandPublisher(node, robot_ns, len(names))
    send: list[float] | None = None
    enable = node.create_client(SetBool, f'{robot_ns}/enable')
    reset = node.create_client(Trigger, f'{robot_ns}/reset')
    estop = node.create_client(Trigger, f'{robot_ns}/emergency_stop')

    for arg in joint_args:
        name, ns = arg.split('=', 1)
        j = joints[name]

        def on_state(msg, name=name, j=j) -> None:
            if msg.data != j['state']:
                j['state'] = msg.data
                say(state=msg.data, joint=name, t=time.monotonic())

        def on_diag(msg, j=j) -> None:
            for s in msg.status:
                if s.name.endswith(': hardware'):
                    j['diag'] = s.message
                    age = next((v.value for v in s.values if v.key == 'setpoint_age_s'), None)
                    try:
                        j['age'] = float(age)
                    except (TypeError, ValueError):
                        j['age'] = None

        node.create_subscription(String, f'{ns}/hardware_state', on_state, qos_latched(10))
        node.create_subscription(DiagnosticArray, f'{ns}/diagnostics', on_diag,
                                 qos_diagnostics())

    def on_joints(msg) -> None:
        now = time.monotonic()
        for name, effort in zip(msg.name, msg.effort):
            if name in joints:
                joints[name]['efforts'].append((now, effort))

    node.create_subscription(JointState, f'{robot_ns}/joint_states', on_joints, qos_sample())

    lines: queue.Queue = queue.Queue()

    def read_stdin() -> None:
        for line in sys.stdin:
            lines.put(line.split())
        lines.put(['quit'])

    threading.Thread(target=read_stdin, daemon=True).start()
    period = 1.0 / 50.0
    next_send = time.monotonic()

    def publish() -> None:
        nonlocal next_send
        now = time.monotonic()
        if send is None or now < next_send:
            return
        next_send = max(next_send + period, now)
        commands.publish(send)

    def spin(seconds: float) -> None:
        end = time.monotonic() + seconds
        while True:
            publish()
            executor.spin_once(timeout_sec=0.002)
            if time.monotonic() >= end:
                return

    def call(client, request, timeout_s: float = 10.0):
        end = time.monotonic() + timeout_s
        while not client.service_is_ready():
            if time.monotonic() > end:
                return None
            spin(0.02)
        future = client.call_async(request)
        while not future.done():
            if time.monotonic() > end:
                return None
            spin(0.002)
        return future.result()

    def ready() -> bool:
        return (all(j['state'] is not None for j in joints.values())
                and enable.service_is_ready() and commands.matched())

    end = time.monotonic() + 120.0
    while not ready() and time.monotonic() < end:
        spin(0.05)
    say(ready=ready(), states={n: j['state'] for n, j in joints.items()})
    try:
        while True:
            try:
                words = lines.get_nowait()
            except queue.Empty:
                spin(0.01)
                continue
            if not words:
                continue
            what, args = words[0], words[1:]
            if what == 'quit':
                return 0
            if what == 'setpoints':
                send = None if args == ['none'] else [float(a) for a in args]
                say(ok=what)
            elif what == 'enable':
                end = time.monotonic() + 10.0
                answer = call(enable, SetBool.Request(data=True))
                while (answer is None or not answer.success) and time.monotonic() < end:
                    spin(0.1)
                    answer = call(enable, SetBool.Request(data=True))
                say(ok=what, answer=None if answer is None else [answer.success,
                                                                 answer.message])
            elif what == 'reset':
                answer = call(reset, Trigger.Request())
                say(ok=what, answer=None if answer is None else [answer.success,
                                                                 answer.message])
            elif what == 'estop':
                asked = time.monotonic()
                future = estop.call_async(Trigger.Request())
                seen = {}
                end = asked + 10.0
                while len(seen) < len(joints) and time.monotonic() < end:
                    executor.spin_once(timeout_sec=0.001)
                    for name, j in joints.items():
                        if name not in seen and j['state'] == 'fault':
                            seen[name] = time.monotonic()
                spin(0.2)
                say(ok=what, asked=asked, fault_seen=seen,
                    answered=future.done() and future.result().success)
            elif what == 'track':
                window = float(args[0])
                now = time.monotonic()
                out = {}
                for k, (name, j) in enumerate(joints.items()):
                    sent = send[2 * k] if send is not None else 0.0
                    e = [x for t, x in j['efforts'] if t >= now - window]
                    out[name] = {'sent': sent, 'samples': len(e),
                                 'mean': sum(e) / len(e) if e else None,
                                 'rms_error': (math.sqrt(sum((x - sent) ** 2 for x in e)
                                                         / len(e)) if e else None)}
                say(ok=what, joints=out)
            elif what == 'wait_setpoints':
                for j in joints.values():
                    j['age'] = None
                end = time.monotonic() + 60.0
                while (not all(j['age'] is not None and j['age'] < 0.2 for j in joints.values())
                       and time.monotonic() < end):
                    spin(0.05)
                say(ok=what, ages={n: j['age'] for n, j in joints.items()})
            elif what == 'status':
                say(ok=what, joints={n: {'state': j['state'], 'diagnostics': j['diag']}
                                     for n, j in joints.items()})
            else:
                say(error=f'unknown command {what!r}')
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main(sys.argv[1], sys.argv[2:]))
