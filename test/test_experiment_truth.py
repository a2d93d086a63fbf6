# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""The experiment tool tells the truth: parameter precedence, lag, steps, logs, limits,
bandwidth, end stops, undefined metrics, pipes and aliasing."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pam_actuator import cli
from pam_actuator.core.params import Settings
from pam_actuator.sim.experiment import run_scenario
from pam_actuator.sim.scenarios import load_scenario


def run_cli(capsys, argv):
    """Run ``pam-actuator`` in-process: (exit code, stdout, stderr)."""
    code = cli.main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def scenario_file(tmp_path: Path, body: str, name: str = 'case') -> Path:
    path = tmp_path / f'{name}.yaml'
    path.write_text(body)
    return path


SEEDED = """duration_s: 0.4
settle_s: 0.1
torque: {type: sine, amplitude: 5, frequency_hz: 2}
stiffness: 60
"""


# -- 1. one precedence rule: defaults < files < scenario set: < --set -------------------------
def test_experiment_set_beats_the_scenarios_own_set_and_says_so(capsys, tmp_path):
    own = scenario_file(tmp_path, SEEDED + 'set: {twin.seed: 3}\n', 'own')
    plain = scenario_file(tmp_path, SEEDED, 'plain')
    out = tmp_path / 'm.json'
    code, _, err = run_cli(capsys, ['experiment', str(own), '--quiet', '--set', 'twin.seed=7',
                                    '--json', str(out)])
    assert code == 0
    assert 'note: twin.seed = 7 from the command line overrides scenario own' in err
    got = json.loads(out.read_text())
    want = run_scenario(load_scenario(plain), Settings({'twin.seed': 7})).metrics
    assert got['torque_rmse'] == want['torque_rmse']


def test_experiment_params_file_loses_to_the_scenarios_set(capsys, tmp_path):
    own = scenario_file(tmp_path, SEEDED + 'set: {twin.seed: 3}\n', 'own')
    plain = scenario_file(tmp_path, SEEDED, 'plain')
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    twin:\n      seed: 7\n')
    out = tmp_path / 'm.json'
    assert run_cli(capsys, ['experiment', str(own), '--quiet', '--params', str(params),
                            '--json', str(out)])[0] == 0
    want = run_scenario(load_scenario(plain), Settings({'twin.seed': 3})).metrics
    assert json.loads(out.read_text())['torque_rmse'] == want['torque_rmse']


def test_tune_set_beats_its_own_locked_link(capsys, monkeypatch):
    import pam_actuator.sim.tuning as tuning

    seen = {}

    class Stop(Exception):
        pass

    def spy(settings):
        seen.update(settings.as_dict())
        raise Stop

    monkeypatch.setattr(tuning, 'ClosedLoop', spy)
    with pytest.raises(Stop):
        cli.main(['tune', '--set', 'twin.link_locked=false', '--set', 'twin.tip_mass_kg=1'])
    err = capsys.readouterr().err
    assert seen['twin.link_locked'] is False and seen['twin.tip_mass_kg'] == 1.0
    assert seen['controller.xi'] == 1.0                 # the method's own C = K_P stays
    assert "overrides tune's set-up twin.link_locked = True" in err


def test_tune_refuses_a_set_of_what_it_varies(capsys):
    code, _, err = run_cli(capsys, ['tune', '--set', 'controller.kp=3'])
    assert code == 2 and 'tune sets it itself' in err and 'controller.kp' in err


def test_identify_from_twin_set_beats_its_own_free_link(capsys, monkeypatch, tmp_path):
    import pam_actuator.identification.excitation as excitation

    seen = {}

    class Stop(Exception):
        pass

    class Spy:
        @staticmethod
        def from_settings(settings):
            seen.update(settings.as_dict())
            raise Stop

    monkeypatch.setattr(excitation, 'Twin', Spy)
    with pytest.raises(Stop):
        cli.main(['identify', '--from-twin', '--muscle', 'a', '--quiet',
                  '--set', 'twin.link_locked=true', '--json', str(tmp_path / 'r.json')])
    assert seen['twin.link_locked'] is True
    assert "overrides identify --from-twin's set-up twin.link_locked = False" in \
        capsys.readouterr().err


