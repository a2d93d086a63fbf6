# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""``pam-actuator experiment``: bad input refused on one line, exit 2, nothing written."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from pam_actuator import cli

REPO = Path(__file__).resolve().parent.parent

BAD_RUNS = [
    ('bad --set value', ['--set', 'controller.kp=abc'], 'controller.kp'),
    ('--set without =', ['--set', 'controller.kp'], 'expected KEY=VALUE'),
    ('unknown key', ['--set', 'controller.gain=1'], "unknown parameter 'controller.gain'"),
    ('non-finite value', ['--set', 'twin.tip_mass_kg=.inf'], 'twin.tip_mass_kg = inf'),
    ('T_D >= T_I', ['--set', 'controller.td_s=0.08', '--set', 'controller.ti_s=0.08'],
     'controller.td_s = 0.08: must be < controller.ti_s = 0.08'),
    ('Xi < 1', ['--set', 'controller.xi=0.9'], r'controller.xi = 0.9: must be a finite number'),
    ('alpha >= 1', ['--set', 'controller.alpha=1.0'], 'controller.alpha = 1.0: must be'),
    ('negative T_D', ['--set', 'controller.td_s=-0.001'], 'controller.td_s = -0.001'),
]


def run_cli(capsys, argv):
    """Run ``pam-actuator`` in-process: (exit code, stdout, stderr)."""
    code = cli.main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def assert_refused(code, err, match, *outputs):
    """Exit 2, one line on stderr naming the problem, no traceback, no output files."""
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith('pam-actuator experiment: error: ')
    assert match in lines[0] or re.search(match, lines[0]), lines[0]
    assert 'Traceback' not in err
    for path in outputs:
        assert not path.exists(), path
        assert not path.parent.exists() or path.parent.is_dir()


@pytest.mark.parametrize('what, args, match', BAD_RUNS, ids=[b[0] for b in BAD_RUNS])
def test_bad_settings_are_refused(capsys, tmp_path, what, args, match):
    out_json, out_png = tmp_path / 'out' / 'm.json', tmp_path / 'out' / 'p.png'
    code, _, err = run_cli(capsys, ['experiment', 'torque_0p5hz', '--quiet', *args,
                                    '--json', str(out_json), '--plot', str(out_png)])
    assert_refused(code, err, match, out_json, out_png)
    assert not (tmp_path / 'out').exists()


@pytest.mark.parametrize('text, match', [
    ('/**:\n  ros__parameters:\n    controller: {kq: 1}\n', "unknown parameter 'controller.kq'"),
    ('/**:\n  ros__parameters:\n    controller: {xi: 0.2}\n', 'controller.xi = 0.2'),
    ('/**:\n  ros__parameters:\n    controller: {kp: .nan}\n', 'controller.kp = nan'),
    ('controller: {kp: [1\n', 'not valid YAML'),
])
def test_bad_params_file_is_refused(capsys, tmp_path, text, match):
    params = tmp_path / 'bad.yaml'
    params.write_text(text)
    out_json = tmp_path / 'm.json'
    code, _, err = run_cli(capsys, ['experiment', 'fig7', '--quiet', '--params', str(params),
                                    '--json', str(out_json)])
    assert_refused(code, err, match, out_json)
    assert str(params) in err


def test_missing_params_file_is_refused(capsys, tmp_path):
    code, _, err = run_cli(capsys, ['experiment', 'fig7', '--params', str(tmp_path / 'no.yaml')])
    assert_refused(code, err, 'cannot read parameter file')


def test_bad_scenario_file_is_refused(capsys, tmp_path):
    sc = tmp_path / 'sc.yaml'
    sc.write_text('duration_s: 1\ntorque: {type: sine, amplitude: .nan, frequency_hz: 1}\n'
                  'stiffness: 60\n')
    out_json = tmp_path / 'm.json'
    code, _, err = run_cli(capsys, ['experiment', str(sc), '--json', str(out_json)])
    assert_refused(code, err, 'amplitude = nan', out_json)
    code, _, err = run_cli(capsys, ['experiment', 'fig9'])
    assert_refused(code, err, "scenario 'fig9'")


