# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Fault reactions of the suite as separate processes on the twin (lockstep, 500 Hz).

The twin driver logs every valve write (``faults.twin_write_log``: twin time, P_a, P_b and the
monotonic wall time, which is the same clock in every process), so each test reads what the
hardware interface actually wrote, and when.  Lockstep makes the counts exact on a loaded
machine: a tick happens when both force controllers have answered a sample, or, when one is
missing, after ``lockstep_patience_s`` of wall time, and the command watchdog counts those
ticks in twin time.

Each test run has its own ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (the
``ros_env`` fixture).
"""

from __future__ import annotations

import math
import os
import re
import signal
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rclpy')

from pam_actuator import topics  # noqa: E402
from pam_actuator.supervisor.detector import DetectorConfig  # noqa: E402
from pam_actuator.core.params import Settings  # noqa: E402
from pam_actuator.nodes.common import stamp_ns  # noqa: E402
from pam_actuator.nodes.params import NODE_SPEC  # noqa: E402
from pam_actuator.tools.suite import (NODE_NAMES, find_executable, ros_args,  # noqa: E402
                                      start_child, stop_children)

RATE_HZ = 500.0
DT_S = 1.0 / RATE_HZ
#: Wall time the hardware waits for an answer before ticking on without it.  Long: once it runs
#: out the loop ticks at the timer's pace and, on a loaded machine, the answers may not catch
#: up again (see the report on lockstep start-up); the kill test counts ticks after it.
PATIENCE_S = 3.0
TORQUE_NM, STIFFNESS = 5.0, 60.0


pytestmark = [pytest.mark.ros, pytest.mark.process]


class Observer:
    """The test's own node (private context): state, diagnostics, samples, services."""

    def __init__(self, namespace: str) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool, Float64, String
        from std_srvs.srv import SetBool, Trigger

        from pam_actuator.nodes.common import qos_diagnostics, qos_latched, qos_sample

        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('fault_test_observer', namespace=namespace,
                                      context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.state = None
        self.diagnostics: list = []
        self.sample_time_s = -1.0
        n = self.node
        n.create_subscription(String, topics.HARDWARE_STATE, self._on_state, qos_latched())
        n.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diag,
                              qos_diagnostics())
        n.create_subscription(JointState, topics.JOINT_STATES, self._on_joint, qos_sample())
        #: Measured pressures by sample: rows (twin time s, P_a Pa, P_b Pa).
        self.pressures: list[tuple[float, float, float]] = []
        # deep: the executor spins only while the test waits, and every sample is wanted
        n.create_subscription(JointState, topics.MUSCLE_PRESSURES, self._on_pressures,
                              QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE))
        self.torque = n.create_publisher(Float64, topics.TORQUE_REFERENCE, qos_latched())
        self.stiffness = n.create_publisher(Float64, topics.STIFFNESS_REFERENCE, qos_latched())
        self.estop_topic = n.create_publisher(Bool, topics.EMERGENCY_STOP, 10)
        self.enable = n.create_client(SetBool, 'enable')
        self.reset = n.create_client(Trigger, 'reset')
        self.estop = n.create_client(Trigger, 'emergency_stop')
        self._Float64, self._Bool = Float64, Bool
        self._SetBool, self._Trigger = SetBool, Trigger

    def _on_state(self, msg) -> None:
        self.state = msg.data

    def _on_diag(self, msg) -> None:
        for s in msg.status:
            if s.name.endswith(': hardware'):
                self.diagnostics.append(s)

    def _on_pressures(self, msg) -> None:
        self.pressures.append((stamp_ns(msg.header.stamp) * 1e-9, msg.effort[0], msg.effort[1]))

    def _on_joint(self, msg) -> None:
        self.sample_time_s = stamp_ns(msg.header.stamp) * 1e-9

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def wait(self, predicate, timeout_s: float, what: str) -> None:
        end = time.monotonic() + timeout_s
        while not predicate():
            assert time.monotonic() < end, (f'timed out after {timeout_s} s waiting for {what}; '
                                            f'state {self.state}, twin time '
                                            f'{self.sample_time_s} s, last error '
                                            f'{getattr(self.last_error(), "message", None)}')
            self.executor.spin_once(timeout_sec=0.02)

    def call(self, client, request, timeout_s: float = 10.0):
        self.wait(client.service_is_ready, timeout_s, f'service {client.srv_name}')
        future = client.call_async(request)
        self.wait(future.done, timeout_s, f'answer of {client.srv_name}')
        return future.result()

    def call_enable(self, on: bool = True):
        return self.call(self.enable, self._SetBool.Request(data=on))

    def call_trigger(self, client):
        return self.call(client, self._Trigger.Request())

    def setpoints(self, torque_nm: float = TORQUE_NM, stiffness: float = STIFFNESS) -> None:
        self.torque.publish(self._Float64(data=torque_nm))
        self.stiffness.publish(self._Float64(data=stiffness))

    def wait_twin_time(self, t_s: float, timeout_s: float = 30.0) -> None:
        self.wait(lambda: self.sample_time_s >= t_s, timeout_s, f'twin time {t_s} s')

    def last_error(self):
        errors = [s for s in self.diagnostics if s.level == bytes([2])]
        return errors[-1] if errors else None

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class Suite:
    """hardware_interface, two force controllers and the allocator, each its own process."""

    def __init__(self, tmp_path: Path, env: dict, namespace: str, **hardware) -> None:
        self.tmp = tmp_path
        self.env = env
        self.namespace = namespace
        self.log = tmp_path / 'writes.csv'
        common = {'controller.rate_hz': RATE_HZ}
        hw = dict(common, lockstep=True, auto_enable=True, lockstep_patience_s=PATIENCE_S,
                  **{'faults.twin_write_log': str(self.log)})
        hw.update(hardware)
        self.auto_enable = hw['auto_enable']
        # a loaded machine answers late in sim time; the controllers' own staleness check is
        # not under test here
        others = dict(common, use_sim_time=True)
        self.argv = {
            'hardware_interface': [find_executable('hardware_interface')] + ros_args(
                namespace, NODE_NAMES['hardware_interface'], [], hw),
            'allocator': [find_executable('allocator')] + ros_args(
                namespace, NODE_NAMES['allocator'], [], others)}
        for m in 'ab':
            self.argv[f'force_controller_{m}'] = [find_executable('force_controller')] + ros_args(
                namespace, NODE_NAMES[f'force_controller_{m}'], [],
                dict(others, muscle=m, sample_timeout_periods=250))
        self.children = {name: start_child(name, argv, tmp_path / 'logs', env)
                         for name, argv in self.argv.items()}
        self.observer = Observer(namespace)

    def relaunch(self, name: str) -> None:
        self.children[name] = start_child(name + '_again', self.argv[name], self.tmp / 'logs',
                                          self.env)

    def wait_enabled(self, timeout_s: float = 90.0, ask_after_s: float = 10.0) -> None:
        """auto_enable, or else (see the report on lockstep start-up) the enable service.

        Without auto_enable the service is asked as soon as the observer has the hardware's
        state, so the observer is matched before the motion starts and sees every state after.
        Returns once the allocator also hears the observer's setpoints.
        """
        obs = self.observer
        start = time.monotonic()
        if not self.auto_enable:
            # matched before the enable: the motion (and a relative fault schedule) starts at
            # the enable, and waiting for the match after it lets twin time run on
            self._wait_matched(timeout_s)
        next_ask = start + (ask_after_s if self.auto_enable else 0.0)
        while obs.state != 'enabled':
            for c in self.children.values():
                assert c.poll() is None, f'{c.name} exited early:\n{c.log_tail(20)}'
            assert time.monotonic() - start < timeout_s, (
                f'not enabled after {timeout_s} s: state {obs.state}, twin time '
                f'{obs.sample_time_s} s\n{self.logs()}')
            if (time.monotonic() > next_ask and obs.state is not None
                    and obs.enable.service_is_ready()):
                obs.call_enable(True)
                next_ask = time.monotonic() + 0.2
            obs.spin(0.02)
        self._wait_matched(timeout_s)

    def start_loaded(self) -> None:
        """Enabled, the setpoints sent, and 0.4 s of twin time under them."""
        obs = self.observer
        self.wait_enabled()
        obs.setpoints()
        obs.wait_twin_time(obs.sample_time_s + 0.4)
        assert obs.state == 'enabled', obs.last_error()

    def _wait_matched(self, timeout_s: float) -> None:
        """The topics the tests rely on are matched: the setpoints must reach the allocator when
        they are sent (a late match gets only the newest, latched one, e.g. one sent during a
        fault, after the re-enable), and the hardware's diagnostics must reach the test."""
        obs = self.observer
        obs.wait(lambda: obs.torque.get_subscription_count() >= 1
                 and obs.stiffness.get_subscription_count() >= 1, timeout_s,
                 'the allocator to match the setpoint publishers')
        # and the hardware's diagnostics reach the test (each topic is matched on its own: one
        # run saw the state change to 'fault' but no diagnostics for 5 s)
        obs.wait(lambda: bool(obs.diagnostics), timeout_s, "the hardware's diagnostics")

    def writes(self) -> np.ndarray:
        """Every valve write so far: rows (twin time s, P_a Pa, P_b Pa, wall s)."""
        rows = [line.split(',') for line in self.log.read_text().splitlines() if line]
        return np.array([[float(x) for x in r] for r in rows if len(r) == 4])

    def stop(self) -> dict[str, int]:
        self.observer.close()
        return stop_children(list(self.children.values()))

    def logs(self) -> str:
        return '\n'.join(f'--- {c.name}\n{c.log_tail(15)}' for c in self.children.values())