def test_bringup_set_beats_the_scenarios_set_for_the_nodes_and_the_checks(capsys, tmp_path):
    from pam_actuator.commands.bringup import Plan

    own = scenario_file(tmp_path, SEEDED + 'set: {twin.seed: 3, limits.torque_max_nm: 4}\n',
                        'own')
    args = cli.build_parser().parse_args(['bringup', '--scenario', str(own),
                                          '--set', 'twin.seed=7',
                                          '--set', 'limits.torque_max_nm=6'])
    plan = Plan(args)                  # the 5 N m profile passes the command line's 6 N m
    assert plan.overrides['twin.seed'] == 7 and plan.settings['twin.seed'] == 7
    assert "overrides scenario own's set: twin.seed = 3" in capsys.readouterr().err


def test_setpoint_says_a_scenarios_set_is_not_applied(capsys, monkeypatch, tmp_path):
    import pam_actuator.commands.setpoint as setpoint

    monkeypatch.setattr(setpoint, '_play', lambda *args: 0)       # no suite to play to
    own = scenario_file(tmp_path, SEEDED + 'set: {limits.torque_max_nm: 150}\n', 'own')
    code, _, err = run_cli(capsys, ['setpoint', '--scenario', str(own)])
    assert code == 0 and 'set: (limits.torque_max_nm) is not applied' in err
    # the profile is checked against the suite's limits, not the scenario's
    big = scenario_file(tmp_path, SEEDED.replace('amplitude: 5', 'amplitude: 90')
                        + 'set: {limits.torque_max_nm: 150}\n', 'big')
    code, _, err = run_cli(capsys, ['setpoint', '--scenario', str(big)])
    assert code == 2 and 'must be a finite torque in [-70, 70] N m' in err


# -- 2. lag within half a period of the reference's dominant frequency ------------------------
@pytest.mark.parametrize('frequency_hz', [0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0])
@pytest.mark.parametrize('delay_ms', [0.0, 3.0, 12.0])
def test_lag_of_a_delayed_sine_at_every_frequency(frequency_hz, delay_ms):
    from pam_actuator.core.metrics import lag_ms

    dt = 1e-3
    t = np.arange(0.0, 5.0, dt)
    ref = 15.0 * np.sin(2 * np.pi * frequency_hz * t)
    measured = 15.0 * np.sin(2 * np.pi * frequency_hz * (t - delay_ms / 1000.0))
    measured += np.random.default_rng(1).normal(0.0, 0.05, t.size)
    assert lag_ms(ref, measured, dt) == pytest.approx(delay_ms, abs=0.1)


def test_lag_of_a_torque_sine_on_the_twin_is_milliseconds_at_6_hz():
    sc = load_scenario_text("""duration_s: 3
settle_s: 1
torque: {type: sine, amplitude: 15, frequency_hz: 6}
stiffness: 60
set: {twin.link_locked: true}
""")
    assert abs(run_scenario(sc).metrics['torque_lag_ms']) < 10.0


def load_scenario_text(text: str):
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        return load_scenario(scenario_file(Path(folder), text))


# -- 6. one setpoint validation: experiment refuses what setpoint refuses ---------------------
@pytest.mark.parametrize('torque, stiffness, match', [
    (100, 60, 'torque = 100.0: must be a finite torque in [-70, 70] N m (limits.torque_max_nm)'),
    (5, -10, 'stiffness = -10.0: must be a finite stiffness in [0, 200] N m/rad'),
])
def test_experiment_refuses_out_of_limit_setpoints_as_setpoint_does(capsys, tmp_path, torque,
                                                                    stiffness, match):
    path = scenario_file(tmp_path, f'duration_s: 0.3\ntorque: {torque}\nstiffness: {stiffness}\n')
    code, _, err = run_cli(capsys, ['experiment', str(path), '--quiet'])
    assert code == 2 and match in err and len(err.strip().splitlines()) == 1
    code, _, err2 = run_cli(capsys, ['setpoint', '--scenario', str(path)])
    assert code == 2 and err2.split(': error: ')[1] == err.split(': error: ')[1]


