# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""End to end: `pam-actuator bringup` starts the suite as separate processes (and, with
``--composed``, as one process) on the twin in lockstep, plays a short torque & stiffness
profile, records it; the tracking read from the bag is compared with the offline loop
(`core.experiment.run_scenario`) for the same scenario and settings, and every process must
have exited with code 0 and left nothing behind.
"""

from __future__ import annotations

import json
import re
import subprocess
import time

import pytest

from pam_actuator.tools.suite import default_params_files
from pam_actuator.sim.experiment import run_scenario
from pam_actuator.core.params import Settings
from pam_actuator.nodes.params import NODE_SPEC
from pam_actuator.sim.scenarios import load_scenario

from helpers import PAM, group_alive, short_fig7

pytest.importorskip('rclpy')

pytestmark = pytest.mark.process

RATE_HZ = 500.0
#: A short Fig. 7: torque 2.2 Hz +-15 N m with stiffness 60 +-15 N m/rad at 0.37 Hz.
PROFILE = short_fig7('e2e_fig7', 2.0, 0.5)
CHILDREN = ('hardware_interface', 'force_controller_a', 'force_controller_b', 'allocator',
            'recorder')


def _pids(stdout: str) -> dict[str, int]:
    return {m[1]: int(m[2]) for m in re.finditer(r'started (\S+) \(pid (\d+)\)', stdout)}


@pytest.mark.slow
@pytest.mark.timeout(600)         # bringup alone may take its 300 s under load
@pytest.mark.parametrize('composed', [False, True], ids=['processes', 'composed'])
def test_suite_in_lockstep_tracks_as_offline_and_stops_cleanly(tmp_path, ros_env, composed):
    scenario_file = tmp_path / 'e2e_fig7.yaml'
    scenario_file.write_text(PROFILE)
    bag, metrics_file = tmp_path / 'bag', tmp_path / 'metrics.json'
    temporary = tmp_path / 'tmp'
    temporary.mkdir()
    argv = [PAM, 'bringup', '--scenario', str(scenario_file), '--lockstep',
            '--set', f'controller.rate_hz={RATE_HZ}', '--namespace', '/e2e',
            '--json', str(metrics_file), '--log-dir', str(tmp_path / 'logs')]
    children = ('composition', 'recorder') if composed else CHILDREN
    # composed: the metrics without --record, from a recording of the run's own
    done = subprocess.run(argv + (['--composed'] if composed else ['--record', str(bag)]),
                          capture_output=True, text=True, timeout=300,
                          env=dict(ros_env, TMPDIR=str(temporary)))
    assert done.returncode == 0, done.stdout + done.stderr
    for name in children:
        assert f'{name} exited with code 0' in done.stdout, done.stdout
    # one process group per child, and none of them is left
    pids = _pids(done.stdout)
    assert set(pids) == set(children)
    assert not [name for name, pid in pids.items() if group_alive(pid)]
    if composed:          # the run's own recording and override files are gone with it
        assert 'bag: ' not in done.stdout and not bag.exists()
        assert not list(temporary.glob('pam_actuator_bag_*')), list(temporary.iterdir())
    else:
        assert (bag / 'metadata.yaml').is_file() and f'bag: {bag}' in done.stdout
        _assert_every_sample_recorded_with_its_twin_topics(bag)
    assert not list(temporary.glob('pam_actuator_overrides_*')), list(temporary.iterdir())

    measured = json.loads(metrics_file.read_text())
    scenario = load_scenario(scenario_file)
    settings = Settings.from_files(default_params_files(), {'controller.rate_hz': RATE_HZ},
                                   extra=NODE_SPEC)
    offline = run_scenario(scenario, settings).metrics
    print(f'e2e lockstep: torque_nrmse {measured["torque_nrmse"]:.4f} (offline '
          f'{offline["torque_nrmse"]:.4f}), stiffness_nrmse {measured["stiffness_nrmse"]:.4f} '
          f'(offline {offline["stiffness_nrmse"]:.4f})')
    assert measured['rate_hz'] == pytest.approx(RATE_HZ, rel=1e-6)
    assert measured['samples'] >= 0.95 * RATE_HZ * (scenario.duration_s - scenario.settle_s)
    assert measured['stable'] is True
    assert measured['torque_nrmse'] <= 1.5 * offline['torque_nrmse']
    # lockstep answers every sample before the next: no period late or held
    assert 'lateness: late_fraction 0, held_fraction 0' in done.stdout, done.stdout
    assert measured['enabled_periods'] > 0
    assert measured['late_fraction'] == measured['held_fraction'] == 0.0


def _assert_every_sample_recorded_with_its_twin_topics(bag) -> None:
    """From before the play to the end, each joint_states sample's twin/truth and
    valve_commands are in the bag (the last period's may be cut by the stop)."""
    from rosbags.highlevel import AnyReader

    stamps: dict[str, list[int]] = {}          # header stamps (twin time in lockstep)
    logged: dict[str, int] = {}                 # the bag's first log time per topic
    with AnyReader([bag]) as reader:
        for connection, log_time, raw in reader.messages():
            logged.setdefault(connection.topic, log_time)
            if connection.topic in ('/e2e/joint_states', '/e2e/twin/truth',
                                    '/e2e/valve_commands'):
                msg = reader.deserialize(raw, connection.msgtype)
                stamps.setdefault(connection.topic, []).append(
                    msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
    truth, applied = set(stamps['/e2e/twin/truth']), set(stamps['/e2e/valve_commands'])
    assert logged['/e2e/twin/truth'] < logged['/e2e/torque_reference'], \
        'twin/truth recorded only after the play began'
    samples = [t for t in stamps['/e2e/joint_states'] if t >= min(truth)]
    assert len([t for t in samples if t not in truth]) <= 1, 'twin/truth samples lost'
    assert len([t for t in samples if t not in applied]) <= 2, 'valve_commands lost'


def _interrupt_bringup(tmp_path, ros_env, namespace: str, when: str):
    """Start a lockstep bringup without a scenario, send it SIGINT once a line containing
    ``when`` is printed; (exit code, the lines before the signal, stdout, stderr)."""
    proc = subprocess.Popen([PAM, 'bringup', '--namespace', namespace, '--lockstep',
                             '--set', f'controller.rate_hz={RATE_HZ}',
                             '--log-dir', str(tmp_path / 'logs')],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=ros_env)
    lines = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            if when in line:
                break
        proc.send_signal(2)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, ''.join(lines), ''.join(lines) + out, err


def test_sigint_to_bringup_stops_every_child(tmp_path, ros_env):
    """Ctrl-C on bringup (no scenario; lockstep, so that a loaded machine cannot make the
    hardware interface time out): every child stops with code 0, no group is left."""
    code, before, stdout, err = _interrupt_bringup(tmp_path, ros_env, '/e2e_sigint',
                                                   'running; Ctrl-C stops the suite')
    assert 'running' in before, stdout + err
    assert code == 0, stdout + err
    pids = _pids(stdout)
    assert set(pids) == set(CHILDREN) - {'recorder'}
    for name in pids:
        assert f'{name} exited with code 0' in stdout
    assert not [name for name, pid in pids.items() if group_alive(pid)]


@pytest.mark.process
def test_sigint_while_the_nodes_start_is_an_interrupt_not_a_failure(tmp_path, ros_env):
    """Ctrl-C as soon as the children are started (they are still importing their modules:
    one that has not set up its handling dies of the signal): exit 130, no child reported as
    failed, no group left."""
    code, _, stdout, err = _interrupt_bringup(tmp_path, ros_env, '/e2e_early',
                                              'started allocator')
    assert code == 130, stdout + err
    assert 'failed' not in err and 'Traceback' not in err, err
    pids = _pids(stdout)
    assert set(pids) == set(CHILDREN) - {'recorder'}
    assert not [name for name, pid in pids.items() if group_alive(pid)]