@pytest.fixture
def suite_factory(tmp_path, ros_env, request):
    made = []

    def make(**hardware):
        ns = '/' + re.sub(r'[^a-z0-9]+', '_', request.node.name.lower()).strip('_')[:40]
        s = Suite(tmp_path / f's{len(made)}', ros_env, ns, **hardware)
        made.append(s)
        return s

    yield make
    for s in made:
        if any(c.poll() is None for c in s.children.values()):
            s.stop()


def _running_writes(w: np.ndarray, after_wall_s: float) -> np.ndarray:
    return w[w[:, 3] > after_wall_s]


def _reenable(suite: Suite) -> float:
    """reset, then enable (retried while the controllers' answers are not yet fresh)."""
    obs = suite.observer
    assert obs.call_trigger(obs.reset).success
    obs.wait(lambda: obs.state == 'disabled', 5.0, 'disabled after reset')
    end = time.monotonic() + 10.0
    answer = obs.call_enable(True)
    while not answer.success and time.monotonic() < end:
        obs.spin(0.05)
        answer = obs.call_enable(True)
    assert answer.success, answer.message
    obs.wait(lambda: obs.state == 'enabled', 5.0, 'enabled')
    obs.setpoints()                                     # discarded on the fault: send again
    return time.monotonic()


@pytest.mark.slow
@pytest.mark.parametrize('victim', ['allocator', 'force_controller_a'])
def test_kill_9_vents_within_command_timeout_and_a_relaunch_moves_nothing(suite_factory,
                                                                          victim):
    # One suite per victim: re-enabling after a relaunch is not reliable in lockstep (see the
    # report on lockstep patience), and is not what this test is about.
    suite = suite_factory(safe_ramp_s=0.0)
    obs = suite.observer
    kills = []
    try:
        suite.start_loaded()
        killed_at = time.monotonic()
        os.killpg(suite.children[victim].pid, signal.SIGKILL)
        obs.wait(lambda: obs.state == 'fault', 20.0, f'fault after killing {victim}')
        obs.wait(lambda: obs.last_error() is not None
                 and 'command timeout' in obs.last_error().message, 5.0,
                 'a command timeout ERROR on diagnostics')
        suite.relaunch(victim)
        obs.spin(3.0)                              # the relaunched node is up and answers
        assert obs.state == 'fault'
        obs.setpoints(20.0, 100.0)                 # new setpoints do not re-enable either
        obs.spin(0.5)
        assert obs.state == 'fault'
        kills.append((victim, killed_at, time.monotonic()))
        codes = suite.stop()
    except BaseException:
        print(suite.logs())
        raise
    assert codes['hardware_interface'] == 0, suite.logs()
    w = suite.writes()
    # command_timeout_s and one period, in writes (the periods of the timeout, the one of the
    # fault), and one for an answer on its way at the kill
    timeout = int(NODE_SPEC['command_timeout_s'].default * RATE_HZ + 1e-9) + 1
    for victim, killed_at, until in kills:
        before = w[w[:, 3] <= killed_at]
        assert before[-1, 1] > 1e4 and before[-1, 2] > 1e4, 'the joint was not under pressure'
        after = w[(w[:, 3] > killed_at) & (w[:, 3] <= until)]
        vented = np.flatnonzero((after[:, 1] == 0.0) & (after[:, 2] == 0.0))
        assert vented.size, f'{victim}: never vented'
        # at most the writes of command_timeout + 1 periods between the kill and the vent
        assert vented[0] <= timeout + 1, (victim, after[:vented[0] + 1, :3])
        # from then on (relaunch, new setpoints) every write is the safe one
        np.testing.assert_array_equal(after[vented[0]:, 1:3], 0.0)


