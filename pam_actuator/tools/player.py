# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Setpoints on ``torque_reference`` / ``stiffness_reference``: once, or a scenario's profile.

Both topics are published reliable and transient-local with depth 1 (:func:`setpoint_qos`), so
the setpoint in force reaches a subscriber that joins late; the allocator holds it until the
next one.

A scenario is played at a fixed rate on one of two clocks:

* ``wall``: the monotonic clock, from the first publish; a sleep loop rather than an rclpy timer
  (it keeps the rate on a loaded machine, and a late tick still publishes the profile's value
  at the real time of publishing);
* ``sim``: the simulated time of a lockstep suite, followed through the loop rather than
  ``/clock``.  When the allocator has answered sample k (``force_references`` stamped with
  sample k's time) the player publishes the profile at sample k + 1 (``lead_s`` = one control
  period later): the allocator is done with sample k, so the setpoint can first count at
  k + 1, as in the offline loop.  Two ways:

  - *in the loop* (:class:`LockstepRelay`, what ``bringup --lockstep`` does): the allocator's
    ``force_references`` are remapped to :data:`RELAY_UPSTREAM` and the player passes them on
    to the force controllers only after it has published the next setpoint.  Sample k + 1
    cannot exist before that setpoint was sent, so every sample gets the profile at its own
    time, however the processes are scheduled: the run is sample-exact and reproducible, and
    in a bag the setpoint's publication time comes before the sample it counts for.
  - *following* (``pam-actuator setpoint --sim-time`` beside a running suite): the player
    only listens to ``force_references``; a player slower than the loop's round holds a
    sample longer.

  Time 0 is the first answered sample seen while playing.
