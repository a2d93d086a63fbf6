# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""``pam-actuator excite``: the identification profile played through the hardware interface.

The end-to-end tests run what the README's real-module recipe says, on the twin in lockstep,
as separate processes (a ROS domain of this test run, on this host only): ``identify
--write-profile`` writes a training profile, ``excite --profile ... --start-suite --record``
plays it through a ``hardware_interface`` process and records it, a second ``excite
--from-twin-profile`` records a test set, a third has a sensor fault injected (the three at
once, in three namespaces), and ``identify BAG --test BAG`` fits muscle a.  The twin's write
log (``faults.twin_write_log``) is what reached the valves.  The rest: profile files refused
before anything starts, and no play beside another pressure-command publisher.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from pam_actuator import cli
from pam_actuator.commands.excite import twin_profile
from pam_actuator.core.model import MuscleParams
from pam_actuator.core.params import Settings
from pam_actuator.tools.exciter import load_profile_csv
from helpers import PAM

#: 500 Hz halves the samples of each simulated second; the excitation is designed at it.
RATE_HZ = 500.0
TRAIN_S, TEST_S = 10.0, 8.0
PMAX_PA = Settings()['limits.pressure_max_pa']
#: The hardware interface's blend from the measured pressures after enable (config/nodes.yaml).
ENABLE_RAMP_S = 0.2


def _write_log(path: Path) -> np.ndarray:
    """The twin's write log: rows of time_s, P_a, P_b, wall_s."""
    return np.loadtxt(path, delimiter=',', ndmin=2)


@pytest.fixture(scope='module')
def played(tmp_path_factory, ros_env):
    """Three excite runs at once, each with its own hardware_interface process (twin,
    lockstep) in its own namespace: the training profile from ``identify --write-profile``
    and a test profile from ``--from-twin-profile``, both recorded, and a run with a sensor
    fault injected 1 s into the play.  Returns the folder and each run's (code, out, err)."""
    folder = tmp_path_factory.mktemp('excite')
    rate = f'controller.rate_hz={RATE_HZ}'
    done = subprocess.run([PAM, 'identify', '--write-profile', str(folder / 'train.csv'),
                           '--seed', '1', '--duration-s', str(TRAIN_S), '--set', rate],
                          capture_output=True, text=True, timeout=120, env=ros_env)
    assert done.returncode == 0, done.stderr
    runs = {
        'train': ['--profile', str(folder / 'train.csv'), '--record', str(folder / 'train_bag')],
        'test': ['--from-twin-profile', '--seed', '2', '--duration', str(TEST_S), '--record',
                 str(folder / 'test_bag')],
        'fault': ['--from-twin-profile', '--duration', '3', '--set',
                  'faults.inject=nan:force_a@+1'],
    }
    procs = {}
    for name, extra in runs.items():
        argv = [PAM, 'excite', *extra, '--start-suite', '--lockstep', '--set', rate,
                '--set', f'faults.twin_write_log={folder / f"{name}_writes.csv"}',
                '--namespace', f'/excite_{name}_{os.getpid()}',
                '--log-dir', str(folder / f'{name}_logs')]
        procs[name] = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                       text=True, env=ros_env)
    results = {}
    try:
        for name, proc in procs.items():
            out, err = proc.communicate(timeout=600)
            print(out, err)
            results[name] = (proc.returncode, out, err)
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
    return folder, results


def _assert_writes_safe(path: Path) -> np.ndarray:
    """Everything the hardware interface wrote to the valves: finite, within [0, P_max], the
    safe state (vent) last."""
    w = _write_log(path)
    assert np.all(np.isfinite(w[:, 1:3]))
    assert w[:, 1:3].min() >= 0.0 and w[:, 1:3].max() <= PMAX_PA
    np.testing.assert_array_equal(w[-1, 1:3], [0.0, 0.0])
    return w


