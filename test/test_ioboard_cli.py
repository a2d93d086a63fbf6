# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""``pam-actuator emulate`` as a process, and ``pam-actuator calibrate tare | zero | check``
against it (no ROS node is started)."""

from __future__ import annotations

import re
import subprocess
import sys
import time

import pytest

from pam_actuator import cli
from pam_actuator.core.params import ParameterError
from pam_actuator.drivers.calibration import config_from_data, load_config, write_calibration

CLI = [sys.executable, '-m', 'pam_actuator.cli']


@pytest.fixture
def emulator(tmp_path):
    """An emulated board on a pty at 500 Hz, and the driver_config it wrote."""
    config = tmp_path / 'board.yaml'
    proc = subprocess.Popen(CLI + ['emulate', '--serial', '--write-config', str(config),
                                   '--duration', '60', '--set', 'controller.rate_hz=500'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 30
        while not config.exists():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, 'the emulator wrote no config'
            time.sleep(0.05)
        yield config
    finally:
        proc.terminate()
        proc.wait(10)


def test_tare_zero_and_check_write_and_read_the_calibration(emulator, capsys):
    text = emulator.read_text()
    # a load cell amplifier's offset 0.3 V off (-300 N), the encoder's zero 4000 counts off
    # (-1.53 rad): both outside the plausible ranges; and the user's comments
    text = (text.replace('load_cell_a: {gain: 1000 N/V, offset: 1 V}',
                         '# amplifiers: 1 V at 0 N\n  load_cell_a: {gain: 1000 N/V, offset: 1.3 V}'
                         '  # the left one')
            .replace('zero: 0 counts', 'zero: 4000 counts') + '# end of the board file\n')
    emulator.write_text(text)
    before = load_config(emulator).calibration
    assert before.load_cells[0].offset_v == 1.3 and before.encoder.zero_counts == 4000
    assert cli.main(['calibrate', 'check', str(emulator), '--duration', '0.5']) == 1
    out = capsys.readouterr().out
    assert 'outside the plausible range: angle_rad, force_a_n' in out
    assert cli.main(['calibrate', 'tare', str(emulator), '--samples', '100']) == 0
    assert cli.main(['calibrate', 'zero', str(emulator), '--samples', '20']) == 0
    out = capsys.readouterr().out
    assert 'load cell a: offset 1.300000 V ->' in out
    assert 'encoder: zero 4000 counts -> 0 counts' in out
    after = load_config(emulator).calibration
    # the emulated amplifier reads 1 V at 0 N; the vented muscles pull only the twin's noise
    assert after.load_cells[0].offset_v == pytest.approx(1.0, abs=0.01)
    assert after.load_cells[1].offset_v == pytest.approx(1.0, abs=0.01)
    assert after.encoder.zero_counts == 0
    # only the three values changed: every comment and line as the user wrote them
    lines, new = text.splitlines(), emulator.read_text().splitlines()
    changed = [(a, b) for a, b in zip(lines, new) if a != b]
    assert len(lines) == len(new) and len(changed) == 3, changed
    a, b, zero = (line for _, line in changed)
    assert re.fullmatch(r'  load_cell_a: \{gain: 1000 N/V, offset: \d\.\d{6} V\}'
                        r'  # the left one', a)
    assert re.fullmatch(r'  load_cell_b: \{gain: 1000 N/V, offset: \d\.\d{6} V\}', b)
    assert zero.endswith('direction: 1, zero: 0 counts}')
    assert '  # amplifiers: 1 V at 0 N' in new and new[-1] == '# end of the board file'
    assert cli.main(['calibrate', 'check', str(emulator), '--duration', '0.5']) == 0
    assert 'all readings plausible' in capsys.readouterr().out


def test_calibrate_refuses_a_bad_file_in_one_line(tmp_path, capsys):
    path = tmp_path / 'bad.yaml'
    path.write_text('udp: 127.0.0.1:5555\ncalibration: {adc_full_scale: 10 volts}\n')
    assert cli.main(['calibrate', 'check', str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "calibration.adc_full_scale = '10 volts': unit 'volts'" in err


def test_emulate_refuses_bad_options_in_one_line(capsys):
    for argv, message in ((['--udp', 'nohost'], 'must be HOST:PORT'),
                          (['--serial', '--fault', 'explode=1'], 'unknown kind; allowed'),
                          (['--serial', '--fault', 'drop=2'], 'drop must be a number in [0, 1]'),
                          (['--serial', '--fault', 'late=0.5'], 'late=0.5: needs delay=MS'),
                          (['--serial', '--fault', 'reorder=-1'], 'reorder must be a number'),
                          (['--serial', '--adc-bits', '17'], 'must be in 1-16')):
        assert cli.main(['emulate', *argv]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and message in err, err


BOARD_FILE = """\
# the module on the bench
port: /dev/ttyACM0   # the Teensy
calibration:
  valve_a: {input_gain: 1.25 V/bar, input_offset: 0 V, output_gain: 1.25 V/bar,
            output_offset: 0 V, range: [0 V, 10 V]}
  valve_b: {input_gain: 1.25 V/bar, input_offset: 0 V, output_gain: 1.25 V/bar,
            output_offset: 0 V, range: [0 V, 10 V]}
  load_cell_a:
    gain: 1000 N/V     # amplifier 1
    offset: "1 V"      # tared by hand
  load_cell_b: {gain: 1000 N/V, offset: 1 V}
  encoder: {counts_per_rev: 16384 counts/rev, direction: 1, zero: 0 counts}  # AMT10
"""


def test_write_calibration_changes_the_values_only():
    import yaml

    config = config_from_data(yaml.safe_load(BOARD_FILE), 'board.yaml')
    out = write_calibration(config, {('load_cell_a', 'offset'): '1.012345 V',
                                     ('load_cell_b', 'offset'): '0.998 V',
                                     ('encoder', 'zero'): '-12 counts'}, BOARD_FILE)
    assert out == (BOARD_FILE.replace('offset: "1 V"', 'offset: "1.012345 V"')
                   .replace('offset: 1 V}', 'offset: 0.998 V}')
                   .replace('zero: 0 counts}', 'zero: -12 counts}'))
    c = config_from_data(yaml.safe_load(out), 'board.yaml').calibration
    assert (c.load_cells[0].offset_v, c.load_cells[1].offset_v, c.encoder.zero_counts) == \
        (1.012345, 0.998, -12)


def test_write_calibration_refuses_what_it_cannot_write_alone():
    import yaml

    shared = (BOARD_FILE.replace('load_cell_b: {gain: 1000 N/V, offset: 1 V}', 'load_cell_b: *a')
              .replace('  load_cell_a:\n', '  load_cell_a: &a\n'))
    config = config_from_data(yaml.safe_load(shared), 'board.yaml')
    with pytest.raises(ParameterError, match='cannot rewrite calibration.load_cell_a.offset '
                       'alone .* set by hand: calibration.load_cell_a.offset = 0.9 V'):
        write_calibration(config, {('load_cell_a', 'offset'): '0.9 V'}, shared)
    with pytest.raises(ParameterError, match="encoder.zero = '1.5 counts': counts must be "
                       'whole'):
        write_calibration(config, {('encoder', 'zero'): '1.5 counts'}, shared)