def _signal_hardware(suite: Suite, signum: int) -> tuple[int, float]:
    """Send ``signum`` to hardware_interface alone while enabled; (exit code, wall time sent)."""
    obs, hw = suite.observer, suite.children['hardware_interface']
    assert obs.state == 'enabled', obs.last_error()
    sent_at = time.monotonic()
    os.killpg(hw.pid, signum)
    hw.process.wait(timeout=20)
    return hw.poll(), sent_at


def _assert_ends_with_the_safe_command(w: np.ndarray, sent_at: float, ramp_s: float) -> None:
    """close(): the vent ramp (ramp_s in control periods, down only), then 0 Pa written last."""
    assert w[w[:, 3] <= sent_at][-1, 1] > 1e4, 'the joint was not under pressure'
    np.testing.assert_array_equal(w[-1, 1:3], 0.0)
    steps = math.ceil(ramp_s / DT_S)
    ramp = w[-(steps + 1):, 1:3]
    assert np.all(np.diff(ramp, axis=0) <= 1e-6), ramp
    if steps:
        np.testing.assert_allclose(ramp[0], w[-(steps + 2), 1:3] * (1 - 1 / steps), rtol=1e-9)
    # after at most the few ticks that ran while the signal was on its way
    assert len(_running_writes(w, sent_at)) <= steps + 1 + 10