@pytest.mark.process
@pytest.mark.slow
@pytest.mark.timeout(1200)       # the three plays (the fixture) and a fit: minutes under load
def test_excite_records_a_bag_that_identify_fits_within_3_percent(played, ros_env):
    folder, results = played
    profiles = {'train': load_profile_csv(folder / 'train.csv', PMAX_PA),
                'test': twin_profile(Settings().replace({'controller.rate_hz': RATE_HZ}), 2,
                                     TEST_S)}
    for name, profile in profiles.items():
        code, out, err = results[name]
        assert code == 0, out + err
        assert 'hardware_interface exited with code 0' in out, out
        assert 'recorder exited with code 0' in out, out
        w = _assert_writes_safe(folder / f'{name}_writes.csv')
        # after the enable ramp, every sample of the profile reached the valves as designed:
        # the write at sample stamp t is the profile at t - t0
        t0_ns = int(re.search(r'profile time 0 = sample stamp (\d+) ns', out)[1])
        t_s = (np.round(w[:, 0] * 1e9).astype(np.int64) - t0_ns) * 1e-9
        sel = (t_s >= ENABLE_RAMP_S + 0.01) & (t_s <= profile.duration_s)
        expected = np.array([profile.at(t) for t in t_s[sel]])
        assert sel.sum() >= (profile.duration_s - ENABLE_RAMP_S - 0.02) * RATE_HZ
        np.testing.assert_allclose(w[sel, 1:3], expected, rtol=0, atol=1e-3)
        # the exciter enabled it and disabled it at the end, before the process was stopped
        log = (folder / f'{name}_logs' / 'hardware_interface.log').read_text()
        assert log.index('disabled -> enabled') < log.index('enabled -> disabled'), log
        assert 'fault' not in log.split('enabled -> disabled')[0].split('disabled -> enabled')[1]

    report, params = folder / 'a.json', folder / 'a.yaml'
    done = subprocess.run([PAM, 'identify', str(folder / 'train_bag'), '--test',
                           str(folder / 'test_bag'), '--muscle', 'a', '-o', str(params),
                           '--json', str(report), '--quiet'],
                          capture_output=True, text=True, timeout=300, env=ros_env)
    assert done.returncode == 0, done.stdout + done.stderr
    print(done.stdout)
    tests = json.loads(report.read_text())['test_sets']
    assert len(tests) == 1
    assert tests[0]['max_error_percent'] <= 3.0, tests
    # the written constants load as the nodes and experiments load them
    fitted = MuscleParams.from_mapping(Settings.from_files([params]).section('model.a'))
    assert all(math.isfinite(v) for v in fitted.as_dict().values())
    assert fitted != MuscleParams.from_mapping(Settings().section('model.a'))


@pytest.mark.process
@pytest.mark.slow
@pytest.mark.timeout(1200)       # when it is the first to ask for the plays
def test_a_fault_while_playing_stops_with_its_reason_and_the_valves_vented(played):
    """A sensor fault 1 s into the play: exit 1 naming it, the fault left latched, the
    hardware interface stopped with the safe state written last."""
    folder, results = played
    code, out, err = results['fault']
    assert code == 1, out + err
    assert 'hardware_interface exited with code 0' in out
    assert re.search(r'went to fault \(fault: sensor fault nonfinite:force_a .*\) at \d', err), err
    assert 'the fault stays latched' in out
    _assert_writes_safe(folder / 'fault_writes.csv')
    log = (folder / 'fault_logs' / 'hardware_interface.log').read_text()
    assert 'enabled -> fault' in log and 'enabled -> disabled' not in log


def test_from_twin_profile_is_the_profile_identify_writes(tmp_path):
    path = tmp_path / 'p.csv'
    assert cli.main(['identify', '--write-profile', str(path), '--seed', '3',
                     '--duration-s', '5']) == 0
    written = load_profile_csv(path, PMAX_PA)
    designed = twin_profile(Settings(), 3, 5.0)
    np.testing.assert_allclose(written.time_s, designed.time_s, atol=1e-6)
    np.testing.assert_allclose(written.pressure_a_pa, designed.pressure_a_pa, atol=1e-5)
    np.testing.assert_allclose(written.pressure_b_pa, designed.pressure_b_pa, atol=1e-5)


def _profile_text(rows, header='time_s,pressure_a_pa,pressure_b_pa') -> str:
    return '# test profile\n' + header + '\n' + '\n'.join(','.join(r) for r in rows) + '\n'


GOOD = [('0.000', '150000', '140000'), ('0.001', '150500', '139500'),
        ('0.002', '151000', '139000')]