def test_experiment_clips_and_reports_with_the_option(capsys, tmp_path):
    path = scenario_file(tmp_path, 'duration_s: 0.3\ntorque: 100\nstiffness: 60\n')
    out = tmp_path / 'm.json'
    code, _, err = run_cli(capsys, ['experiment', str(path), '--quiet', '--clip-setpoints',
                                    '--json', str(out)])
    assert code == 0
    assert 'warning: ' in err and 'torque = 100.0' in err and 'clipped' in err
    assert json.loads(out.read_text())['saturation_fraction'] == 1.0


def test_tune_refuses_an_out_of_limit_operating_point(capsys):
    code, _, err = run_cli(capsys, ['tune', '--torque', '100'])
    assert code == 2 and '--torque = 100.0: must be a finite torque in [-70, 70]' in err


# -- 10. a closed pipe ends quietly; no reference above half the control rate -----------------
def test_a_closed_pipe_ends_quietly(tmp_path):
    import subprocess

    from helpers import PAM

    path = scenario_file(tmp_path, SEEDED)
    proc = subprocess.Popen([PAM, 'experiment', str(path), '--quiet'], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()                   # the reader is gone before the first line is written
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) in (0, 141), err
    assert 'Traceback' not in err and 'Error' not in err, err


def test_a_reference_above_half_the_control_rate_is_refused(capsys, tmp_path):
    path = scenario_file(tmp_path, 'duration_s: 0.3\ntorque: {type: sine, amplitude: 5, '
                         'frequency_hz: 600}\nstiffness: 60\n')
    code, _, err = run_cli(capsys, ['experiment', str(path), '--quiet'])
    assert code == 2
    assert 'torque[0].frequency_hz = 600 Hz: must be <= 500 Hz, half the control rate' in err


# -- 8. end stops and the allocator's model range ---------------------------------------------
FREE_TIP = """duration_s: 1.5
settle_s: 0.5
torque: {type: sine, amplitude: 10, frequency_hz: 1}
stiffness: 60
set: {twin.link_locked: false, twin.tip_mass_kg: 5}
"""


def test_a_free_link_on_its_end_stops_is_reported(capsys, tmp_path):
    path = scenario_file(tmp_path, FREE_TIP)
    out = tmp_path / 'm.json'
    code, stdout, err = run_cli(capsys, ['experiment', str(path), '--quiet', '--json', str(out)])
    m = json.loads(out.read_text())
    assert code == 0 and m['hit_end_stop'] is True and m['end_stop_fraction'] > 0.1
    assert 'warning: the link touched its end stops' in err
    assert 'hit_end_stop' in stdout


def test_a_locked_link_never_hits_an_end_stop():
    sc = load_scenario_text(SEEDED + 'set: {twin.link_locked: true}\n')
    assert run_scenario(sc).metrics['hit_end_stop'] is False


@pytest.mark.parametrize('key, value, theta, rate', [
    ('limits.angle_max_rad', 0.5, 0.7, 0.0),
    ('limits.rate_max_mps', 0.05, 0.0, 5.0),
])
def test_the_allocators_model_range_is_a_parameter(key, value, theta, rate):
    from pam_actuator.core.allocator import Allocator

    default = Allocator.from_settings(Settings()).step(0.0, 60.0, theta, rate)
    narrow = Allocator.from_settings(Settings({key: value})).step(0.0, 60.0, theta, rate)
    assert not default.input_clipped and narrow.input_clipped


