# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Joints from one robot file, as processes: in lockstep each of two joints tracks as its own
offline loop does; in real time, with three joints, the robot interface's one command moves
every joint, its one state reads them all, a joint's fault stops the others, and reset,
enable and the robot's emergency stop reach every joint (the times are printed, never
asserted)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time

import pytest

from pam_actuator.core.params import Settings
from pam_actuator.nodes.params import NODE_SPEC
from pam_actuator.sim.experiment import run_scenario
from pam_actuator.sim.scenarios import load_scenario
from pam_actuator.tools.suite import default_params_files

from helpers import PAM, group_alive, short_fig7, spin_until

pytest.importorskip('rclpy')

pytestmark = pytest.mark.process

#: A short Fig. 7, 1.5 s.
PROFILE = short_fig7('robot_fig7', 1.5, 0.5)
SEEDS = {'hip': 1, 'knee': 2, 'ankle': 3}
#: Lockstep is paced by its recorder: two joints show each joint on its own twin in half the
#: time three take.
LOCKSTEP_SEEDS = {'hip': 1, 'knee': 2}


def _robot_file(tmp_path, tag: str, rate_hz: float | None = None,
                seeds: dict[str, int] = SEEDS) -> tuple[str, object]:
    path = tmp_path / 'robot.yaml'
    rate = f', rate_hz: {rate_hz}' if rate_hz else ''
    joints = ''.join(f'  - {{name: {n}, namespace: /{tag}_{n}, composed: true{rate}, '
                     f'set: {{twin.seed: {s}}}}}\n' for n, s in seeds.items())
    path.write_text(f'robot: {{name: {tag}}}\njoints:\n{joints}')
    return str(path), path


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_lockstep_joints_each_track_as_their_own_offline_loop(tmp_path, ros_env):
    tag = f'rl{os.getpid()}'
    robot, _ = _robot_file(tmp_path, tag, seeds=LOCKSTEP_SEEDS)
    scenario_file = tmp_path / 'robot_fig7.yaml'
    scenario_file.write_text(PROFILE)
    metrics_file, bag = tmp_path / 'metrics.json', tmp_path / 'bag'
    done = subprocess.run([PAM, 'bringup', '--robot', robot, '--scenario', str(scenario_file),
                           '--lockstep', '--json', str(metrics_file), '--record', str(bag),
                           '--log-dir', str(tmp_path / 'logs')],
                          capture_output=True, text=True, timeout=400, env=ros_env)
    assert done.returncode == 0, done.stdout + done.stderr
    for name in [f'{j}.composition' for j in LOCKSTEP_SEEDS] + ['robot_interface', 'recorder']:
        assert f'{name} exited with code 0' in done.stdout, done.stdout
    out = json.loads(metrics_file.read_text())
    assert out['robot'] == tag and sorted(out['joints']) == sorted(LOCKSTEP_SEEDS)
    scenario = load_scenario(scenario_file)
    for joint, seed in LOCKSTEP_SEEDS.items():
        measured = out['joints'][joint]
        settings = Settings.from_files(default_params_files(), {'twin.seed': seed},
                                       extra=NODE_SPEC)
        offline = run_scenario(scenario, settings).metrics
        print(f'robot lockstep {joint} (seed {seed}): torque_nrmse '
              f'{measured["torque_nrmse"]:.4f} (offline {offline["torque_nrmse"]:.4f}), '
              f'stiffness_nrmse {measured["stiffness_nrmse"]:.4f} '
              f'(offline {offline["stiffness_nrmse"]:.4f})')
        assert measured['namespace'] == f'/{tag}_{joint}'
        assert measured['stable'] is True
        assert measured['samples'] >= 0.95 * 500.0 * (scenario.duration_s - scenario.settle_s)
        assert measured['torque_nrmse'] <= 1.5 * offline['torque_nrmse']
        assert measured['stiffness_nrmse'] == pytest.approx(offline['stiffness_nrmse'],
                                                            rel=0.2, abs=0.005)
        assert measured['late_fraction'] == measured['held_fraction'] == 0.0
    # each joint its own twin: the seeds' spread shows in the stiffness
    stiffness = {round(out['joints'][j]['stiffness_nrmse'], 5) for j in LOCKSTEP_SEEDS}
    assert len(stiffness) == len(LOCKSTEP_SEEDS), stiffness
    # one bag: every joint's suite and the robot's own topics
    import yaml

    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    topics = {t['topic_metadata']['name']: t['message_count']
              for t in meta['topics_with_message_count']}
    for joint in LOCKSTEP_SEEDS:
        assert topics.get(f'/{tag}_{joint}/joint_states', 0) >= 0.95 * 500.0 * scenario.duration_s
    assert topics.get(f'/{tag}/joint_states', 0) > 0
    assert topics.get(f'/{tag}/hardware_state', 0) > 0


class _Watcher:
    """The test's view of the robot: every joint's hardware_state, the robot's state."""

    def __init__(self, ros_context, tag: str) -> None:
        import rclpy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray, String

        from pam_actuator.nodes.common import qos_latched, qos_sample

        self.node = rclpy.create_node('robot_test', namespace=f'/{tag}', context=ros_context)
        self.states: dict[str, list[tuple[float, str]]] = {j: [] for j in SEEDS}
        for j in SEEDS:
            self.node.create_subscription(
                String, f'/{tag}_{j}/hardware_state',
                lambda m, j=j: self.states[j].append((time.monotonic(), m.data)),
                qos_latched(10))
        self.robot_state: list[str] = []
        self.node.create_subscription(String, 'hardware_state',
                                      lambda m: self.robot_state.append(m.data), qos_latched(10))
        self.samples: list = []
        self.node.create_subscription(JointState, 'joint_states', self.samples.append,
                                      qos_sample())
        self.commands = self.node.create_publisher(Float64MultiArray, 'joint_commands',
                                                   qos_sample())
        self._Float64MultiArray = Float64MultiArray

    def state(self, joint: str) -> str | None:
        return self.states[joint][-1][1] if self.states[joint] else None

    def when(self, joint: str, state: str, after: float) -> float | None:
        return next((t for t, s in self.states[joint] if s == state and t >= after), None)

    def command(self, values) -> None:
        self.commands.publish(self._Float64MultiArray(data=[float(v) for v in values]))