def test_output_into_a_file_is_refused_before_running(capsys, tmp_path):
    blocker = tmp_path / 'file'
    blocker.write_text('x')
    code, _, err = run_cli(capsys, ['experiment', 'torque_0p5hz', '--json',
                                    str(blocker / 'm.json')])
    assert_refused(code, err, 'is not a folder')


def test_refusal_from_a_real_process_has_no_traceback(tmp_path):
    out_json = tmp_path / 'm.json'
    p = subprocess.run([sys.executable, '-m', 'pam_actuator.cli', 'experiment', 'fig7',
                        '--quiet', '--set', 'controller.xi=0.5', '--json', str(out_json)],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert p.returncode == 2
    assert len(p.stderr.strip().splitlines()) == 1 and 'Traceback' not in p.stderr
    assert p.stdout == '' and not out_json.exists()


def test_compare_prints_all_four_controllers(capsys, tmp_path):
    sc = tmp_path / 'short.yaml'
    sc.write_text('name: short\nduration_s: 1.2\nsettle_s: 0.4\n'
                  'torque: {type: sine, amplitude: 10, frequency_hz: 2}\nstiffness: 60\n'
                  'set: {twin.link_locked: true}\n')
    out_json = tmp_path / 'cmp' / 'm.json'
    code, out, err = run_cli(capsys, ['experiment', str(sc), '--compare', '--quiet',
                                      '--json', str(out_json)])
    assert code == 0, err
    rows = [line.split()[0] for line in out.splitlines() if line.startswith('  ')]
    for name in ('passivity', 'pid', 'pid_ff', 'leadlag'):
        assert name in rows, out
    data = json.loads(out_json.read_text())
    assert data['scenario'] == 'short'
    assert set(data['controllers']) == {'passivity', 'pid', 'pid_ff', 'leadlag'}
    for m in data['controllers'].values():
        assert isinstance(m['torque_nrmse'], float) and m['stable'] in (True, False)


def test_example_scenario_runs_and_writes_json(capsys, tmp_path):
    out_json = tmp_path / 'm.json'
    scenario = REPO / 'scenarios' / 'stiffness_steps.yaml'
    code, out, err = run_cli(capsys, ['experiment', str(scenario), '--quiet',
                                      '--json', str(out_json)])
    assert code == 0, err
    m = json.loads(out_json.read_text())
    assert m['scenario'] == 'stiffness_steps'
    for key in ('torque_rmse', 'torque_nrmse', 'torque_lag_ms', 'stiffness_rmse',
                'stiffness_nrmse', 'stable'):
        assert key in m
    assert m['torque_nrmse'] is None                  # constant torque reference
    assert m['stiffness_nrmse'] < 0.5 and m['stable'] is True


def subcommand_options() -> dict[str, dict[str, object]]:
    """Every subcommand's options: {command: {option string: argparse action}}."""
    import argparse

    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {name: {s: a for a in p._actions for s in a.option_strings}
            for name, p in sub.choices.items()}


def test_a_shared_option_means_the_same_in_every_command():
    shape = {}
    for command, options in subcommand_options().items():
        for option in ('--params', '--set', '--json', '--plot', '--output', '--namespace',
                       '--record', '--overwrite', '--duration', '--scenario', '--controller',
                       '--lockstep', '--log-dir', '--quiet'):
            if option in options:
                a = options[option]
                # the namespace's default differs on purpose: plot finds it in the bag
                shape.setdefault(option, {})[command] = repr((
                    type(a).__name__, a.dest, a.metavar, a.type, a.choices, a.nargs,
                    a.default if option != '--namespace' else None))
    for option, by_command in shape.items():
        assert len(set(by_command.values())) == 1, (option, by_command)
    # the groups are used where the options are: the settings in every command that reads
    # parameters, the outputs wherever a file is written
    assert set(shape['--params']) == {'experiment', 'bringup', 'setpoint', 'identify', 'excite',
                                      'tune', 'emulate', 'calibrate'}
    assert set(shape['--json']) == {'experiment', 'bringup', 'plot', 'identify', 'tune',
                                    'bench'}
    assert set(shape['--overwrite']) == {'bringup', 'record', 'excite'}


@pytest.mark.parametrize('target, message', [
    ('{tmp}', 'is a folder; give a file name'),
    ('/', 'is a folder; give a file name'),
    ('/dev/full', 'exists and is not a regular file'),
    ('/proc/no/such/dir/p.yaml', 'cannot write (No such file or directory)'),
    ('{tmp}/file.txt/p.yaml', 'is not a folder'),
])
def test_write_defaults_refuses_what_is_not_a_file_in_one_line(capsys, tmp_path, target, message):
    (tmp_path / 'file.txt').write_text('keep\n')
    target = target.replace('{tmp}', str(tmp_path))
    assert cli.main(['params', '--write-defaults', target]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert (tmp_path / 'file.txt').read_text() == 'keep\n'


def test_write_defaults_writes_whole_or_leaves_the_old_file(capsys, tmp_path):
    from pam_actuator.core.params import load_parameter_file

    out = tmp_path / 'defaults.yaml'
    assert cli.main(['params', '--write-defaults', str(out)]) == 0
    assert load_parameter_file(out)['controller.kp'] > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ['defaults.yaml']   # no temp file
    disk = tmp_path / 'small'
    disk.mkdir()
    mounted = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=4k', 'tmpfs', str(disk)],
                             capture_output=True).returncode == 0
    if not mounted:
        pytest.skip('cannot mount a small tmpfs here (needs root); a full disk is untested')
    try:
        (disk / 'defaults.yaml').write_text('previous\n')
        capsys.readouterr()
        assert cli.main(['params', '--write-defaults', str(disk / 'defaults.yaml')]) == 2
        err = capsys.readouterr().err.strip()
        assert 'No space left on device' in err and len(err.splitlines()) == 1
        assert (disk / 'defaults.yaml').read_text() == 'previous\n'
        assert sorted(p.name for p in disk.iterdir()) == ['defaults.yaml']
    finally:
        subprocess.run(['umount', str(disk)], check=False)


@pytest.mark.parametrize('name', ['o.txt', 'plotfile', 'fig.jpeg'])
def test_a_plot_name_must_say_its_format(capsys, tmp_path, name):
    assert cli.main(['experiment', 'torque_0p5hz', '--plot', str(tmp_path / name)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'give a file name ending in .png, .pdf, .svg' in err
    assert list(tmp_path.iterdir()) == []


def test_outputs_on_a_full_disk_leave_the_previous_files(capsys, tmp_path):
    """--json, --plot and --log are written whole or not at all: on a full disk the run ends
    with one line and exit 2, and the files of the previous run are as they were."""
    disk = tmp_path / 'small'
    disk.mkdir()
    if subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=12k', 'tmpfs', str(disk)],
                      capture_output=True).returncode != 0:
        pytest.skip('cannot mount a small tmpfs here (needs root); a full disk is untested')
    try:
        for name in ('m.json', 'p.png', 'l.csv'):
            (disk / name).write_text(f'previous {name}\n')
        for option, name in (('--json', 'm.json'), ('--plot', 'p.png'), ('--log', 'l.csv')):
            capsys.readouterr()
            assert cli.main(['experiment', 'torque_0p5hz', option, str(disk / name)]) == 2
            err = capsys.readouterr().err.strip().splitlines()
            assert err[-1].startswith(f'pam-actuator experiment: error: {option} {disk / name}')
            assert 'No space left on device' in err[-1]
        assert sorted(p.name for p in disk.iterdir()) == ['l.csv', 'm.json', 'p.png']
        for name in ('m.json', 'p.png', 'l.csv'):
            assert (disk / name).read_text() == f'previous {name}\n'
    finally:
        subprocess.run(['umount', str(disk)], check=False)


def test_outputs_get_the_usual_permissions(capsys, tmp_path):
    import os
    import stat

    out = tmp_path / 'm.json'
    assert cli.main(['experiment', 'torque_0p5hz', '--json', str(out)]) == 0
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~mask


@pytest.mark.parametrize('delay_s', [0.3, 2.5])
def test_ctrl_c_while_the_modules_load_or_run_is_one_line_and_130(tmp_path, delay_s):
    """SIGINT while `pam-actuator experiment` imports numpy and scipy, or while it runs."""
    import signal
    import time

    long = tmp_path / 'long.yaml'            # minutes of loop: still running at the signal
    long.write_text('duration_s: 600\nsettle_s: 1\ntorque: {type: sine, amplitude: 5, '
                    'frequency_hz: 1}\nstiffness: 60\n')
    proc = subprocess.Popen([sys.executable, '-c', 'import sys; from pam_actuator.cli import '
                             'main; sys.exit(main())', 'experiment', str(long), '--quiet'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(delay_s)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert 'Traceback' not in err and err.strip().endswith('interrupted'), err


def test_an_error_that_a_ctrl_c_caused_while_loading_is_the_interrupt(monkeypatch, capsys):
    """numpy turns a SIGINT during its import into an ImportError of its own: still 130
    and one line."""
    import signal
    import time

    def build_parser():
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(5.0)
        except KeyboardInterrupt:
            raise ImportError('PyCapsule_Import could not import module "datetime"') from None

    monkeypatch.setattr(cli, 'build_parser', build_parser)
    assert cli.main(['experiment', 'fig7']) == 130
    err = capsys.readouterr().err
    assert err.strip() == 'pam-actuator: interrupted' and 'Traceback' not in err, err


def test_without_a_ctrl_c_an_error_while_loading_is_raised(monkeypatch):
    def build_parser():
        raise ImportError('no module named numpy')

    monkeypatch.setattr(cli, 'build_parser', build_parser)
    with pytest.raises(ImportError, match='numpy'):
        cli.main(['experiment', 'fig7'])


#: A folder that refuses writes even to root (Linux mounts /proc/sys read-only).
READ_ONLY = Path('/proc/sys')


@pytest.mark.skipif(not READ_ONLY.is_dir() or __import__('os').access(READ_ONLY, 2),
                    reason='needs a folder that refuses writes to this user (/proc/sys)')
@pytest.mark.parametrize('argv, option', [
    (['experiment', 'torque_0p5hz', '--json', 'm.json'], '--json'),
    (['experiment', 'torque_0p5hz', '--plot', 'p.png'], '--plot'),
    (['experiment', 'torque_0p5hz', '--log', 'l.csv'], '--log'),
    (['bringup', '--lockstep', '--scenario', 'fig7', '--record', 'bag'], '--record'),
    (['bringup', '--lockstep', '--scenario', 'fig7', '--json', 'm.json'], '--json'),
    (['bringup', '--lockstep', '--scenario', 'fig7', '--log-dir', 'logs'], '--log-dir'),
    (['record', 'bag', '--duration', '1'], 'DIR'),
    (['excite', '--from-twin-profile', '--record', 'bag'], '--record'),
    (['identify', '--from-twin', '--muscle', 'a', '-o', 'a.yaml'], '-o'),
    (['params', '--write-defaults', 'p.yaml'], '--write-defaults'),
])
def test_an_output_in_a_read_only_folder_is_refused_before_anything_runs(capsys, argv, option):
    """Found before the run (nothing starts), one line and exit 2."""
    i = argv.index(option) + 1 if option in argv else 1
    argv = [*argv[:i], str(READ_ONLY / argv[i]), *argv[i + 1:]]
    assert cli.main(argv) == 2
    captured = capsys.readouterr()
    assert f'{READ_ONLY} is not writable' in captured.err
    assert len(captured.err.strip().splitlines()) == 1, captured.err
    assert 'started' not in captured.out
