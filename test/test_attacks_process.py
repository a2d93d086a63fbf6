# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""What a careless user or an attacker on the same ROS domain can do, as separate processes.

Each attack ends with the joint inside its limits, the attack refused and counted, the nodes
alive and the suite back to work without a restart (docs/safety.md, "What is defended").

* ``test_every_lifecycle_walk_keeps_the_signal_handlers``: ``hardware_interface`` alone, the
  test answering its samples as the two force controllers would; every lifecycle transition
  and the ids no transition has, then SIGTERM, or SIGINT with SIGINT inherited as ignored:
  the vent ramp and 0 Pa written last, exit code 0, and rclpy's handlers as they were
  (``/proc/PID/status`` SigCgt).
* ``test_attacks_on_the_four_process_suite``: the suite in lockstep; a forged
  ``hardware_state``, a stray publisher of pressure commands answering every sample with
  8 bar / 0 bar, samples and references stamped 2e9 s, NaN force references at 5 Hz, a
  setpoint flood, change_state ids no transition has.
"""

from __future__ import annotations

import math
import os
import signal
import sys
import time

import numpy as np
import pytest

pytest.importorskip('rclpy')

from pam_actuator import topics  # noqa: E402
from pam_actuator.nodes.common import qos_command, qos_latched, qos_sample, stamp_ns  # noqa
from pam_actuator.core.params import Settings  # noqa: E402
from pam_actuator.nodes.params import NODE_SPEC  # noqa: E402
from pam_actuator.tools.suite import (NODE_NAMES, find_executable, ros_args,  # noqa: E402
                                      start_child, stop_children)

pytestmark = [pytest.mark.ros, pytest.mark.process]

RATE_HZ = 500.0
DT_S = 1.0 / RATE_HZ
COMMAND_PA = (3.0e5, 2.0e5)
SPEC_TORQUE_MAX_NM = Settings()['limits.torque_max_nm']
#: SIGINT ignored, then exec: what a child started in the background by a shell inherits
_IGNORE_SIGINT = ('import os, signal, sys\n'
                  'signal.signal(signal.SIGINT, signal.SIG_IGN)\n'
                  'os.execv(sys.argv[1], sys.argv[1:])\n')


def _sigcgt(pid: int) -> str:
    for line in open(f'/proc/{pid}/status'):
        if line.startswith('SigCgt:'):
            return line.split()[1]
    raise AssertionError('no SigCgt')


def _writes(path) -> np.ndarray:
    rows = [line.split(',') for line in path.read_text().splitlines() if line]
    return np.array([[float(x) for x in r] for r in rows if len(r) == 4])


class Answerer:
    """The test's node: answers each sample with COMMAND_PA, as both controllers would (it is
    the commands' one publisher, so the hardware pairs with it); lifecycle client; state."""

    def __init__(self, namespace: str) -> None:
        import rclpy
        from lifecycle_msgs.srv import ChangeState
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import FluidPressure, JointState
        from std_msgs.msg import String

        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('attack_answerer', namespace=namespace,
                                      context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.state = None
        self._FluidPressure = FluidPressure
        self.pubs = [self.node.create_publisher(FluidPressure, topics.pressure_command(m),
                                                qos_command()) for m in 'ab']
        self.node.create_subscription(JointState, topics.MUSCLE_STATES, self._answer,
                                      qos_sample())
        self.node.create_subscription(String, topics.HARDWARE_STATE, self._on_state,
                                      qos_latched(10))
        self.lifecycle = self.node.create_client(
            ChangeState, f'{namespace}/{NODE_NAMES["hardware_interface"]}/change_state')

    def _on_state(self, msg) -> None:
        self.state = msg.data

    def _answer(self, msg) -> None:
        for pub, p in zip(self.pubs, COMMAND_PA):
            out = self._FluidPressure(fluid_pressure=p)
            out.header.stamp = msg.header.stamp
            pub.publish(out)

    def wait(self, predicate, timeout_s: float, what: str) -> None:
        end = time.monotonic() + timeout_s
        while not predicate():
            assert time.monotonic() < end, f'timed out after {timeout_s} s waiting for {what}'
            self.executor.spin_once(timeout_sec=0.01)

    def transition(self, transition_id: int, label: str = '') -> bool:
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        self.wait(self.lifecycle.service_is_ready, 20.0, 'change_state')
        future = self.lifecycle.call_async(ChangeState.Request(
            transition=Transition(id=transition_id, label=label)))
        self.wait(future.done, 20.0, f'change_state {transition_id} {label!r}')
        return future.result().success

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.mark.parametrize('how', ['SIGTERM', 'SIGINT inherited ignored'])
def test_every_lifecycle_walk_keeps_the_signal_handlers(tmp_path, ros_env, how):
    from lifecycle_msgs.msg import Transition as T

    ns = f'/signals_{os.getpid()}_{how.split()[0].lower()}'
    log = tmp_path / 'writes.csv'
    argv = [find_executable('hardware_interface')] + ros_args(
        ns, NODE_NAMES['hardware_interface'], [],
        {'controller.rate_hz': RATE_HZ, 'lockstep': True, 'auto_enable': True,
         'lockstep_patience_s': 0.5, 'faults.twin_write_log': str(log)})
    ignoring = how != 'SIGTERM'
    if ignoring:
        argv = [sys.executable, '-c', _IGNORE_SIGINT] + argv
    child = start_child('hardware_interface', argv, tmp_path / 'logs', ros_env)
    answerer = Answerer(ns)
    try:
        answerer.wait(lambda: answerer.state == 'enabled', 60.0, 'enabled')
        before = _sigcgt(child.pid)
        # ids that no transition of ACTIVE has (they ended the process), then every transition
        assert not answerer.transition(T.TRANSITION_CONFIGURE)          # id 1, empty label
        assert not answerer.transition(99)
        assert not answerer.transition(0, 'no such transition')
        for tid in (T.TRANSITION_DEACTIVATE, T.TRANSITION_ACTIVATE, T.TRANSITION_DEACTIVATE,
                    T.TRANSITION_CLEANUP, T.TRANSITION_CONFIGURE, T.TRANSITION_ACTIVATE):
            assert answerer.transition(tid), (tid, child.log_tail(10))
            assert child.poll() is None, child.log_tail(20)
        answerer.wait(lambda: answerer.state == 'enabled', 60.0, 'enabled again')
        assert _sigcgt(child.pid) == before, child.log_tail(20)
        t_end = time.monotonic() + 0.5
        answerer.wait(lambda: time.monotonic() > t_end, 5.0, 'motion')
        sent_at = time.monotonic()
        os.killpg(child.pid, signal.SIGINT if ignoring else signal.SIGTERM)
        child.process.wait(timeout=30)
    except BaseException:
        print(child.log_tail(40))
        raise
    finally:
        answerer.close()
        stop_children([child])
    assert child.poll() == 0, child.log_tail(30)
    w = _writes(log)
    assert w[w[:, 3] <= sent_at][-1, 1] > 1e4, 'the joint was not under pressure'
    steps = math.ceil(NODE_SPEC['safe_ramp_s'].default / DT_S)
    ramp = w[-(steps + 1):, 1:3]
    assert np.all(np.diff(ramp, axis=0) <= 1e-6), ramp
    np.testing.assert_array_equal(w[-1, 1:3], 0.0)
    assert ramp[0].max() > 1e4, 'the ramp did not start from the pressures'


def _value(status, key: str) -> str:
    for kv in status.values:
        if kv.key == key:
            return kv.value
    raise AssertionError(f'{status.name}: no {key}')


def _joint_state(ns_stamp: int, effort):
    from sensor_msgs.msg import JointState

    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns_stamp, 10 ** 9)
    msg.name = list(topics.MUSCLE_NAMES)
    msg.position, msg.velocity, msg.effort = [0.27, 0.27], [0.0, 0.0], list(effort)
    return msg