def test_emergency_stop_within_one_period_latched_until_reset_then_sigterm(suite_factory):
    suite = suite_factory(safe_ramp_s=0.0)
    obs = suite.observer
    try:
        suite.start_loaded()
        asked_at = time.monotonic()
        answer = obs.call_trigger(obs.estop)
        answered_at = time.monotonic()
        assert answer.success, answer.message
        obs.wait(lambda: obs.state == 'fault', 5.0, 'fault state')
        # latched: enable is refused, setpoints do nothing
        refused = obs.call_enable(True)
        assert not refused.success and 'latched' in refused.message
        obs.setpoints(10.0, 80.0)
        obs.spin(0.5)
        assert obs.state == 'fault'
        obs.wait(lambda: obs.last_error() is not None
                 and 'emergency stop' in obs.last_error().message, 5.0, 'ERROR diagnostics')
        latched_until = time.monotonic()
        _reenable(suite)
        obs.wait_twin_time(obs.sample_time_s + 0.5)
        # the Bool topic stops too
        topic_at = time.monotonic()
        obs.estop_topic.publish(obs._Bool(data=True))
        obs.wait(lambda: obs.state == 'fault', 5.0, 'fault after the topic')
        obs.spin(0.1)
        reenabled_at = time.monotonic()
        _reenable(suite)
        obs.wait_twin_time(obs.sample_time_s + 0.4)
        # SIGTERM: run_node ends with exit code 0 after close() wrote the safe command
        code, sent_at = _signal_hardware(suite, signal.SIGTERM)
        suite.stop()
    except BaseException:
        print(suite.logs())
        raise
    assert code == 0, suite.logs()
    w = suite.writes()
    _assert_ends_with_the_safe_command(w, sent_at, ramp_s=0.0)
    busy = lambda rows: rows[(rows[:, 1] != 0.0) | (rows[:, 2] != 0.0)]  # noqa: E731
    # only the ticks that ran while the request travelled write after it was sent (on a loaded
    # machine DDS takes a few periods), and the service answers once the state is set: nothing
    # under pressure is written after the answer
    assert len(busy(w[(w[:, 3] > asked_at) & (w[:, 3] <= latched_until)])) <= 10
    assert len(busy(w[(w[:, 3] > answered_at) & (w[:, 3] <= latched_until)])) == 0
    # re-enable: from the measured pressures (which only fell while vented), a ramp, no jump
    busy_before = busy(w[w[:, 3] <= asked_at])[-1, 1:3]
    again = w[(w[:, 3] > latched_until) & (w[:, 3] <= topic_at)]
    again = again[np.flatnonzero(again[:, 1:3].max(axis=1) > 0.0)[0]:]
    ramp, t = again[:, 1:3], again[:, 0]
    assert np.all(ramp[0] <= busy_before) and ramp[-1].min() > 5e4, (busy_before, ramp[[0, -1]])
    # The blend of enable_ramp_s: the command is P0 + w (C - P0), P0 the pressures measured at
    # the enable's sample (clamped), C the controllers' command in [0, P_max],
    # w = (t - t_enable) / ramp up to 1.  The enable's sample is the first busy write's or the
    # one before (when P0 is 0): every write stays inside the envelope that allows, whatever
    # the controllers do (coming out of saturation they move tens of kPa per period); a jump
    # to their command leaves it.
    enable_ramp_s = NODE_SPEC['enable_ramp_s'].default
    p_max = Settings({})['limits.pressure_max_pa']
    measured = np.array(obs.pressures)
    at_enable = measured[(measured[:, 0] >= t[0] - 2.5 * DT_S) & (measured[:, 0] <= t[0] + 1e-6)]
    assert len(at_enable), 'no measured pressures around the enable'
    # the hardware blends from the measured pressures clamped to [0, P_max] (noise around 0 Pa
    # reads below it)
    p0 = np.clip(at_enable[:, 1:3], 0.0, p_max)
    p0_low, p0_high = p0.min(axis=0), p0.max(axis=0)
    blend = np.minimum((t - t[0] + DT_S) / enable_ramp_s, 1.0)[:, None]
    assert np.all(ramp <= p0_high + blend * (p_max - p0_high) + 1.0), (p0_high, ramp[:20])
    assert np.all(ramp >= p0_low * (1.0 - blend) - 1.0), (p0_low, ramp[:20])
    assert blend[-1, 0] == 1.0 and len(ramp) > 1.5 * enable_ramp_s / DT_S, len(ramp)
    # the topic's stop: vented after at most the ticks that ran while the message travelled,
    # and held until the reset
    after_topic = w[(w[:, 3] > topic_at) & (w[:, 3] <= reenabled_at)]
    zeros = np.flatnonzero((after_topic[:, 1] == 0.0) & (after_topic[:, 2] == 0.0))
    assert zeros.size and zeros[0] <= 10, after_topic[:12, 1:3]
    np.testing.assert_array_equal(after_topic[zeros[0]:, 1:3], 0.0)


