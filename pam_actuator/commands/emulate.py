# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""``pam-actuator emulate``: the module's I/O board in software, with the twin behind it."""

from __future__ import annotations

import argparse
import sys
import time

from ..core.params import load_yaml_text
from ..errors import UsageError
from .common import (add_duration_option, add_settings_options, check_writable,
                     settings_from_args)


def add_parser(sub) -> None:
    """Register the subcommand."""
    from ..drivers.emulator import FAULT_KINDS

    p = sub.add_parser(
        'emulate', help='emulate the I/O board (serial pseudo-terminal or UDP) with the twin '
        'behind it',
        description='Run the I/O board\'s firmware behaviour (docs/ioboard_protocol.md: '
        'handshake, samples at controller.rate_hz, commands, the board watchdog, ADC and DAC '
        'quantisation, the calibration) with the twin behind it in real time, for '
        'driver:=ioboard and pam-actuator calibrate. --serial opens a pseudo-terminal and '
        'prints its path; --udp HOST:PORT listens there. Ctrl-C ends it.')
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument('--serial', action='store_true', help='open a pseudo-terminal (the '
                       'board\'s serial port) and print its path')
    where.add_argument('--udp', metavar='HOST:PORT', help='listen on this UDP address')
    p.add_argument('--config', metavar='FILE', help='the calibration of the emulated module '
                   '(an ioboard driver_config; its port/udp is not used); default: the '
                   'built-in one of docs/ioboard.md')
    p.add_argument('--write-config', metavar='FILE', help='write a driver_config for this '
                   'emulator (the calibration, with port or udp set to where it listens)')
    p.add_argument('--fault', action='append', default=[], metavar='KIND=VALUE',
                   help='misbehave, repeatable: ' + '; '.join(f'{k} ({v})'
                                                              for k, v in FAULT_KINDS.items()))
    p.add_argument('--seed', type=int, default=1, help='seed of the --fault draws (default 1)')
    p.add_argument('--adc-bits', type=int, default=12, help='ADC resolution, 1-16 (default 12)')
    p.add_argument('--dac-bits', type=int, default=12, help='DAC resolution, 1-16 (default 12)')
    add_duration_option(p, default='until Ctrl-C')
    add_settings_options(p, applies_to='the twin and the board\'s rate',
                         example='controller.rate_hz=500')
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Open the link, print where it is, and emulate until Ctrl-C or --duration."""
    import yaml

    from ..core.files import atomic_output
    from ..drivers.calibration import DEFAULT_CONFIG, config_from_data, load_config, parse_udp
    from ..drivers.emulator import Emulator, PtyLink, UdpLink, parse_faults
    from .record import check_duration

    settings = settings_from_args(args)
    faults = parse_faults(args.fault)
    for name in ('adc_bits', 'dac_bits'):
        if not 1 <= getattr(args, name) <= 16:
            raise UsageError(f'--{name.replace("_", "-")} {getattr(args, name)}: must be in '
                             '1-16')
    check_duration(args.duration)
    config = (load_config(args.config) if args.config
              else config_from_data(load_yaml_text(DEFAULT_CONFIG), 'the built-in calibration'))
    check_writable(args.write_config, '--write-config')
    if args.udp:
        try:
            host, port = parse_udp(args.udp, '--udp')
        except ValueError as e:
            raise UsageError(str(e)) from e
        try:
            link = UdpLink(host, port)
        except OSError as e:
            raise UsageError(f'--udp {args.udp}: cannot listen there ({e.strerror or e})') from e
    else:
        link = PtyLink()

    def log(text: str) -> None:
        print(f'[{time.strftime("%H:%M:%S")}] {text}', flush=True)

    try:
        emulator = Emulator(settings, config.calibration, link, faults, log=log,
                            seed=args.seed, adc_bits=args.adc_bits, dac_bits=args.dac_bits)
        if args.write_config:
            data = dict(config.raw)
            data.pop('port', None)
            data.pop('udp', None)
            data = {('port' if args.serial else 'udp'): link.path, **data}
            # whole or not at all: whoever waits for the file never reads half of it
            with atomic_output(args.write_config, '--write-config', UsageError) as f:
                f.write('# written by pam-actuator emulate; the calibration of the emulated '
                        'module\n')
                yaml.safe_dump(data, f, sort_keys=False, default_flow_style=None, width=96)
        print(f'I/O board emulated on {link.path} ({"serial" if args.serial else "UDP"}), '
              f'{settings["controller.rate_hz"]:g} Hz' + (f'; driver_config {args.write_config}'
                                                          if args.write_config else ''),
              flush=True)
        end = None if args.duration is None else time.monotonic() + args.duration
        try:
            emulator.run(lambda: end is not None and time.monotonic() >= end)
        except KeyboardInterrupt:
            pass
        print(f'{emulator.sent} samples sent, {emulator.commands} commands received, '
              f'{emulator.trips} watchdog trips, {emulator.reader.bad} bad frames received',
              file=sys.stderr)
    finally:
        link.close()
    return 0
