# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""`pam-actuator setpoint`: bad input refused before anything is published; a setpoint reaches
a late subscriber; a scenario's profile is played at its rate."""

from __future__ import annotations

import subprocess
import threading
import time

import numpy as np
import pytest

from helpers import PAM, ros_context
from pam_actuator.cli import main as cli_main
from pam_actuator.sim.scenarios import load_scenario

rclpy = pytest.importorskip('rclpy')


@pytest.mark.parametrize('argv, message', [
    (['--torque', 'nan'], '--torque = nan: must be a finite torque in [-70, 70] N m'),
    (['--torque', 'inf'], '--torque = inf'),
    (['--torque', '70.5'], 'limits.torque_max_nm'),
    (['--torque', '1e308'], '--torque'),
    (['--stiffness', '-1'], '--stiffness = -1.0: must be a finite stiffness in [0, 200]'),
    (['--stiffness', 'nan'], '--stiffness'),
    (['--stiffness', '250'], 'limits.stiffness_max_nm_per_rad'),
    (['--torque', '10', '--set', 'limits.torque_max_nm=5'], '[-5, 5]'),
    ([], 'nothing to publish'),
    (['--scenario', 'fig7', '--torque', '1'], 'either --scenario or --torque'),
    (['--scenario', 'gravity'], 'torque_source = gravity'),
    (['--scenario', 'no_such_thing'], 'not a built-in'),
    (['--scenario', 'fig7', '--rate', '50'], '--rate = 50.0: must be a rate in [200, 10000]'),
    (['--scenario', 'fig7', '--set', 'limits.torque_max_nm=10'], "scenario 'fig7': torque"),
    (['--torque', '1', '--rate', '500'], '--scenario only'),
    (['--torque', '1', '--namespace', 'a b'], '--namespace'),
    (['--torque', '1', '--wait', '0'], '--wait'),
    (['--torque', '1', '--set', 'controller.kp=-1'], 'controller.kp'),
])
def test_bad_input_is_one_line_and_exit_2(capsys, argv, message):
    assert cli_main(['setpoint'] + argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith('pam-actuator setpoint: error: ')
    assert message in err


def test_scenario_file_out_of_limits_is_refused(tmp_path, capsys):
    path = tmp_path / 'big.yaml'
    path.write_text('duration_s: 2\ntorque: {type: sine, amplitude: 90, frequency_hz: 1}\n'
                    'stiffness: 60\n')
    assert cli_main(['setpoint', '--scenario', str(path)]) == 2
    err = capsys.readouterr().err
    assert "scenario 'big': torque" in err and '[-70, 70]' in err


def _subscriber(domain_id: int, namespace: str, received: dict, stop: threading.Event,
                ready: threading.Event):
    """A volatile-QoS subscriber would miss a setpoint sent before it joined; this one is
    transient local, as the allocator is, and keeps every value with its arrival time."""
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64

    from pam_actuator.tools.rosutil import setpoint_qos

    with ros_context(domain_id) as context:
        node = rclpy.create_node('listener', namespace=namespace, context=context)
        for name in ('torque_reference', 'stiffness_reference'):
            node.create_subscription(
                Float64, name,
                lambda m, name=name: received.setdefault(name, []).append(
                    (time.monotonic(), m.data)), setpoint_qos())
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        ready.set()
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.02)
        node.destroy_node()


@pytest.mark.ros
@pytest.mark.process
def test_once_reaches_a_subscriber_and_exits_0(ros_env, ros_domain_id):
    received: dict = {}
    stop, ready = threading.Event(), threading.Event()
    thread = threading.Thread(target=_subscriber,
                              args=(ros_domain_id, '/sp1', received, stop, ready))
    thread.start()
    try:
        ready.wait(10)
        done = subprocess.run([PAM, 'setpoint', '--torque', '12.5', '--stiffness', '80',
                               '--namespace', 'sp1'], capture_output=True, text=True,
                              timeout=60, env=ros_env)
        deadline = time.monotonic() + 5
        while len(received) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        stop.set()
        thread.join(10)
    assert done.returncode == 0, done.stderr
    assert [v for _, v in received['torque_reference']] == [12.5]
    assert [v for _, v in received['stiffness_reference']] == [80.0]
    assert 'published: /sp1/torque_reference = 12.5, /sp1/stiffness_reference = 80' in \
        done.stdout


@pytest.mark.process
def test_once_without_subscriber_says_so_and_exits_1(ros_env):
    done = subprocess.run([PAM, 'setpoint', '--torque', '1', '--namespace', '/nobody_sp',
                           '--wait', '0.5'], capture_output=True, text=True, timeout=60,
                          env=ros_env)
    assert done.returncode == 1
    assert 'no subscriber on /nobody_sp/torque_reference within 0.5 s' in done.stderr


@pytest.mark.ros
@pytest.mark.process
def test_scenario_is_played_at_its_rate(ros_env, ros_domain_id, tmp_path):
    path = tmp_path / 'short.yaml'
    path.write_text('duration_s: 1.0\ntorque: {type: sine, amplitude: 10, frequency_hz: 1}\n'
                    'stiffness: [60, {type: step, time_s: 0.5, value: 20}]\n')
    scenario = load_scenario(path)
    received: dict = {}
    stop, ready = threading.Event(), threading.Event()
    thread = threading.Thread(target=_subscriber,
                              args=(ros_domain_id, '/sp2', received, stop, ready))
    thread.start()
    try:
        ready.wait(10)
        done = subprocess.run([PAM, 'setpoint', '--scenario', str(path), '--rate', '250',
                               '--namespace', '/sp2'], capture_output=True, text=True,
                              timeout=60, env=ros_env)
        time.sleep(0.3)
    finally:
        stop.set()
        thread.join(10)
    assert done.returncode == 0, done.stderr
    torque = np.array(received['torque_reference'])
    stiffness = np.array(received['stiffness_reference'])
    # the listener's queue is one deep (the setpoints' latched QoS): it hears what its thread
    # takes in time, 133 of 250 in one loaded run; a fifth is far from a player that publishes
    # once, and more than the rate would be a player too fast
    assert 0.2 * 250 <= len(torque) <= 250 + 2, len(torque)
    # the values are the profile at the time of publishing: the receive times reproduce it
    # within the scheduling jitter of the player and the listener
    t = torque[:, 0] - torque[0, 0]
    expected, _ = scenario.references(np.clip(t, 0.0, 1.0))
    assert np.median(np.abs(torque[:, 1] - expected)) < 0.5
    # the last value is the profile's end, and it stays in force
    tq_end, k_end = scenario.references(np.array([1.0]))
    assert torque[-1, 1] == pytest.approx(float(tq_end[0]), abs=1e-9)
    assert stiffness[-1, 1] == pytest.approx(float(k_end[0]))
    assert set(np.round(stiffness[:, 1], 9)) <= {60.0, 80.0}