# -- 9. undefined is not non-finite; --compare prints what is defined -------------------------
def test_a_null_metric_says_why(capsys, tmp_path):
    from pam_actuator.core.metrics import scenario_metrics

    t = np.arange(0.0, 1.0, 1e-3)
    log = {'time_s': t, 'torque_ref_nm': np.full_like(t, 5.0), 'torque_nm': 5.0 + 0.01 * t,
           'stiffness_ref_nm_per_rad': 60 + 5 * np.sin(t), 'stiffness_est_nm_per_rad': 60 + t,
           'force_ref_a_n': 300 + 0 * t, 'force_a_n': 300 + t}
    log['stiffness_est_nm_per_rad'][10] = np.nan
    m = scenario_metrics(log, 0.0, 1e-3)
    assert m['torque_nrmse'] is None and 'constant' in m['torque_nrmse_reason']
    assert m['torque_rmse'] is not None and 'torque_rmse_reason' not in m
    assert m['stiffness_nrmse'] is None and 'non-finite' in m['stiffness_nrmse_reason']


def test_the_json_marks_a_non_finite_value(tmp_path):
    from pam_actuator.commands.common import metrics_for_json, write_json

    write_json(tmp_path / 'm.json', metrics_for_json({'torque_rmse': float('inf'), 'x': 1.0}))
    got = json.loads((tmp_path / 'm.json').read_text())
    assert got == {'torque_rmse': None, 'torque_rmse_reason': 'non-finite: inf', 'x': 1.0}


def test_compare_on_constant_references_prints_what_is_defined(capsys, tmp_path):
    path = scenario_file(tmp_path, 'duration_s: 0.3\ntorque: 5\nstiffness: 60\n')
    code, out, _ = run_cli(capsys, ['experiment', str(path), '--quiet', '--compare'])
    assert code == 0
    rows = [line.split() for line in out.splitlines() if line.split()[:1] == ['passivity']]
    assert rows and '-' not in rows[0]
    assert 'torque_rmse' in out
    assert 'torque_nrmse: undefined: the reference is constant (every controller)' in out


# -- 3. step metrics for every step -----------------------------------------------------------
def second_order_step(t, t_step, size, zeta, wn):
    tau = np.clip(t - t_step, 0.0, None)
    wd = wn * np.sqrt(1 - zeta ** 2)
    y = 1 - np.exp(-zeta * wn * tau) * (np.cos(wd * tau)
                                        + zeta / np.sqrt(1 - zeta ** 2) * np.sin(wd * tau))
    return size * np.where(t >= t_step, y, 0.0)


def test_step_metrics_of_known_responses():
    from pam_actuator.core.metrics import step_metrics

    t = np.arange(0.0, 2.0, 1e-3)
    ref = np.where(t >= 0.5, 25.0, 0.0) - np.where(t >= 1.2, 25.0, 0.0)
    tau = 0.01                                           # first order: no overshoot
    first = 25.0 * np.clip(1 - np.exp(-(t - 0.5) / tau), 0, None) * (t < 1.2) + \
        25.0 * np.exp(-(t - 1.2) / tau) * (t >= 1.2)
    m = step_metrics(t, ref, first, 'torque')
    up, down = m['torque_steps']
    assert (up['from'], up['to'], down['to']) == (0.0, 25.0, 0.0)
    assert up['rise_ms'] == pytest.approx(tau * np.log(9) * 1000, abs=1.0)
    assert up['settling_ms'] == pytest.approx(tau * np.log(50) * 1000, abs=1.0)
    assert up['overshoot_pct'] == 0.0 and abs(up['steady_state_error']) < 1e-6
    assert down['rise_ms'] == pytest.approx(up['rise_ms'], abs=1.0)
    zeta = 0.5                                           # second order: 16.3 % overshoot
    m = step_metrics(t, np.where(t >= 0.5, 25.0, 0.0), second_order_step(t, 0.5, 25, zeta, 200),
                     'torque')
    assert m['torque_overshoot_pct'] == pytest.approx(
        100 * np.exp(-np.pi * zeta / np.sqrt(1 - zeta ** 2)), abs=0.3)


