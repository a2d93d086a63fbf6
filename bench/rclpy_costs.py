# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""What rclpy itself costs per control period on this machine, without any of the nodes.

Prints the median of ``--repeat`` runs of: building a ``sensor_msgs/JointState`` of two
joints, publishing one with no subscriber, publishing a Float64, and the CPU that a timer
with an empty callback takes at ``--rate-hz`` under the EventsExecutor (``spin_once`` loop,
as the nodes spin) and the SingleThreadedExecutor.  These are the floor under every figure
of ``pam-actuator bench``: the hardware interface publishes five messages and takes one timer
tick per period.

    .venv/bin/python bench/rclpy_costs.py [--rate-hz 1000] [--seconds 3] [--repeat 3]

Runs in a ROS domain of its own on this host only (as the bench does).
"""

from __future__ import annotations

import argparse
import statistics
import time

from pam_actuator.bench.ros import prepare_environment


def _per_call_us(f, n: int = 5000) -> float:
    t = time.perf_counter()
    for _ in range(n):
        f()
    return (time.perf_counter() - t) / n * 1e6


def message_costs(node) -> dict[str, float]:
    """µs per call: build a JointState, publish it (no subscriber), publish a Float64."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    pub = node.create_publisher(JointState, 'rclpy_costs/joint', 10)
    pub_f = node.create_publisher(Float64, 'rclpy_costs/float', 10)

    def build():
        m = JointState()
        m.name = ['muscle_a', 'muscle_b']
        m.position = [0.1, 0.2]
        m.velocity = [0.0, 0.0]
        m.effort = [1.0, 2.0]
        return m

    msg, f = build(), Float64(data=1.0)
    out = {'build_joint_state_us': _per_call_us(build),
           'publish_joint_state_us': _per_call_us(lambda: pub.publish(msg)),
           'publish_float64_us': _per_call_us(lambda: pub_f.publish(f))}
    node.destroy_publisher(pub)
    node.destroy_publisher(pub_f)
    return out


def timer_cost(kind: str, rate_hz: float, seconds: float) -> dict[str, float]:
    """CPU % of one core and µs per tick of an empty timer callback at ``rate_hz``."""
    import rclpy
    from rclpy.context import Context

    from pam_actuator.nodes.common import make_executor

    context = Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('rclpy_costs_timer', context=context)
        ticks = [0]
        node.create_timer(1.0 / rate_hz, lambda: ticks.__setitem__(0, ticks[0] + 1))
        executor = make_executor(kind, context)
        executor.add_node(node)
        cpu0, wall0 = time.process_time(), time.monotonic()
        while time.monotonic() - wall0 < seconds:
            executor.spin_once(timeout_sec=0.1)
        cpu, wall = time.process_time() - cpu0, time.monotonic() - wall0
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    return {'cpu_percent': 100.0 * cpu / wall, 'us_per_tick': cpu / max(ticks[0], 1) * 1e6,
            'ticks_per_s': ticks[0] / wall}


def main() -> None:
    """Print the figures."""
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--rate-hz', type=float, default=1000.0)
    p.add_argument('--seconds', type=float, default=3.0)
    p.add_argument('--repeat', type=int, default=3)
    a = p.parse_args()
    prepare_environment()
    import rclpy
    from rclpy.context import Context

    runs: dict[str, list[float]] = {}
    for _ in range(a.repeat):
        context = Context()
        rclpy.init(context=context)
        node = rclpy.create_node('rclpy_costs', context=context)
        for k, v in message_costs(node).items():
            runs.setdefault(k, []).append(v)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        for kind in ('events', 'single'):
            for k, v in timer_cost(kind, a.rate_hz, a.seconds).items():
                runs.setdefault(f'timer_{kind}_{k}', []).append(v)
    print(f'median of {a.repeat} runs; timers at {a.rate_hz:g} Hz for {a.seconds:g} s')
    for k, v in runs.items():
        print(f'  {k:<34} {statistics.median(v):9.1f}   (runs: '
              + ', '.join(f'{x:.1f}' for x in v) + ')')


if __name__ == '__main__':
    main()