"""

from __future__ import annotations

import math
import time
from typing import Callable

import numpy as np

from .. import topics
from ..sim.scenarios import Scenario
from .rosutil import StopSignal, setpoint_qos

__all__ = ['SetpointPublisher', 'LockstepRelay', 'play_scenario', 'PLAYER_NODE_NAME',
           'MIN_RATE_HZ', 'RELAY_UPSTREAM', 'RobotCommandPublisher', 'play_robot',
           'play_lockstep_joints']

PLAYER_NODE_NAME = 'pam_setpoint'
#: The lowest rate a profile is played at (Hz): the hold error of a 2.2 Hz, 15 N m sine at
#: 200 Hz is below 1 N m.
MIN_RATE_HZ = 200.0
#: Where the allocator's force references go in a lockstep suite whose player is in the loop.
RELAY_UPSTREAM = 'lockstep/allocator_force_references'
#: The longest a paced relay waits for its setpoints to be delivered, s.
PACE_TIMEOUT_S = 1.0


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
        """True once every publisher in ``which`` is matched with every subscription of its
        topic in the graph (at least one, and the node ``subscriber`` of this namespace among
        them, if given), so that what is published next reaches all of them: the allocator's
        subscription is volatile, it gets only what comes after the match."""
        for name in which:
            publisher = getattr(self, name)
            infos = self.node.get_subscriptions_info_by_topic(publisher.topic_name)
            if publisher.get_subscription_count() < max(1, len(infos)):
                return False
            if subscriber is not None and not any(
                    i.node_name == subscriber and i.node_namespace == self.node.get_namespace()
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


class LockstepRelay:
    """The setpoint player in a lockstep loop: the allocator's force references (remapped to
    ``upstream``) are passed on to ``force_references`` after :attr:`on_sample` has run.

    Both sides use the force references' QoS (reliable, transient local, depth 1).  The relay
    must be spun for as long as the suite runs: without it the force controllers get no
    reference and the hardware interface waits.
    """

    def __init__(self, node, upstream: str = RELAY_UPSTREAM) -> None:
        from sensor_msgs.msg import JointState

        from ..nodes.common import qos_latched

        qos = qos_latched()
        self.on_sample: Callable[[object], None] | None = None
        #: If set: each sample's references are passed on only once every subscriber of
        #: these setpoints has them, so that a recorder that falls behind holds the loop
        #: instead of losing messages (a recorder on a busy machine lost samples of three
        #: lockstep joints).  Each wait is about 10 ms (the readers' acknowledgement); waiting
        #: only every 8th sample, the recorder fell seconds behind and did not close its bag
        #: on SIGINT.
        self.paced_by: SetpointPublisher | None = None
        self.relayed = 0
        self.downstream = node.create_publisher(JointState, topics.FORCE_REFERENCES, qos)
        self.upstream = node.create_subscription(JointState, upstream, self._on_references, qos)

    def _on_references(self, msg) -> None:
        """First the next setpoint, then the references that let the loop go on."""
        if self.on_sample is not None:
            self.on_sample(msg)
            if self.paced_by is not None:
                self.paced_by.wait_delivered(PACE_TIMEOUT_S)
        self.downstream.publish(msg)
        self.relayed += 1


def play_scenario(node, publisher: SetpointPublisher, scenario: Scenario, rate_hz: float,
                  stop: StopSignal, clock: str = 'wall',
                  spin: Callable[[float], None] | None = None,
                  duration_s: float | None = None,
                  watch: Callable[[], bool] | None = None, lead_s: float = 0.0,
                  stall_s: float = 10.0, relay: LockstepRelay | None = None) -> float:
    """Publish the scenario's references at ``rate_hz`` until its end (or ``duration_s``).

    Parameters
    ----------
    node : rclpy.node.Node
        Needed for ``clock='sim'`` (the subscription that follows the loop).
    publisher : SetpointPublisher
    scenario : Scenario
    rate_hz : float >= MIN_RATE_HZ
    stop : StopSignal
        Ends the play early.
    clock : {'wall', 'sim'}
    spin : callable, optional
        ``spin(timeout_s)`` processes callbacks (needed for ``clock='sim'``; with ``'wall'``
        it is called while waiting for the next grid point).
    duration_s : float, optional
        Play this long instead of the scenario's duration; past the scenario's end its last
        values hold.
    watch : callable, optional
        Called about every 0.1 s; the play ends early when it returns True.
    lead_s : float >= 0, optional
        ``clock='sim'`` only: publish the profile this far ahead of the answered sample (s);
        one control period makes a lockstep run sample-exact (see the module docs).
    stall_s : float > 0, optional
        ``clock='sim'`` only: end the play when no sample was answered for this long (s).
    relay : LockstepRelay, optional
        ``clock='sim'`` only: play in the loop through this relay instead of following it.

    Returns
    -------
    float
        The profile time reached (s).
    """
    if clock not in ('wall', 'sim') or (clock == 'sim' and spin is None):
        raise ValueError(f'clock = {clock!r}: must be wall, or sim with a spin function')
    profile = _Profile(publisher, scenario,
                       scenario.duration_s if duration_s is None else duration_s, watch)
    if clock == 'wall':
        return _play_wall(profile, 1.0 / rate_hz, stop, spin)
    follower = _SimFollower(profile, 1.0 / rate_hz, lead_s)
    return follower.play(node, stop, spin, stall_s, relay)


class _Profile:
    """The references of a play by profile time, and the caller's watch, asked every 0.1 s."""

    def __init__(self, publisher: SetpointPublisher, scenario: Scenario, duration_s: float,
                 watch: Callable[[], bool] | None) -> None:
        self.publisher, self.scenario, self.duration_s = publisher, scenario, duration_s
        self.watch = watch
        self.next_watch_s = time.monotonic()

    def publish_at(self, t_s: float) -> None:
        """Publish the references at profile time ``t_s`` (past the end, the last ones)."""
        torque, stiffness = self.scenario.references(
            np.array([min(t_s, self.scenario.duration_s)]))
        self.publisher.publish(float(torque[0]), float(stiffness[0]))

    def watched(self) -> bool:
        """True when the watch, asked at most every 0.1 s, says the play must end."""
        if self.watch is None or time.monotonic() < self.next_watch_s:
            return False
        self.next_watch_s = time.monotonic() + 0.1
        return bool(self.watch())