@pytest.mark.slow
def test_attacks_on_the_four_process_suite(tmp_path, ros_env):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import FluidPressure, JointState
    from std_msgs.msg import String

    from pam_actuator.nodes.common import qos_diagnostics
    from test_faults_nodes_process import (Suite, _assert_ends_with_the_safe_command,
                                           _reenable, _signal_hardware)

    suite = Suite(tmp_path, ros_env, f'/attacks_{os.getpid()}')
    obs = suite.observer
    n = obs.node
    torques: list[float] = []
    status: dict = {}
    heard: dict[str, int] = {}

    def on_diagnostics(msg) -> None:
        for st in msg.status:
            name = st.name.split(': ')[-1]
            status[name] = st
            heard[name] = heard.get(name, 0) + 1
    n.create_subscription(JointState, topics.JOINT_STATES,
                          lambda m: torques.append(m.effort[0]),
                          QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE))
    n.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diagnostics,
                          qos_diagnostics())
    limit = SPEC_TORQUE_MAX_NM

    def alive() -> None:
        for c in suite.children.values():
            assert c.poll() is None, f'{c.name} ended:\n{c.log_tail(20)}'

    def fresh(what: str, after: float):
        """Diagnostics of ``what`` published after wall time ``after``: the second one heard
        from now (the first may have waited in the queue)."""
        seen = heard.get(what, 0)
        obs.wait(lambda: heard.get(what, 0) >= seen + 2, 10.0, f'{what} diagnostics')
        return status[what]

    try:
        suite.start_loaded()

        # 1. a forged hardware_state: the allocator and the controllers drop it, count it
        forger = n.create_publisher(String, topics.HARDWARE_STATE, qos_latched())
        obs.wait(lambda: forger.get_subscription_count() >= 4, 20.0, 'the forger to match')
        t = obs.sample_time_s
        for _ in range(4):
            forger.publish(String(data='fault'))
            obs.spin(0.05)
        obs.wait_twin_time(t + 1.0)
        n.destroy_publisher(forger)
        obs.state = None                           # it heard the forgery too
        allocator = fresh('allocator', time.monotonic())
        assert int(_value(allocator, 'faults_hardware_state_foreign')) >= 1
        assert _value(allocator, 'hardware_state') == 'enabled'
        assert abs(float(_value(allocator, 'torque_reference_nm')) - 5.0) < 1e-6
        assert _value(fresh('hardware', time.monotonic()), 'state') == 'enabled'
        assert max(abs(x) for x in torques) < limit
        alive()

        # 2. a stray publisher of pressure commands answers every sample with 8 bar / 0 bar
        stray = rclpy.create_node('stray', namespace=suite.namespace, context=obs.context)
        bad = [stray.create_publisher(FluidPressure, topics.pressure_command(m), qos_command())
               for m in 'ab']

        def answer(msg) -> None:
            for pub, p in zip(bad, (8e5, 0.0)):
                out = FluidPressure(fluid_pressure=p)
                out.header.stamp = msg.header.stamp
                pub.publish(out)

        stray.create_subscription(JointState, topics.MUSCLE_STATES, answer, qos_sample())
        obs.executor.add_node(stray)
        obs.wait(lambda: obs.state == 'fault', 20.0, 'the fault on the stray')
        obs.spin(0.5)
        hardware = fresh('hardware', time.monotonic())
        assert 'foreign command source' in hardware.message, hardware.message
        # whichever muscle's stray the graph showed first latched the fault
        assert (int(_value(hardware, 'faults_foreign_a'))
                + int(_value(hardware, 'faults_foreign_b'))) >= 1, hardware
        obs.executor.remove_node(stray)
        stray.destroy_node()
        obs.spin(0.5)
        _reenable(suite)                              # recovery without a restart
        obs.wait_twin_time(obs.sample_time_s + 0.5)
        assert obs.state == 'enabled'
        assert max(abs(x) for x in torques) < limit
        alive()

        # 3. samples and references stamped 2e9 s (they locked the controllers out for good)
        forged = [n.create_publisher(JointState, topic, qos_sample())
                  for topic in (topics.MUSCLE_STATES, topics.MUSCLE_PRESSURES)]
        forged.append(n.create_publisher(JointState, topics.FORCE_REFERENCES, qos_latched()))
        obs.wait(lambda: all(p.get_subscription_count() >= 1 for p in forged), 20.0,
                 'the forged topics to match')
        for pub in forged + forged[:1]:
            pub.publish(_joint_state(2 * 10 ** 18, (300.0, 300.0)))
        obs.wait_twin_time(obs.sample_time_s + 1.0)
        assert obs.state == 'enabled'
        controller = fresh('force controller a', time.monotonic())
        assert int(_value(controller, 'faults_stamp')) >= 1

        # 4. NaN force references at 5 Hz for 2 s, stamped 50 ms after the newest sample seen
        # (an answered stamp is ignored without a look)
        for _ in range(10):
            forged[2].publish(_joint_state(int(round((obs.sample_time_s + 0.05) * 1e9)),
                                           (math.nan, math.nan)))
            obs.spin(0.2)
        assert obs.state == 'enabled', obs.last_error()
        assert int(_value(fresh('force controller a', time.monotonic()),
                          'faults_force_references')) >= 1

        # 5. a setpoint flood, as fast as this process publishes, for 2 s
        from std_msgs.msg import Float64

        flood = n.create_publisher(Float64, topics.TORQUE_REFERENCE, 10)
        obs.wait(lambda: flood.get_subscription_count() >= 1, 20.0, 'the flood to match')
        end, sent = time.monotonic() + 2.0, 0
        while time.monotonic() < end:
            flood.publish(Float64(data=float(sent % 5)))
            sent += 1
        obs.spin(0.5)
        assert obs.state == 'enabled', obs.last_error()
        allocator = fresh('allocator', time.monotonic())
        assert int(_value(allocator, 'faults_setpoint_flood')) >= 1, sent
        n.destroy_publisher(flood)
        print(f'setpoint flood: {sent / 2.0:.0f} messages per s')

        # 6. change_state ids no transition has, to the hardware and a controller
        for name in ('hardware_interface', 'force_controller_a'):
            client = n.create_client(ChangeState, f'{suite.namespace}/{name}/change_state')
            for tr in (Transition(id=1), Transition(id=99)):
                assert not obs.call(client, ChangeState.Request(transition=tr)).success
        obs.spin(0.3)
        alive()
        assert obs.state == 'enabled'
        assert max(abs(x) for x in torques) < limit
        code, sent_at = _signal_hardware(suite, signal.SIGTERM)
    except BaseException:
        print(suite.logs())
        raise
    finally:
        suite.stop()                 # a failure too: no suite may outlive its test
    assert code == 0, suite.logs()
    _assert_ends_with_the_safe_command(suite.writes(), sent_at, NODE_SPEC['safe_ramp_s'].default)


