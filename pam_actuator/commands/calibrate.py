# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""``pam-actuator calibrate tare | zero | check``: the I/O board's calibration, on the board."""

from __future__ import annotations

import argparse
import statistics
import time

from ..errors import UsageError
from .common import add_duration_option, add_settings_options, settings_from_args

ACTIONS = {'tare': 'muscles vented: zero the load cells (their offsets, V) and write them to '
                   'the file',
           'zero': 'the encoder\'s zero (counts) at the present angle, written to the file',
           'check': 'print live scaled readings against their plausible ranges (faults.*); '
                    'exit 1 if one is outside'}


def add_parser(sub) -> None:
    """Register the subcommand."""
    p = sub.add_parser(
        'calibrate', help='tare the load cells, zero the encoder or check the readings of the '
        'I/O board',
        description='Talk to the I/O board (real or pam-actuator emulate) named by an ioboard '
        'driver_config and calibrate it. ' + ' '.join(f'{k}: {v}.' for k, v in ACTIONS.items())
        + ' tare and zero rewrite those values in the file (its comments and layout kept). Run '
        'it with the hardware interface stopped: the board talks to one host.')
    p.add_argument('action', choices=tuple(ACTIONS), help='what to do')
    p.add_argument('config', metavar='FILE', help='the driver_config (port or udp, calibration)')
    p.add_argument('--samples', type=int, default=250,
                   help='samples averaged by tare and zero (default 250)')
    add_duration_option(p, of=' (check: of printing readings)', default='2 s')
    add_settings_options(p, applies_to='the plausible ranges (faults.*) and the angle\'s '
                         'theta0', example='faults.force_max_n=5000')
    p.set_defaults(run=run)


def _collect(driver, n: int, settle_s: float, period_s: float):
    """``n`` new raw samples, after ``settle_s`` of vented writes; the board's watchdog is fed
    with the vent (0 Pa, dump open) all along."""
    out, last = [], None
    start = time.monotonic()
    deadline = start + settle_s + n * period_s * 4 + 2.0
    while len(out) < n:
        if time.monotonic() > deadline:
            raise UsageError(f'only {len(out)} of {n} samples from the board within '
                             f'{deadline - start:.1f} s')
        driver.safe_write(0.0, 0.0)
        time.sleep(period_s)
        latest = driver.latest_sample()
        if latest is None or time.monotonic() - start < settle_s:
            continue
        if last is None or latest[0].seq != last:
            last = latest[0].seq
            out.append(latest[0])
    return out


def run(args: argparse.Namespace) -> int:
    """Open the board, do the action, close it vented."""
    from ..core.files import atomic_output
    from ..drivers.calibration import load_config, write_calibration
    from ..drivers.ioboard import IoBoardDriver
    from .record import check_duration

    settings = settings_from_args(args)
    if not 1 <= args.samples <= 1_000_000:
        raise UsageError(f'--samples {args.samples}: must be in 1-1000000')
    check_duration(args.duration)
    config = load_config(args.config)
    driver = IoBoardDriver(settings, config, any_rate=True)
    try:
        period = 1.0 / driver.ack.rate_hz
        cal = config.calibration
        print(f'I/O board 0x{driver.ack.board_id:08x} on {config.address}: '
              f'{driver.ack.rate_hz} Hz, ADC {driver.ack.adc_bits} bits, DAC '
              f'{driver.ack.dac_bits} bits', flush=True)
        if args.action == 'check':
            return _check(driver, settings, args.duration or 2.0, period)
        samples = _collect(driver, args.samples, 1.0 if args.action == 'tare' else 0.1, period)
        if args.action == 'tare':
            changes = {}
            for i, m in enumerate('ab'):
                volts = statistics.fmean(cal.adc_volts(s.adc[2 + i]) for s in samples)
                spread = statistics.pstdev(cal.adc_volts(s.adc[2 + i]) for s in samples)
                old = cal.load_cells[i].offset_v
                changes[(f'load_cell_{m}', 'offset')] = f'{volts:.6f} V'
                print(f'load cell {m}: offset {old:.6f} V -> {volts:.6f} V (noise '
                      f'{spread * 1e3:.3f} mV rms, '
                      f'{(volts - old) * cal.load_cells[i].gain_n_per_v:+.2f} N)')
        else:
            counts = round(statistics.fmean(s.encoder for s in samples))
            e = cal.encoder
            changes = {('encoder', 'zero'): f'{counts} counts'}
            print(f'encoder: zero {e.zero_counts} counts -> {counts} counts (the present angle is '
                  f'theta0 = {settings["geometry.theta0_rad"]:g} rad)')
        text = write_calibration(config, changes)
        with atomic_output(args.config, args.config, UsageError) as f:
            f.write(text)
        print(f'written to {args.config}')
        return 0
    finally:
        driver.safe_write(0.0, 0.0)
        driver.close()


def _check(driver, settings, duration_s: float, period_s: float) -> int:
    """Readings at about 5 Hz against the detector's plausible ranges; 1 if one is out."""
    from ..drivers.base import LinkFault

    f = settings.section('faults')
    theta0 = settings['geometry.theta0_rad']
    ranges = {'angle_rad': (theta0 - f['angle_max_rad'], theta0 + f['angle_max_rad']),
              'force_a_n': (f['force_min_n'], f['force_max_n']),
              'force_b_n': (f['force_min_n'], f['force_max_n']),
              'pressure_a_pa': (f['pressure_min_pa'], f['pressure_max_pa']),
              'pressure_b_pa': (f['pressure_min_pa'], f['pressure_max_pa'])}
    print('plausible: ' + ', '.join(f'{k} [{lo:.4g}, {hi:.4g}]' for k, (lo, hi) in ranges.items()))
    bad = set()
    end = time.monotonic() + duration_s
    next_print = 0.0
    while time.monotonic() < end:
        driver.safe_write(0.0, 0.0)
        time.sleep(period_s)
        if time.monotonic() < next_print:
            continue
        next_print = time.monotonic() + 0.2
        try:
            m = driver.read()
        except LinkFault as e:
            raise UsageError(str(e)) from e
        values = dict(zip(ranges, (m.theta_rad, m.force_a_n, m.force_b_n, m.pressure_a_pa,
                                   m.pressure_b_pa)))
        out = [k for k, v in values.items()
               if not (ranges[k][0] <= v <= ranges[k][1])]
        bad.update(out)
        print(f't {m.time_s:8.3f} s  ' + '  '.join(f'{k} {v:10.4g}' for k, v in values.items())
              + ('  OUT: ' + ' '.join(out) if out else ''), flush=True)
    print('all readings plausible' if not bad else 'outside the plausible range: '
          + ', '.join(sorted(bad)))
    return 1 if bad else 0