def test_a_sine_has_no_steps():
    from pam_actuator.core.metrics import find_steps

    t = np.arange(0.0, 2.0, 1e-3)
    assert find_steps(15 * np.sin(2 * np.pi * 20 * t)).size == 0
    stepped = np.where(t >= 1, 10.0, 0.0) + 5 * np.sin(2 * np.pi * 3 * t)
    assert find_steps(stepped).tolist() == [1000]


STEP = """duration_s: 2
settle_s: 0.5
torque: {type: step, time_s: 1, value: 25}
stiffness: [{type: constant, value: 60}, {type: step, time_s: 1.5, value: 20}]
set: {twin.link_locked: true}
"""


def test_experiment_reports_the_steps_of_torque_and_stiffness(capsys, tmp_path):
    path = scenario_file(tmp_path, STEP)
    out = tmp_path / 'm.json'
    code, stdout, _ = run_cli(capsys, ['experiment', str(path), '--quiet', '--json', str(out)])
    m = json.loads(out.read_text())
    assert code == 0
    for what in ('torque', 'stiffness'):
        for key in ('rise_ms', 'overshoot_pct', 'settling_ms', 'steady_state_error'):
            assert f'{what}_{key}' in m, key
        assert f'{what} steps' in stdout
    assert 0.0 < m['torque_rise_ms'] < 100.0 and m['torque_overshoot_pct'] > 1.0
    assert m['torque_steps'][0]['to'] == 25.0 and m['stiffness_steps'][0]['to'] == 80.0


# -- 4. --log: every logged column, with units, CSV and NPZ -----------------------------------
def test_log_writes_every_column_with_units_as_csv_and_npz(capsys, tmp_path):
    from pam_actuator.sim.experiment import LOG_KEYS
    from pam_actuator.tools import baglog

    path = scenario_file(tmp_path, SEEDED)
    for suffix in ('.csv', '.npz'):
        assert run_cli(capsys, ['experiment', str(path), '--quiet',
                                '--log', str(tmp_path / f'run{suffix}')])[0] == 0
    lines = (tmp_path / 'run.csv').read_text().splitlines()
    units, header = lines[0], lines[1].split(',')
    # every column but the probe's measured stiffness, which a run without the probe has not
    unprobed = [k for k in LOG_KEYS if k != 'stiffness_measured_nm_per_rad']
    assert header == unprobed and units.startswith('# units: s,N m,N m,N m/rad')
    table = np.loadtxt(tmp_path / 'run.csv', delimiter=',', comments='#', skiprows=2)
    npz = np.load(tmp_path / 'run.npz')
    assert list(npz['columns']) == header and len(npz['units']) == len(header)
    assert table.shape == (400, len(header))
    for i, name in enumerate(header):
        np.testing.assert_array_equal(table[:, i], np.asarray(npz[name], float), err_msg=name)
    # the names a bag's log has are the offline log's names
    bag_names = {k for k, *_ in baglog._JOINT_STATE_FIELDS} | {k for k, _ in baglog._FLOAT_FIELDS}
    assert bag_names <= set(header)


def test_log_refuses_an_unknown_format(capsys, tmp_path):
    code, _, err = run_cli(capsys, ['experiment', 'fig7', '--log', str(tmp_path / 'x.txt')])
    assert code == 2 and 'must end in .csv or .npz' in err