def test_a_second_bringup_in_a_namespace_in_use_refuses_and_touches_nothing(
        tmp_path, ros_env):
    import subprocess

    from helpers import PAM

    ns = f'/taken_{os.getpid()}'
    argv = [find_executable('hardware_interface')] + ros_args(
        ns, NODE_NAMES['hardware_interface'], [], {'controller.rate_hz': RATE_HZ})
    child = start_child('hardware_interface', argv, tmp_path / 'logs', ros_env)
    answerer = Answerer(ns)
    try:
        answerer.wait(lambda: answerer.state is not None, 60.0, 'the first suite')
        second = subprocess.run([PAM, 'bringup', '--namespace', ns], capture_output=True,
                                text=True, timeout=120, env=ros_env, stdin=subprocess.DEVNULL)
        assert second.returncode == 2, (second.stdout, second.stderr)
        lines = second.stderr.strip().splitlines()
        assert len(lines) == 1, second.stderr
        assert f'namespace {ns} is in use by {ns}/hardware_interface' in lines[0], lines
        assert 'started' not in second.stdout
        assert child.poll() is None
        log = child.log_path.read_text()
        assert log.count('configured:') == 1 and 'deactivate' not in log, log
    finally:
        answerer.close()
        codes = stop_children([child])
    assert codes['hardware_interface'] == 0