def _play_wall(profile: _Profile, period_s: float, stop: StopSignal,
               spin: Callable[[float], None] | None) -> float:
    """Play on the monotonic clock from the first publish; returns the profile time reached."""
    duration = profile.duration_s
    start = time.monotonic()
    k = 0
    t = 0.0
    while not stop.is_set() and not profile.watched():
        t = time.monotonic() - start
        if t >= duration:
            break
        profile.publish_at(t)
        k = max(k + 1, int(t / period_s) + 1)     # skip grid points missed under load
        delay = start + k * period_s - time.monotonic()
        if delay > 0.0:
            # process callbacks while waiting (the caller follows the hardware's state)
            if spin is not None:
                spin(delay)
            else:
                stop.wait(delay)
    profile.publish_at(duration)
    return min(t, duration)


class _SimFollower:
    """A play on the simulated time of a lockstep suite: each answered sample moves it on.

    The state: the stamp of the first answered sample (the origin), the profile time reached,
    the next grid point (s), and the wall time of the last answered sample (a stalled suite
    ends the play).
    """

    def __init__(self, profile: _Profile, period_s: float, lead_s: float) -> None:
        self.profile, self.period_s, self.lead_s = profile, period_s, lead_s
        self.origin_s: float | None = None
        self.t_s = 0.0
        self.next_s = 0.0
        self.seen_s = time.monotonic()

    def on_answer(self, msg) -> None:
        """The allocator answered a sample: publish the profile at the next sample now."""
        now = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if self.origin_s is None:
            self.origin_s = now
        t = now - self.origin_s
        self.t_s = t
        self.seen_s = time.monotonic()
        if t < self.profile.duration_s and t + 1e-12 >= self.next_s:
            self.profile.publish_at(t + self.lead_s)
            self.next_s = (math.floor(t / self.period_s + 1e-9) + 1) * self.period_s

    def play(self, node, stop: StopSignal, spin: Callable[[float], None], stall_s: float,
             relay: LockstepRelay | None) -> float:
        """Play in the loop through ``relay``, or following ``force_references``; returns the
        profile time reached."""
        duration = self.profile.duration_s
        sub = None
        if relay is not None:
            relay.on_sample = self.on_answer
        else:
            from rclpy.qos import QoSProfile
            from sensor_msgs.msg import JointState

            # depth 1: a player that fell behind answers the newest sample, never a stale one
            sub = node.create_subscription(JointState, topics.FORCE_REFERENCES, self.on_answer,
                                           QoSProfile(depth=1))
        try:
            self.profile.publish_at(0.0)
            while not stop.is_set() and not self.profile.watched() and self.t_s < duration:
                spin(0.05)
                if time.monotonic() - self.seen_s > stall_s:
                    node.get_logger().error(f'no answered sample for {stall_s:g} s: the play '
                                            f'stops at {self.t_s:.3f} s')
                    break
            self.profile.publish_at(duration)
            return min(self.t_s, duration)
        finally:
            if relay is not None:
                relay.on_sample = None
            if sub is not None:
                node.destroy_subscription(sub)