BAD = {
    'missing column': (_profile_text([r[:2] for r in GOOD], 'time_s,pressure_a_pa'),
                       'no column pressure_b_pa'),
    'NaN': (_profile_text([GOOD[0], ('0.001', 'nan', '139500'), GOOD[2]]),
            r'pressure_a_pa = nan in row 2.*finite'),
    'not a number': (_profile_text([GOOD[0], ('0.001', '', '139500'), GOOD[2]]),
                     r"pressure_a_pa = '' in row 2: must be a number"),
    'above P_max': (_profile_text([GOOD[0], ('0.001', '150000', '900000'), GOOD[2]]),
                    r'pressure_b_pa = 900000 Pa at time_s 0.001.*\[0, 800000\] Pa'),
    'negative': (_profile_text([GOOD[0], ('0.001', '-5000', '139500'), GOOD[2]]),
                 r'pressure_a_pa = -5000 Pa.*\[0, 800000\] Pa'),
    'bar': (_profile_text([('0.000', '1.5', '1.4'), ('0.001', '1.505', '1.395')]),
            'looks like bar'),
    'kPa': (_profile_text([('0.000', '150', '140'), ('0.001', '150.5', '139.5')]),
            'looks like kPa'),
    'time backwards': (_profile_text([GOOD[0], GOOD[2], GOOD[1]]),
                       'times must increase strictly'),
    'one row': (_profile_text(GOOD[:1]), 'at least 2'),
}


@pytest.mark.parametrize('case', sorted(BAD))
def test_bad_profile_is_refused_with_one_line_and_nothing_started(case, tmp_path, capsys):
    text, match = BAD[case]
    path = tmp_path / 'bad.csv'
    path.write_text(text)
    bag, logs = tmp_path / 'bag', tmp_path / 'logs'
    code = cli.main(['excite', '--profile', str(path), '--start-suite', '--lockstep',
                     '--record', str(bag), '--log-dir', str(logs)])
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith('pam-actuator excite: error: ')
    assert re.search(match, lines[0]), lines[0]
    assert not bag.exists() and not logs.exists()


def test_good_profile_loads_and_interpolates(tmp_path):
    path = tmp_path / 'good.csv'
    path.write_text(_profile_text([(f'{5.0 + float(t):.3f}', a, b) for t, a, b in GOOD]))
    profile = load_profile_csv(path, PMAX_PA)
    np.testing.assert_allclose(profile.time_s, [0.0, 0.001, 0.002])
    np.testing.assert_allclose(profile.at(0.0005), (150250.0, 139750.0))
    assert profile.at(-1.0) == (150000.0, 140000.0)
    assert profile.at(10.0) == (151000.0, 139000.0)


def test_lockstep_without_start_suite_and_long_duration_are_refused(tmp_path, capsys):
    path = tmp_path / 'good.csv'
    path.write_text(_profile_text(GOOD))
    assert cli.main(['excite', '--profile', str(path), '--lockstep']) == 2
    assert '--lockstep: needs --start-suite' in capsys.readouterr().err
    assert cli.main(['excite', '--profile', str(path), '--duration', '1']) == 2
    assert 'longer than the profile' in capsys.readouterr().err


@pytest.mark.ros
@pytest.mark.process
def test_refuses_to_play_beside_another_pressure_command_publisher(tmp_path, ros_env,
                                                                   ros_context):
    """A force controller left running (here a stray publisher): nothing is enabled."""
    import rclpy
    from sensor_msgs.msg import FluidPressure

    from pam_actuator.nodes.common import qos_command

    namespace = f'/excite_stray_{os.getpid()}'
    node = rclpy.create_node('force_controller_a', namespace=namespace, context=ros_context)
    try:
        node.create_publisher(FluidPressure, 'muscle_a/pressure_command', qos_command())
        done = subprocess.run(
            [PAM, 'excite', '--from-twin-profile', '--duration', '2', '--start-suite',
             '--lockstep', '--set', f'controller.rate_hz={RATE_HZ}', '--namespace', namespace,
             '--log-dir', str(tmp_path / 'logs')],
            capture_output=True, text=True, timeout=300, env=ros_env)
    finally:
        node.destroy_node()
    assert done.returncode == 1, done.stdout + done.stderr
    # named once discovery has the stray's node; its endpoint can come first (seen under load)
    assert re.search(r'(force_controller_a|a node not yet discovered by name) also publishes '
                     + re.escape(f'{namespace}/muscle_a/pressure_command'), done.stderr), \
        done.stderr
    assert 'hardware_interface exited with code 0' in done.stdout
    assert 'profile played to its end' not in done.stdout
