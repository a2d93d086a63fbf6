# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Setpoints on ``torque_reference`` / ``stiffness_reference``: once, or a scenario's profile.

Both topics are published reliable and transient-local with depth 1 (:func:`setpoint_qos`), so
the setpoint in force reaches a subscriber that joins late; the allocator holds it until the
next one.

A scenario is played at a fixed rate on one of two clocks:

* ``wall``: the monotonic clock, from the first publish; a sleep loop rather than an rclpy timer
  (it keeps the rate on a loaded machine, and a late tick still publishes the profile's value
  at the real time of publishing);
* ``sim``: ``/clock`` (lockstep mode), from the first clock message after the start; a value is
  published each time simulated time passes the next point of the rate's grid.
"""

from __future__ import annotations

import math
import time
from typing import Callable

import numpy as np

from .. import topics
from ..core.scenarios import Scenario
from .rosutil import StopSignal, setpoint_qos

__all__ = ['SetpointPublisher', 'play_scenario', 'PLAYER_NODE_NAME', 'MIN_RATE_HZ']

PLAYER_NODE_NAME = 'pam_setpoint'
#: The lowest rate a profile is played at (Hz): the hold error of a 2.2 Hz, 15 N m sine at
#: 200 Hz is below 1 N m.
MIN_RATE_HZ = 200.0


class SetpointPublisher:
    """The two setpoint publishers of one suite (relative names in the node's namespace)."""

    def __init__(self, node) -> None:
        from std_msgs.msg import Float64

        self._float64 = Float64
        self.node = node
        self.torque = node.create_publisher(Float64, topics.TORQUE_REFERENCE, setpoint_qos())
        self.stiffness = node.create_publisher(Float64, topics.STIFFNESS_REFERENCE,
                                               setpoint_qos())

    def publish(self, torque_nm: float | None = None,
                stiffness_nm_per_rad: float | None = None) -> None:
        """Publish the given setpoint(s)."""
        if torque_nm is not None:
            self.torque.publish(self._float64(data=float(torque_nm)))
        if stiffness_nm_per_rad is not None:
            self.stiffness.publish(self._float64(data=float(stiffness_nm_per_rad)))

    def matched(self, which: tuple[str, ...] = ('torque', 'stiffness'),
                subscriber: str | None = None) -> bool:
        """True once every publisher in ``which`` sees a subscriber (the node ``subscriber``
        of this namespace, if given)."""
        for name in which:
            publisher = getattr(self, name)
            if subscriber is None:
                if publisher.get_subscription_count() < 1:
                    return False
                continue
            infos = self.node.get_subscriptions_info_by_topic(publisher.topic_name)
            if not any(i.node_name == subscriber and i.node_namespace == self.node.get_namespace()
                       for i in infos):
                return False
        return True

    def wait_matched(self, timeout_s: float, stop: StopSignal,
                     which: tuple[str, ...] = ('torque', 'stiffness'),
                     subscriber: str | None = None) -> bool:
        """Wait up to ``timeout_s`` (s) for :meth:`matched`; False on timeout or stop."""
        deadline = time.monotonic() + timeout_s
        while not self.matched(which, subscriber):
            if time.monotonic() >= deadline or stop.wait(0.02):
                return False
        return True

    def wait_delivered(self, timeout_s: float,
                       which: tuple[str, ...] = ('torque', 'stiffness')) -> bool:
        """Wait until every matched subscriber acknowledged what was published (reliable QoS)."""
        from rclpy.duration import Duration

        deadline = time.monotonic() + timeout_s
        ok = True
        for name in which:
            left = max(0.0, deadline - time.monotonic())
            ok = getattr(self, name).wait_for_all_acked(Duration(seconds=left)) and ok
        return ok


def play_scenario(node, publisher: SetpointPublisher, scenario: Scenario, rate_hz: float,
                  stop: StopSignal, clock: str = 'wall',
                  spin: Callable[[float], None] | None = None,
                  duration_s: float | None = None,
                  watch: Callable[[], bool] | None = None) -> float:
    """Publish the scenario's references at ``rate_hz`` until its end (or ``duration_s``).

    Parameters
    ----------
    node : rclpy.node.Node
        Needed for ``clock='sim'`` (the /clock subscription).
    publisher : SetpointPublisher
    scenario : Scenario
    rate_hz : float >= MIN_RATE_HZ
    stop : StopSignal
        Ends the play early.
    clock : {'wall', 'sim'}
    spin : callable, optional
        ``spin(timeout_s)`` processes callbacks (needed for ``clock='sim'``).
    duration_s : float, optional
        Play this long instead of the scenario's duration; past the scenario's end its last
        values hold.
    watch : callable, optional
        Called about every 0.1 s; the play ends early when it returns True.

    Returns
    -------
    float
        The profile time reached (s).
    """
    duration = scenario.duration_s if duration_s is None else duration_s
    period = 1.0 / rate_hz
    next_watch = [time.monotonic()]

    def publish_at(t_s: float) -> None:
        tq, k = scenario.references(np.array([min(t_s, scenario.duration_s)]))
        publisher.publish(float(tq[0]), float(k[0]))

    def watched() -> bool:
        if watch is None or time.monotonic() < next_watch[0]:
            return False
        next_watch[0] = time.monotonic() + 0.1
        return bool(watch())

    if clock == 'wall':
        start = time.monotonic()
        k = 0
        t = 0.0
        while not stop.is_set() and not watched():
            t = time.monotonic() - start
            if t >= duration:
                break
            publish_at(t)
            k = max(k + 1, int(t / period) + 1)     # skip grid points missed under load
            delay = start + k * period - time.monotonic()
            if delay > 0.0:
                stop.wait(delay)
        publish_at(duration)
        return min(t, duration)
    if clock != 'sim' or spin is None:
        raise ValueError(f'clock = {clock!r}: must be wall, or sim with a spin function')
    from rosgraph_msgs.msg import Clock
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    now: dict[str, float] = {}

    def on_clock(msg) -> None:
        """Latest simulated time (s)."""
        now['t'] = msg.clock.sec + msg.clock.nanosec * 1e-9

    sub = node.create_subscription(Clock, '/clock', on_clock,
                                   QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    try:
        t = 0.0
        next_t = 0.0
        start = None
        publish_at(0.0)
        while not stop.is_set() and not watched():
            spin(0.05)
            if 't' not in now:
                continue
            if start is None:
                start = now['t']
            t = now['t'] - start
            if t >= duration:
                break
            if t + 1e-12 >= next_t:
                publish_at(t)
                next_t = (math.floor(t / period + 1e-9) + 1) * period
        publish_at(duration)
        return min(t, duration)
    finally:
        node.destroy_subscription(sub)