def _call(client, executor, request, timeout_s: float = 20.0):
    spin_until(executor, client.service_is_ready, timeout_s, client.srv_name)
    future = client.call_async(request)
    spin_until(executor, future.done, timeout_s, f'the answer of {client.srv_name}')
    return future.result()


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.timeout(600)
def test_real_time_robot_one_command_one_state_one_stop(tmp_path, ros_env, ros_context):
    """Real time at 250 Hz (three joints and the test on two cores)."""
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Bool
    from std_srvs.srv import SetBool, Trigger

    tag = f'rt{os.getpid()}'
    robot, _ = _robot_file(tmp_path, tag, rate_hz=250.0)
    proc = subprocess.Popen([PAM, 'bringup', '--robot', robot, '--duration', '120',
                             '--log-dir', str(tmp_path / 'logs')],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=ros_env, start_new_session=True)
    watcher = _Watcher(ros_context, tag)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(watcher.node)
    try:
        spin_until(executor, lambda: watcher.robot_state[-1:] == ['enabled'], 120.0,
                   'the robot enabled by bringup')
        spin_until(executor, lambda: watcher.commands.get_subscription_count() >= 1, 20.0,
                   'the robot interface')
        # one command for three joints, held 2 s; the robot's state reads all three
        wanted = {'hip': 5.0, 'knee': -5.0, 'ankle': 10.0}
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            watcher.command([v for j in SEEDS for v in (wanted[j], 60.0)])
            spin_until(executor, lambda: True, 1.0)
            executor.spin_once(timeout_sec=0.01)
        watcher.samples.clear()
        spin_until(executor, lambda: len(watcher.samples) >= 20, 10.0, 'the robot state')
        last = watcher.samples[-1]
        assert list(last.name) == list(SEEDS)
        for k, joint in enumerate(SEEDS):
            torques = [m.effort[k] for m in watcher.samples[-20:]]
            mean = sum(torques) / len(torques)
            print(f'robot real time {joint}: commanded {wanted[joint]:g} N m, measured '
                  f'{mean:.2f} N m')
            assert abs(mean - wanted[joint]) < 1.5, (joint, torques)

        # one joint's own e-stop: the robot interface stops the two others
        stop_knee = watcher.node.create_publisher(Bool, f'/{tag}_knee/emergency_stop', 10)
        spin_until(executor, lambda: stop_knee.get_subscription_count() >= 1, 10.0, 'the match')
        t0 = time.monotonic()
        stop_knee.publish(Bool(data=True))
        spin_until(executor, lambda: all(watcher.state(j) == 'fault' for j in SEEDS), 10.0,
                   'every joint in fault after the knee\'s')
        print('knee e-stop -> ' + ', '.join(
            f'{j} fault after {1e3 * (watcher.when(j, "fault", t0) - t0):.1f} ms' for j in SEEDS))
        spin_until(executor, lambda: watcher.robot_state[-1:] == ['fault'], 5.0, 'robot fault')

        # reset and enable of the robot, then the robot's own emergency stop
        reset = watcher.node.create_client(Trigger, f'/{tag}/reset')
        enable = watcher.node.create_client(SetBool, f'/{tag}/enable')
        estop = watcher.node.create_client(Trigger, f'/{tag}/emergency_stop')
        answer = _call(reset, executor, Trigger.Request())
        assert answer.success, answer.message
        deadline = time.monotonic() + 30.0
        while True:
            answer = _call(enable, executor, SetBool.Request(data=True))
            if answer.success or time.monotonic() > deadline:
                break
            spin_until(executor, lambda: True, 1.0)
            time.sleep(0.2)
        assert answer.success, answer.message
        spin_until(executor, lambda: all(watcher.state(j) == 'enabled' for j in SEEDS), 10.0,
                   'every joint enabled again')
        spin_until(executor, estop.service_is_ready, 10.0, 'the e-stop service')
        t0 = time.monotonic()
        answer = _call(estop, executor, Trigger.Request())
        assert answer.success, answer.message
        spin_until(executor, lambda: all(watcher.state(j) == 'fault' for j in SEEDS), 10.0,
                   'every joint in fault after the robot\'s e-stop')
        times = {j: 1e3 * (watcher.when(j, 'fault', t0) - t0) for j in SEEDS}
        print('robot e-stop (service, seen here) -> ' + ', '.join(
            f'{j} {ms:.1f} ms' for j, ms in times.items()) + ' (4 ms = one period at 250 Hz)')
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
        out, _ = proc.communicate(timeout=120)
        executor.remove_node(watcher.node)
        watcher.node.destroy_node()
    print(out[-3000:])
    # the run went to fault on purpose: bringup says which joints, and every child stopped
    assert proc.returncode == 1, out
    assert 'went to fault during the run' in out
    for name in [f'{j}.composition' for j in SEEDS] + ['robot_interface']:
        assert f'{name} exited with code 0' in out, out
    assert not group_alive(proc.pid)