# -- 5. the saturation report ------------------------------------------------------------------
def test_saturation_is_reported_per_limit_with_the_realised_references(capsys, tmp_path):
    path = scenario_file(tmp_path, 'duration_s: 0.5\ntorque: 5\n'
                         'stiffness: {type: step, time_s: 0.25, value: 190, initial: 60}\n')
    out, log = tmp_path / 'm.json', tmp_path / 'run.npz'
    code, _, err = run_cli(capsys, ['experiment', str(path), '--quiet', '--json', str(out),
                                    '--log', str(log)])
    assert code == 0
    report = json.loads(out.read_text())['saturation']
    assert set(report) == {'torque', 'stiffness', 'pressure', 'angle'}
    assert report['stiffness']['fraction'] > 0.4 and report['torque']['fraction'] == 0.0
    data = np.load(log)
    late = data['time_s'] >= 0.3
    # 190 N m/rad at 5 N m is beyond what 8 bar gives: the realised stiffness is the top of
    # the feasible interval, and the report's excess is the shortfall
    np.testing.assert_allclose(data['stiffness_realised_nm_per_rad'][late],
                               data['stiffness_feasible_max_nm_per_rad'][late])
    assert report['stiffness']['worst_excess'] == pytest.approx(
        float(np.max(190.0 - data['stiffness_realised_nm_per_rad'][late])), rel=1e-9)
    assert 'warning: saturated: stiffness' in err


def test_the_plot_marks_saturation_and_draws_the_realised_references(monkeypatch, tmp_path):
    import matplotlib.pyplot as plt

    from pam_actuator.plotting import plot_result

    figures = []
    monkeypatch.setattr(plt, 'close', figures.append)
    sc = load_scenario_text('duration_s: 0.5\ntorque: 5\nstiffness: {type: step, time_s: 0.25, '
                            'value: 190, initial: 60}\n')
    plot_result(run_scenario(sc), tmp_path / 'p.png')
    labels = {h.get_label() for ax in figures[0].axes for h in ax.get_children()}
    assert {'realised reference', 'saturated', 'feasible interval'} <= labels


# -- 7. bandwidth: a frequency response table for any sweep or chirp --------------------------
SWEEP = """duration_s: 12
torque: {type: stepped, amplitude: 10, frequencies_hz: [1, 2, 4, 6, 8, 10], dwell_s: 2}
stiffness: 60
set: {twin.link_locked: true}
analysis: bandwidth
"""
CHIRP = """duration_s: 12
torque: {type: chirp, amplitude: 10, f0_hz: 0.5, f1_hz: 12}
stiffness: 60
set: {twin.link_locked: true}
analysis: bandwidth
"""


@pytest.mark.parametrize('body, rows', [(SWEEP, 6), (CHIRP, 12)], ids=['stepped', 'chirp'])
def test_a_users_sweep_gets_the_frequency_response_judged_window_by_window(capsys, tmp_path,
                                                                           body, rows):
    path = scenario_file(tmp_path, body)
    out = tmp_path / 'm.json'
    code, stdout, _ = run_cli(capsys, ['experiment', str(path), '--quiet', '--json', str(out)])
    m = json.loads(out.read_text())
    assert code == 0 and m['stable'] is True
    table = m['bandwidth']['response']
    assert len(table) == rows
    assert all({'frequency_hz', 'gain_db', 'phase_deg', 'nrmse', 'stable'} <= set(r)
               for r in table)
    assert table[0]['nrmse'] < 0.05 and table[-1]['nrmse'] > 0.1
    assert 5.0 < m['torque_nrmse_0p1_hz'] < 9.0          # beside the -3 dB point
    assert m['torque_peak_db'] == max(r['gain_db'] for r in table) > 2.0
    assert 'NRMSE above 0.1 from' in stdout and 'peak +' in stdout


def test_the_builtin_sweep_reports_its_peak_and_the_nrmse_crossing_beside_the_3db_point():
    from pam_actuator.sim.scenarios import get_scenario

    m = run_scenario(get_scenario('bandwidth')).metrics
    assert m['stable'] is True and m['torque_minus3db_hz'] is None
    assert m['torque_minus3db_hz_reason'] == 'undefined: the gain stays above -3 dB up to 20 Hz'
    assert m['torque_peak_db'] > 3.0 and 10.0 <= m['torque_peak_hz'] <= 14.0
    assert 5.0 < m['torque_nrmse_0p1_hz'] < 9.0