def _diagnostic(status, key: str) -> str:
    return next(v.value for v in status.values if v.key == key)


def test_setpoint_watchdog_latches_when_the_setpoints_stop_and_their_return_moves_nothing(
        suite_factory):
    # in lockstep the watchdog counts twin time, and this observer publishes on the wall clock:
    # a stall of the observer as long as the watchdog (on a loaded machine) would be a fault
    watchdog_s = 0.5
    suite = suite_factory(safe_ramp_s=0.0, auto_enable=False, setpoint_watchdog_s=watchdog_s)
    obs = suite.observer

    def feed(twin_s: float) -> None:
        """Setpoints every 10 ms of wall time for ``twin_s`` of twin time."""
        end = obs.sample_time_s + twin_s
        while obs.sample_time_s < end:
            obs.setpoints()
            obs.spin(0.01)

    try:
        suite.wait_enabled()
        feed(3 * watchdog_s)                     # setpoints keep it alive
        assert obs.state == 'enabled', obs.last_error()
        stopped_at = obs.sample_time_s
        obs.wait(lambda: obs.state == 'fault', 30.0, 'the watchdog fault')
        obs.wait(lambda: obs.last_error() is not None
                 and 'no setpoint for' in obs.last_error().message, 5.0, 'ERROR diagnostics')
        error = obs.last_error()
        assert 'the commander or its link is gone' in error.message
        assert _diagnostic(error, 'faults_setpoint_watchdog') == '1'
        fault_at = obs.sample_time_s
        print(f'setpoints stopped at twin time {stopped_at:.3f} s, fault seen at '
              f'{fault_at:.3f} s: {error.message}')
        # the setpoints return: nothing moves, enable is refused, the fault stays latched
        feed(0.5)
        assert obs.state == 'fault'
        refused = obs.call_enable(True)
        assert not refused.success and 'no setpoint' in refused.message
        returned_at = obs.sample_time_s
        feed(0.2)
        # the twin does not wait for this observer: under load it can still be writing samples
        # older than the one the observer saw when the reset comes, so the latched writes are
        # the ones logged before the reset was asked for
        reset_wall = time.monotonic()
        _reenable(suite)                         # reset and enable: it moves again
        feed(0.3)
        assert obs.state == 'enabled', obs.last_error()
    except BaseException:
        print(suite.logs())
        raise
    finally:
        suite.stop()
    w = suite.writes()
    # the valves were under pressure while fed; vented from the fault until the re-enable
    assert np.any(w[w[:, 0] < stopped_at, 1:3] > 5e4)
    latched = w[(w[:, 0] > fault_at) & (w[:, 3] < reset_wall)]
    assert len(latched) > 100 and latched[-1, 0] > returned_at, (len(latched), returned_at)
    np.testing.assert_array_equal(latched[:, 1:3], 0.0)
    assert np.any(w[w[:, 3] > reset_wall, 1:3] > 5e4)