#: A node with an enclave under Enforce: the rmw looks for the enclave's six files only, so
#: empty ones are enough to reach Fast DDS's security setup.
_SECURE_NODE = ('import rclpy\n'
                "rclpy.init(args=['--ros-args', '--enclave', '/pam_probe'])\n"
                'try:\n'
                "    rclpy.create_node('pam_secure_probe')\n"
                "    print('created')\n"
                'except Exception as e:\n'
                "    print('refused:', e)\n")


def test_sros2_with_the_fast_dds_of_the_wheels(tmp_path, ros_env):
    """With ROS_SECURITY_ENABLE=true and Enforce, a node cannot even start on the wheels'
    Fast DDS (built without the security plugins): SROS2 needs a ROS 2 install's Fast DDS."""
    import subprocess

    enclave = tmp_path / 'keystore' / 'enclaves' / 'pam_probe'
    enclave.mkdir(parents=True)
    for name in ('identity_ca.cert.pem', 'cert.pem', 'key.pem', 'permissions_ca.cert.pem',
                 'governance.p7s', 'permissions.p7s'):
        (enclave / name).write_text('')
    env = dict(ros_env, ROS_SECURITY_KEYSTORE=str(tmp_path / 'keystore'),
               ROS_SECURITY_ENABLE='true', ROS_SECURITY_STRATEGY='Enforce')
    out = subprocess.run([sys.executable, '-c', _SECURE_NODE], capture_output=True, text=True,
                         timeout=120, env=env, stdin=subprocess.DEVNULL)
    text = out.stdout + out.stderr
    if "doesn't have the security libraries" not in text:
        pytest.skip('this Fast DDS has the security plugins: test SROS2 with a real keystore '
                    f'(ros2 security); the probe said: {text.strip()[-300:]}')
    assert 'refused:' in out.stdout and 'created' not in out.stdout, text