def test_the_frequency_response_summary_on_a_known_system():
    from pam_actuator.core.metrics import bandwidth_analysis

    dt, dwell, freqs = 1e-3, 2.0, [1.0, 2.0, 4.0, 8.0]
    t = np.arange(0.0, dwell * len(freqs), dt)
    idx = np.minimum((t // dwell).astype(int), len(freqs) - 1)
    f = np.asarray(freqs)[idx]
    gain = np.asarray([1.0, 1.2, 1.5, 0.5])[idx]       # a resonance, then a roll-off
    ref = np.sin(2 * np.pi * f * t)
    bw = bandwidth_analysis(t, ref, gain * ref, freqs, dwell, 0.5)
    assert bw['peak_hz'] == 4.0 and bw['peak_db'] == pytest.approx(20 * np.log10(1.5))
    nrmse = [r['nrmse'] for r in bw['response']]
    np.testing.assert_allclose(nrmse, [0.0, 0.2 / np.sqrt(2), 0.5 / np.sqrt(2),
                                       0.5 / np.sqrt(2)], atol=1e-3)
    assert 1.0 < bw['nrmse_0p1_hz'] < 2.0 and 4.0 < bw['minus3db_hz'] < 8.0
    assert 'minus3db_hz_reason' not in bw
    # a NaN window is not a gain that stays above -3 dB
    bw = bandwidth_analysis(t, ref, np.where(t > 7.0, np.nan, ref), freqs, dwell, 0.5)
    assert bw['minus3db_hz'] is None and bw['minus3db_hz_reason'].startswith('non-finite')


def test_analysis_bandwidth_needs_one_sweep(tmp_path):
    from pam_actuator.sim.scenarios import ScenarioError

    path = scenario_file(tmp_path, 'duration_s: 1\ntorque: {type: sine, amplitude: 1, '
                         'frequency_hz: 2}\nstiffness: 60\nanalysis: bandwidth\n')
    with pytest.raises(ScenarioError, match='analysis: bandwidth needs a torque of one stepped'):
        load_scenario(path)


def test_compare_prints_the_step_metrics_of_each_controller(capsys, tmp_path):
    path = scenario_file(tmp_path, STEP)
    code, out, _ = run_cli(capsys, ['experiment', str(path), '--quiet', '--compare'])
    assert code == 0 and 'torque_overshoot_pct' in out and 'stiffness_rise_ms' in out
    assert sum(line.split()[:1] == ['leadlag'] for line in out.splitlines()) == 2


def test_excite_set_beats_its_own_free_link(capsys):
    from pam_actuator.commands.excite import _Plan

    args = cli.build_parser().parse_args(['excite', '--from-twin-profile', '--duration', '2',
                                          '--set', 'twin.link_locked=true'])
    plan = _Plan(args)
    assert plan.overrides['twin.link_locked'] is True and plan.settings['twin.link_locked']
    assert "overrides excite's set-up twin.link_locked = False" in capsys.readouterr().err


@pytest.mark.parametrize('theta', [5.0, 20.0, -1e308])
def test_the_stiffness_estimate_beyond_the_model_range_is_that_at_its_edge(theta):
    from pam_actuator.core.allocator import Allocator

    allocator = Allocator.from_settings(Settings())
    k = allocator.stiffness_estimate(3e5, 3e5, theta)
    assert isinstance(k, float)
    assert k == allocator.stiffness_estimate(3e5, 3e5, float(np.sign(theta)))   # 1 rad edge
    np.testing.assert_array_equal(allocator.stiffness_estimate(
        np.array([3e5]), np.array([3e5]), np.array([theta])), [k])
