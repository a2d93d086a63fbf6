# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""The commander of test_crosshost_process.py: a whole-body controller's part, on its host.

Run inside the commander's namespace: ``python crosshost_commander.py NS [NS ...]``.  Reads
one command a line on stdin, answers one JSON object a line on stdout (monotonic times, s):

``setpoints NS T K ...``  publish torque T (N m) and stiffness K (N m/rad) to joint NS at 50 Hz,
                          from now on (``setpoints NS none``: stop)
``enable`` / ``reset``    call the service on every joint (enable retried up to 10 s)
``estop``                 call every joint's emergency_stop; answers when every joint's
                          hardware_state says fault, with the times
``track S``               per joint: the measured torque (joint_states effort) over the last S s
                          against the torque sent: mean, RMS error, samples
``status``                per joint: hardware_state and the newest diagnostics message
Every hardware_state change is also printed as it comes: ``{"state": ..., "joint": ..., "t":}``.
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


def main(namespaces: list[str]) -> int:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, String
    from std_srvs.srv import SetBool, Trigger

    from pam_actuator.nodes.common import qos_diagnostics, qos_latched, qos_sample
    from pam_actuator.tools.rosutil import setpoint_qos

    rclpy.init()
    node = rclpy.create_node('crosshost_commander')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    joints = {}
    for ns in namespaces:
        j = {'state': None, 'diag': '', 'efforts': deque(maxlen=5000), 'send': None,
             'torque': node.create_publisher(Float64, f'{ns}/torque_reference', setpoint_qos()),
             'stiffness': node.create_publisher(Float64, f'{ns}/stiffness_reference',
                                                setpoint_qos()),
             'enable': node.create_client(SetBool, f'{ns}/enable'),
             'reset': node.create_client(Trigger, f'{ns}/reset'),
             'estop': node.create_client(Trigger, f'{ns}/emergency_stop')}
        joints[ns] = j

        def on_state(msg, ns=ns, j=j) -> None:
            if msg.data != j['state']:
                j['state'] = msg.data
                say(state=msg.data, joint=ns, t=time.monotonic())

        def on_joint(msg, j=j) -> None:
            if msg.effort:
                j['efforts'].append((time.monotonic(), msg.effort[0]))

        def on_diag(msg, j=j) -> None:
            for s in msg.status:
                if s.name.endswith(': hardware'):
                    j['diag'] = s.message

        node.create_subscription(String, f'{ns}/hardware_state', on_state, qos_latched(10))
        node.create_subscription(JointState, f'{ns}/joint_states', on_joint, qos_sample())
        node.create_subscription(DiagnosticArray, f'{ns}/diagnostics', on_diag,
                                 qos_diagnostics())

    commands: queue.Queue = queue.Queue()

    def read_stdin() -> None:
        for line in sys.stdin:
            commands.put(line.split())
        commands.put(['quit'])

    threading.Thread(target=read_stdin, daemon=True).start()
    period = 1.0 / 50.0
    next_send = time.monotonic()

    def spin(seconds: float) -> None:
        end = time.monotonic() + seconds
        while True:
            publish()
            executor.spin_once(timeout_sec=0.005)
            if time.monotonic() >= end:
                return

    def publish() -> None:
        nonlocal next_send
        now = time.monotonic()
        if now < next_send:
            return
        next_send = max(next_send + period, now)
        for j in joints.values():
            if j['send'] is not None:
                j['torque'].publish(Float64(data=j['send'][0]))
                j['stiffness'].publish(Float64(data=j['send'][1]))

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
            spin(0.005)
        return future.result()

    def ready() -> bool:
        return all(j['state'] is not None and j['enable'].service_is_ready()
                   for j in joints.values())

    end = time.monotonic() + 90.0
    while not ready() and time.monotonic() < end:
        spin(0.05)
    say(ready=ready(), states={ns: j['state'] for ns, j in joints.items()})
    try:
        while True:
            try:
                words = commands.get_nowait()
            except queue.Empty:
                spin(0.01)
                continue
            if not words:
                continue
            what, args = words[0], words[1:]
            if what == 'quit':
                return 0
            if what == 'setpoints':
                for k in range(0, len(args), 3):
                    j = joints[args[k]]
                    j['send'] = (None if args[k + 1] == 'none'
                                 else (float(args[k + 1]), float(args[k + 2])))
                say(ok=what)
            elif what == 'enable':
                answers = {}
                for ns, j in joints.items():
                    end = time.monotonic() + 10.0
                    answer = call(j['enable'], SetBool.Request(data=True))
                    while (answer is None or not answer.success) and time.monotonic() < end:
                        spin(0.1)
                        answer = call(j['enable'], SetBool.Request(data=True))
                    answers[ns] = None if answer is None else [answer.success, answer.message]
                say(ok=what, answers=answers)
            elif what == 'reset':
                answers = {}
                for ns, j in joints.items():
                    answer = call(j['reset'], Trigger.Request())
                    answers[ns] = None if answer is None else [answer.success, answer.message]
                say(ok=what, answers=answers)
            elif what == 'estop':
                asked = time.monotonic()
                futures = {ns: j['estop'].call_async(Trigger.Request())
                           for ns, j in joints.items()}
                seen = {}
                end = asked + 10.0
                while len(seen) < len(joints) and time.monotonic() < end:
                    executor.spin_once(timeout_sec=0.001)
                    for ns, j in joints.items():
                        if ns not in seen and j['state'] == 'fault':
                            seen[ns] = time.monotonic()
                spin(0.1)
                say(ok=what, asked=asked, fault_seen=seen,
                    answered={ns: f.done() and f.result().success for ns, f in futures.items()})
            elif what == 'track':
                window = float(args[0])
                now = time.monotonic()
                out = {}
                for ns, j in joints.items():
                    sent = j['send'][0] if j['send'] is not None else 0.0
                    e = [x for t, x in j['efforts'] if t >= now - window]
                    out[ns] = {'sent': sent, 'samples': len(e),
                               'mean': sum(e) / len(e) if e else None,
                               'rms_error': (math.sqrt(sum((x - sent) ** 2 for x in e) / len(e))
                                             if e else None)}
                say(ok=what, joints=out)
            elif what == 'status':
                say(ok=what, joints={ns: {'state': j['state'], 'diagnostics': j['diag']}
                                     for ns, j in joints.items()})
            else:
                say(error=f'unknown command {what!r}')
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