class RobotCommandPublisher:
    """The ``joint_commands`` publisher of a robot interface (``nodes.robot_interface``):
    one message carries every joint's torque and stiffness setpoint."""

    def __init__(self, node, robot_namespace: str, joints: int) -> None:
        from std_msgs.msg import Float64MultiArray, MultiArrayDimension

        from ..nodes.common import qos_sample

        self._msg = Float64MultiArray()
        self._msg.layout.dim = [MultiArrayDimension(label='joint', size=joints, stride=2 * joints),
                                MultiArrayDimension(label='interface', size=2, stride=2)]
        self.joints = joints
        self.publisher = node.create_publisher(
            Float64MultiArray, f'{robot_namespace.rstrip("/")}/{topics.JOINT_COMMANDS}',
            qos_sample())

    def publish(self, values: list[float]) -> None:
        """``[tau_1, K_1, tau_2, K_2, ...]`` (N m, N m/rad) in the robot file's order."""
        self._msg.data = [float(v) for v in values]
        self.publisher.publish(self._msg)

    def matched(self) -> bool:
        """True once the robot interface's subscription is matched."""
        return self.publisher.get_subscription_count() >= 1


class _RobotProfile(_Profile):
    """The references of every joint at one profile time, as :class:`_Profile` for one."""

    def __init__(self, publisher: RobotCommandPublisher, scenarios: list[Scenario],
                 duration_s: float, watch: Callable[[], bool] | None) -> None:
        super().__init__(publisher, scenarios[0], duration_s, watch)
        self.scenarios = scenarios

    def publish_at(self, t_s: float) -> None:
        values: list[float] = []
        for scenario in self.scenarios:
            torque, stiffness = scenario.references(np.array([min(t_s, scenario.duration_s)]))
            values += [float(torque[0]), float(stiffness[0])]
        self.publisher.publish(values)


def play_robot(publisher: RobotCommandPublisher, scenarios: list[Scenario], rate_hz: float,
               stop: StopSignal, spin: Callable[[float], None] | None = None,
               duration_s: float | None = None,
               watch: Callable[[], bool] | None = None) -> float:
    """Play one scenario per joint on the robot's ``joint_commands``, on the wall clock, at
    ``rate_hz``; each joint past the end of its scenario holds its last values.  As
    :func:`play_scenario` with ``clock='wall'``; the duration defaults to the longest
    scenario's.  Returns the profile time reached (s)."""
    duration = max(s.duration_s for s in scenarios) if duration_s is None else duration_s
    profile = _RobotProfile(publisher, scenarios, duration, watch)
    return _play_wall(profile, 1.0 / rate_hz, stop, spin)


def play_lockstep_joints(node, plays: list[tuple[SetpointPublisher, Scenario, LockstepRelay]],
                         rate_hz: float, stop: StopSignal, spin: Callable[[float], None],
                         duration_s: float | None = None,
                         watch: Callable[[], bool] | None = None, lead_s: float = 0.0,
                         stall_s: float = 10.0) -> float:
    """Play several lockstep joints at once, each in its own loop through its relay (each
    joint has its own clock and goes at its own pace).  As :func:`play_scenario` with
    ``clock='sim'``; returns the profile time the slowest joint reached (s)."""
    duration = (max(s.duration_s for _, s, _ in plays) if duration_s is None else duration_s)
    followers = []
    for publisher, scenario, relay in plays:
        follower = _SimFollower(_Profile(publisher, scenario, duration, None), 1.0 / rate_hz,
                                lead_s)
        relay.on_sample = follower.on_answer
        followers.append((follower, relay))
    guard = _Profile(plays[0][0], plays[0][1], duration, watch)
    try:
        for follower, _ in followers:
            follower.profile.publish_at(0.0)
        while not stop.is_set() and not guard.watched():
            if all(f.t_s >= duration for f, _ in followers):
                break
            spin(0.05)
            stalled = [f for f, _ in followers
                       if f.t_s < duration and time.monotonic() - f.seen_s > stall_s]
            if stalled:
                node.get_logger().error(f'a joint answered no sample for {stall_s:g} s: the '
                                        f'play stops at {min(f.t_s for f, _ in followers):.3f} s')
                break
        for follower, _ in followers:
            follower.profile.publish_at(duration)
        return min(min(f.t_s, duration) for f, _ in followers)
    finally:
        for _, relay in followers:
            relay.on_sample = None
