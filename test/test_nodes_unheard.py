# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""What the nodes skip to save CPU, in-process: a topic nobody subscribes to is not built,
and a subscriber gets every message from its match on; the cheap node clock is the node
clock, in real time and in simulated time."""

from __future__ import annotations

import os
import time

import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.time import Time  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from pam_actuator import topics  # noqa: E402
from pam_actuator.nodes.common import ClockNs, qos_sample  # noqa: E402

from helpers import spin_until, tick  # noqa: E402

pytestmark = pytest.mark.ros

COMMAND_PA = (3.0e5, 2.0e5)


def test_the_cheap_clock_is_the_node_clock_in_real_time_and_in_simulated_time(ros_context):
    node = rclpy.create_node(f'clock_{os.getpid()}', context=ros_context)
    try:
        clock = node.get_clock()
        now_ns = ClockNs(clock)
        before = clock.now().nanoseconds
        cheap = now_ns()
        after = clock.now().nanoseconds
        assert before <= cheap <= after
        clock._set_ros_time_is_active(True)          # what use_sim_time's TimeSource does
        clock.set_ros_time_override(Time(nanoseconds=1_234_567_891))
        assert now_ns() == clock.now().nanoseconds == 1_234_567_891
        clock._set_ros_time_is_active(False)
        assert abs(now_ns() - time.time_ns()) < 1_000_000_000
        assert now_ns() >= after
    finally:
        node.destroy_node()


@pytest.fixture
def hardware(ros_context):
    from pam_actuator.nodes.hardware_interface import HardwareInterface

    node = HardwareInterface(context=ros_context, cli_args=[
        '--ros-args', '-r', f'__ns:=/unheard_{os.getpid()}', '-p', 'lockstep:=true',
        '-p', 'auto_enable:=true'])
    yield node
    node.destroy_node()


def test_valve_commands_and_the_twin_truth_are_built_only_for_a_subscriber(hardware,
                                                                           ros_context):
    truths = []
    inner = hardware.driver.truth
    hardware.driver.truth = lambda: truths.append(1) or inner()
    tick(hardware, 20, COMMAND_PA)
    assert truths == []                          # nobody listens: the twin is not asked

    user = rclpy.create_node('user', context=ros_context, namespace=hardware.get_namespace())
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(user)
    got: dict[str, list] = {topics.VALVE_COMMANDS: [], topics.TWIN_TRUTH: [],
                            topics.TWIN_STIFFNESS_TRUE: []}
    try:
        for name, kind in ((topics.VALVE_COMMANDS, JointState), (topics.TWIN_TRUTH, JointState),
                           (topics.TWIN_STIFFNESS_TRUE, Float64)):
            user.create_subscription(kind, name, got[name].append, qos_sample())
        s = hardware.samples
        spin_until(executor, lambda: all(p.get_subscription_count() == 1
                                         for p in (s.applied, s.truth, s.k_true)),
                   what='the user matched')
        rows = tick(hardware, 5, COMMAND_PA)        # (the answers tick too, in lockstep)
        n = len(rows)
        assert n >= 5
        spin_until(executor, lambda: all(len(v) >= n for v in got.values()),
                   what=f'{n} of each')
        assert len(truths) == n                      # one sample read and published per write
        # every one of the ticks since the match, as the valves got it
        effort = [tuple(m.effort) for m in got[topics.VALVE_COMMANDS]]
        assert effort == [(r[1], r[2]) for r in rows]
        assert all(len(m.effort) == 3 for m in got[topics.TWIN_TRUTH])
        assert len(got[topics.TWIN_TRUTH]) == len(got[topics.TWIN_STIFFNESS_TRUE]) == n
    finally:
        executor.remove_node(user)
        user.destroy_node()