#: Faults injected one after another into one running suite: (schedule entry, detection code).
SENSOR_FAULTS = [
    ('nan:force_a', 'nonfinite:force_a'),
    ('stuck:force_b=9000', 'out_of_range:force_b'),
    ('offset:angle=0.2', 'encoder_jump:angle'),        # > 50 rad/s * 2 ms
    ('frozen:pressure_a', 'frozen:pressure_a'),
    ('leak:a=0.4', 'model:a'),
    ('supply=0', 'pressure_deficit:'),
]
FIRST_S, EVERY_S, LASTS_S = 0.6, 1.2, 0.3


@pytest.mark.slow
def test_each_injected_sensor_fault_is_detected_in_time_vents_then_sigint(suite_factory):
    # relative times (@+): counted from the first write that pressurises a valve, the enable
    offsets = [round((FIRST_S + i * EVERY_S) / DT_S) * DT_S for i in range(len(SENSOR_FAULTS))]
    schedule = '; '.join(f'{f}@+{t:.3f}..{t + LASTS_S:.3f}'
                         for (f, _), t in zip(SENSOR_FAULTS, offsets))
    # enabled by the test, not auto_enable: the first fault comes 0.6 s of twin time after
    # the enable, and an observer that matched the state topic after that saw only 'fault'
    suite = suite_factory(auto_enable=False, **{'faults.inject': schedule})
    obs = suite.observer
    config = DetectorConfig.from_settings(Settings({'controller.rate_hz': RATE_HZ}))
    seen = []
    try:
        suite.wait_enabled()
        obs.setpoints()
        # the first enabled write is at the sample the enable found: within a period of this
        armed_s = obs.sample_time_s
        starts = [armed_s + t for t in offsets]
        for (_, code), start in zip(SENSOR_FAULTS, starts):
            assert obs.sample_time_s < start - 0.2, f'{code}: the previous fault took too long'
            assert obs.state == 'enabled', obs.last_error()
            obs.wait(lambda: obs.state == 'fault', 60.0, f'{code} to be detected')
            obs.wait(lambda: obs.last_error() is not None and code in obs.last_error().message,
                     5.0, f'diagnostics ERROR naming {code}')
            message = obs.last_error().message
            detected_s = float(re.search(r' at ([0-9.]+) s:', message)[1])
            seen.append((code, start, detected_s, message))
            obs.wait_twin_time(start + LASTS_S + 0.08)
            _reenable(suite)
        obs.wait_twin_time(obs.sample_time_s + 0.4)
        # SIGINT: run_node ends with exit code 0 after close() wrote the vent ramp and 0 Pa
        code, sent_at = _signal_hardware(suite, signal.SIGINT)
        suite.stop()
    except BaseException:
        print(suite.logs(), seen)
        raise
    assert code == 0, suite.logs()
    w = suite.writes()
    _assert_ends_with_the_safe_command(w, sent_at, ramp_s=NODE_SPEC['safe_ramp_s'].default)
    # the exact origin of the relative schedule: the first write that pressurised a valve
    armed_s = w[np.flatnonzero(w[:, 1:3].max(axis=1) > 0.0)[0], 0]
    seen = [(code, armed_s + off, detected_s, message)
            for (code, _, detected_s, message), off in zip(seen, offsets)]
    for code, start, detected_s, message in seen:
        check = code.split(':')[0]
        cycles = round((detected_s - start) / DT_S) + 1
        bound = config.latency_cycles(check)
        if check == 'pressure_deficit':
            bound += math.ceil(0.03 / DT_S)            # the shortfall takes ~20 ms to open
        assert 1 <= cycles <= bound, (code, cycles, bound, message)
        # the reaction: from the write after the detection, the vent ramp (down only, to 0)
        seg = w[(w[:, 0] > detected_s) & (w[:, 0] < start + LASTS_S)][:, 1:3]
        assert np.all(np.diff(seg, axis=0) <= 1e-6), code
        np.testing.assert_array_equal(seg[-1], 0.0)
