# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""The I/O board's configuration file: the transport, the link's limits and the calibration.

One YAML file (the ``driver_config`` of ``driver:=ioboard``, also read by ``pam-actuator
emulate`` and ``calibrate``)::

    port: /dev/ttyACM0            # pyserial; or  udp: 192.168.1.50:5555
    baud: 1000000
    board_watchdog: 100 ms        # the board vents when commands stop this long
    link_timeout: 100 ms          # no sample this long: sensor fault
    handshake_timeout: 2 s
    crc_error_rate_max: 0.02      # bad frames per frame over crc_window frames: sensor fault
    crc_window: 500
    calibration:
      adc_full_scale: 10 V
      dac_full_scale: 10 V
      valve_a: {input_gain: 1.25 V/bar, input_offset: 0 V, output_gain: 1.25 V/bar,
                output_offset: 0 V, range: [0 V, 10 V]}
      valve_b: {...}
      load_cell_a: {gain: 1000 N/V, offset: 1 V}
      load_cell_b: {...}
      encoder: {counts_per_rev: 16384 counts/rev, direction: 1, zero: 0 counts}

Every dimensional value is ``NUMBER UNIT`` with the unit spelled out (``V/bar``, ``N/V``,
``ms`` ...); a missing unit, a wrong one, a missing channel or an unknown key is refused with
one line naming the file, the key, the value and what is allowed (:class:`ParameterError`).

Scaling (SI out, gauge pressures):

* valve command: ``V = input_offset + input_gain * P[bar]``, clamped to ``range``, to the
  DAC code ``round(V / dac_full_scale * 65535)``;
* valve pressure output: ``P[bar] = (V - output_offset) / output_gain``;
* load cell: ``F[N] = gain * (V - offset)``;
* encoder: ``theta = theta0 + direction * (counts - zero) * 2 pi / counts_per_rev`` (``theta0``
  is ``geometry.theta0_rad``).
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path
from typing import Any, Mapping

from ..core.params import ParameterError, read_yaml
from ..core.samples import Measurement
from .protocol import CODE_MAX, Sample

__all__ = ['IoBoardConfig', 'Calibration', 'ValveCalibration', 'LoadCellCalibration',
           'EncoderCalibration', 'load_config', 'write_calibration', 'DEFAULT_CONFIG',
           'PA_PER_BAR']

PA_PER_BAR = 1e5
_NUMBER = re.compile(r'^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(\S*)\s*$')
#: Units accepted for each dimension, with their factor to the unit used inside.
_UNITS = {'V': {'V': 1.0, 'mV': 1e-3}, 'V/bar': {'V/bar': 1.0}, 'N/V': {'N/V': 1.0},
          's': {'s': 1.0, 'ms': 1e-3}, 'counts/rev': {'counts/rev': 1.0},
          'counts': {'counts': 1.0}}

#: A complete file for the emulated module (the defaults of ``pam-actuator emulate``).
DEFAULT_CONFIG = """\
# I/O board of the actuator module (driver:=ioboard); docs/ioboard.md
udp: 127.0.0.1:5555
board_watchdog: 100 ms
link_timeout: 100 ms
handshake_timeout: 2 s
crc_error_rate_max: 0.02
crc_window: 500
calibration:
  adc_full_scale: 10 V
  dac_full_scale: 10 V
  valve_a: {input_gain: 1.25 V/bar, input_offset: 0 V, output_gain: 1.25 V/bar,
            output_offset: 0 V, range: [0 V, 10 V]}
  valve_b: {input_gain: 1.25 V/bar, input_offset: 0 V, output_gain: 1.25 V/bar,
            output_offset: 0 V, range: [0 V, 10 V]}
  load_cell_a: {gain: 1000 N/V, offset: 1 V}
  load_cell_b: {gain: 1000 N/V, offset: 1 V}
  encoder: {counts_per_rev: 16384 counts/rev, direction: 1, zero: 0 counts}
"""


class _Reader:
    """Reads keys of one mapping, naming the file and the key path in every refusal."""

    def __init__(self, path: str, where: str, data: Any) -> None:
        self.path, self.where = path, where
        if not isinstance(data, Mapping):
            raise self.error('', data, 'must be a mapping')
        self.data = data

    def error(self, key: str, value: Any, allowed: str) -> ParameterError:
        name = '.'.join(p for p in (self.where, key) if p) or 'the file'
        return ParameterError(f'{self.path}: {name} = {value!r}: {allowed}')

    def only(self, keys: tuple[str, ...]) -> None:
        for k in self.data:
            if k not in keys:
                raise self.error(str(k), self.data[k], 'unknown key; allowed: '
                                 + ', '.join(keys))

    def sub(self, key: str) -> '_Reader':
        if key not in self.data:
            name = '.'.join(p for p in (self.where, key) if p)
            raise ParameterError(f'{self.path}: {name}: missing (a mapping with its keys)')
        return _Reader(self.path, f'{self.where}.{key}' if self.where else key, self.data[key])

    def quantity(self, key: str, dim: str, lo: float = -math.inf, hi: float = math.inf,
                 lo_open: bool = False, default: str | None = None,
                 value: Any = None) -> float:
        """``NUMBER UNIT`` of dimension ``dim``, in its base unit, within the bounds."""
        raw = value if value is not None else self.data.get(key, default)
        units = _UNITS[dim]
        allowed = f'must be a number with its unit ({" or ".join(units)})'
        if raw is None:
            raise self.error(key, None, f'missing; {allowed}')
        m = _NUMBER.match(str(raw)) if isinstance(raw, str) else None
        if m is None:
            raise self.error(key, raw, allowed + (', e.g. ' + f'"{raw} {dim}"'
                                                  if isinstance(raw, (int, float)) else ''))
        if m.group(2) not in units:
            raise self.error(key, raw, f'unit {m.group(2) or "(none)"!r}: {allowed}')
        v = float(m.group(1)) * units[m.group(2)]
        if not math.isfinite(v) or (v <= lo if lo_open else v < lo) or v > hi:
            raise self.error(key, raw, f'must be {">" if lo_open else ">="} {lo:g} and <= '
                             f'{hi:g} {dim}')
        return v

    def number(self, key: str, lo: float, hi: float, default: Any = None,
               integer: bool = False) -> float:
        raw = self.data.get(key, default)
        ok = (isinstance(raw, int) if integer else isinstance(raw, (int, float))) \
            and not isinstance(raw, bool)
        if not ok or not (lo <= raw <= hi):
            raise self.error(key, raw, f'must be {"an integer" if integer else "a number"} in '
                             f'[{lo:g}, {hi:g}]')
        return raw


@dataclasses.dataclass(frozen=True)
class ValveCalibration:
    """One servo valve: command input and pressure output, V per bar and V offsets; the
    input's range [lo, hi] V."""

    input_gain_v_per_bar: float
    input_offset_v: float
    output_gain_v_per_bar: float
    output_offset_v: float
    range_v: tuple[float, float]

    def volts(self, pressure_pa: float) -> float:
        """Input voltage for a pressure command (Pa), clamped to the range."""
        v = self.input_offset_v + self.input_gain_v_per_bar * pressure_pa / PA_PER_BAR
        return min(max(v, self.range_v[0]), self.range_v[1])

    def command_pa(self, volts: float) -> float:
        """The pressure a valve regulates to at an input voltage (the emulator's side), Pa."""
        return (volts - self.input_offset_v) / self.input_gain_v_per_bar * PA_PER_BAR

    def pressure_pa(self, volts: float) -> float:
        """Measured pressure from the valve's output voltage, Pa."""
        return (volts - self.output_offset_v) / self.output_gain_v_per_bar * PA_PER_BAR

    def output_v(self, pressure_pa: float) -> float:
        """The output voltage at a pressure (the emulator's side), V."""
        return self.output_offset_v + self.output_gain_v_per_bar * pressure_pa / PA_PER_BAR


@dataclasses.dataclass(frozen=True)
class LoadCellCalibration:
    """One load cell and amplifier: N per V, and the amplifier's output at 0 N (V)."""

    gain_n_per_v: float
    offset_v: float

    def force_n(self, volts: float) -> float:
        """Force from the amplifier's voltage, N."""
        return self.gain_n_per_v * (volts - self.offset_v)

    def volts(self, force_n: float) -> float:
        """The amplifier's voltage at a force (the emulator's side), V."""
        return self.offset_v + force_n / self.gain_n_per_v


@dataclasses.dataclass(frozen=True)
class EncoderCalibration:
    """Counts per revolution, direction (+1/-1), and the count at ``geometry.theta0_rad``."""

    counts_per_rev: int
    direction: int
    zero_counts: int


@dataclasses.dataclass(frozen=True)
class Calibration:
    """Volts and counts to SI, both ways (the driver one way, the emulator the other)."""

    adc_full_scale_v: float
    dac_full_scale_v: float
    valves: tuple[ValveCalibration, ValveCalibration]
    load_cells: tuple[LoadCellCalibration, LoadCellCalibration]
    encoder: EncoderCalibration

    def adc_volts(self, code: int) -> float:
        """An ADC code's voltage, V."""
        return code * self.adc_full_scale_v / CODE_MAX

    def adc_code(self, volts: float, bits: int = 16) -> int:
        """The code an ADC of ``bits`` bits reports at ``volts`` (clipped, top-aligned)."""
        step = 1 << (16 - bits)
        c = round(volts / self.adc_full_scale_v * CODE_MAX / step) * step
        return int(min(max(c, 0), CODE_MAX - step + 1))

    def dac_codes(self, pressure_a_pa: float, pressure_b_pa: float) -> tuple[int, int]:
        """DAC codes for two pressure commands (Pa)."""
        return tuple(int(min(max(round(v.volts(p) / self.dac_full_scale_v * CODE_MAX), 0),
                             CODE_MAX))
                     for v, p in zip(self.valves, (pressure_a_pa, pressure_b_pa)))

    def dac_volts(self, code: int, bits: int = 16) -> float:
        """The voltage a DAC of ``bits`` bits puts out for a code, V."""
        step = 1 << (16 - bits)
        return (code // step) * step * self.dac_full_scale_v / CODE_MAX

    def angle_rad(self, counts: int, theta0_rad: float) -> float:
        """Joint angle from encoder counts, rad."""
        e = self.encoder
        return theta0_rad + e.direction * (counts - e.zero_counts) * 2.0 * math.pi \
            / e.counts_per_rev

    def counts(self, theta_rad: float, theta0_rad: float) -> int:
        """Encoder counts at an angle (the emulator's side)."""
        e = self.encoder
        return int(round(e.zero_counts + e.direction * (theta_rad - theta0_rad)
                         * e.counts_per_rev / (2.0 * math.pi)))

    def measurement(self, sample: Sample, time_s: float, theta0_rad: float) -> Measurement:
        """A board sample in SI (time s given by the caller: the board clock unwrapped)."""
        v = [self.adc_volts(c) for c in sample.adc]
        return Measurement(time_s, self.angle_rad(sample.encoder, theta0_rad),
                           self.load_cells[0].force_n(v[2]), self.load_cells[1].force_n(v[3]),
                           self.valves[0].pressure_pa(v[0]), self.valves[1].pressure_pa(v[1]))


@dataclasses.dataclass(frozen=True)
class IoBoardConfig:
    """A validated configuration file (see the module docs).

    ``transport`` is ``'serial'`` (``port``, ``baud``) or ``'udp'`` (``host``, ``udp_port``);
    times in s.
    """

    path: str
    transport: str
    port: str
    baud: int
    host: str
    udp_port: int
    board_watchdog_s: float
    link_timeout_s: float
    handshake_timeout_s: float
    crc_error_rate_max: float
    crc_window: int
    calibration: Calibration
    raw: Mapping[str, Any]

    @property
    def address(self) -> str:
        """The port or ``HOST:PORT``, for messages."""
        return self.port if self.transport == 'serial' else f'{self.host}:{self.udp_port}'


_TOP = ('port', 'udp', 'baud', 'board_watchdog', 'link_timeout', 'handshake_timeout',
        'crc_error_rate_max', 'crc_window', 'calibration')
_VALVE = ('input_gain', 'input_offset', 'output_gain', 'output_offset', 'range')


def parse_udp(text: Any, where: str = 'udp') -> tuple[str, int]:
    """``HOST:PORT`` -> (host, port); ValueError naming ``where`` otherwise."""
    m = re.match(r'^\s*(\[[^\]]+\]|[^:\s]+):(\d{1,5})\s*$', str(text))
    if m is None or not 1 <= int(m.group(2)) <= 65535:
        raise ValueError(f'{where} = {text!r}: must be HOST:PORT with a port in 1-65535, e.g. '
                         '192.168.1.50:5555')
    return m.group(1).strip('[]'), int(m.group(2))


def _valve(r: _Reader) -> ValveCalibration:
    r.only(_VALVE)
    rng = r.data.get('range')
    if not (isinstance(rng, list) and len(rng) == 2):
        raise r.error('range', rng, 'must be [LO V, HI V], e.g. [0 V, 10 V]')
    lo, hi = (r.quantity('range', 'V', value=x) for x in rng)
    if not lo < hi:
        raise r.error('range', rng, 'the low end must be below the high end')
    return ValveCalibration(r.quantity('input_gain', 'V/bar', 0.0, lo_open=True),
                            r.quantity('input_offset', 'V'),
                            r.quantity('output_gain', 'V/bar', 0.0, lo_open=True),
                            r.quantity('output_offset', 'V'), (lo, hi))


def _load_cell(r: _Reader) -> LoadCellCalibration:
    r.only(('gain', 'offset'))
    gain = r.quantity('gain', 'N/V')
    if gain == 0.0:
        raise r.error('gain', r.data['gain'], 'must not be 0 N/V')
    return LoadCellCalibration(gain, r.quantity('offset', 'V'))


def _encoder(r: _Reader) -> EncoderCalibration:
    r.only(('counts_per_rev', 'direction', 'zero'))
    cpr = r.quantity('counts_per_rev', 'counts/rev', 1.0, 2.0 ** 31)
    direction = r.data.get('direction')
    if direction not in (1, -1) or isinstance(direction, bool):
        raise r.error('direction', direction, 'must be 1 or -1')
    zero = r.quantity('zero', 'counts', -2.0 ** 31, 2.0 ** 31 - 1)
    for key, v in (('counts_per_rev', cpr), ('zero', zero)):
        if v != int(v):
            raise r.error(key, r.data[key], 'counts must be whole')
    return EncoderCalibration(int(cpr), int(direction), int(zero))


def config_from_data(data: Any, path: str = '<config>') -> IoBoardConfig:
    """Validate a parsed configuration (see :func:`load_config`)."""
    r = _Reader(path, '', data)
    r.only(_TOP)
    if ('port' in r.data) == ('udp' in r.data):
        raise r.error('port/udp', None, 'give exactly one: port: /dev/ttyACM0 (serial) or '
                      'udp: HOST:PORT')
    host, udp_port, port = '', 0, ''
    if 'udp' in r.data:
        try:
            host, udp_port = parse_udp(r.data['udp'])
        except ValueError as e:
            raise ParameterError(f'{path}: {e}') from e
    else:
        port = r.data['port']
        if not isinstance(port, str) or not port:
            raise r.error('port', port, 'must be a serial device path, e.g. /dev/ttyACM0')
    c = r.sub('calibration')
    c.only(('adc_full_scale', 'dac_full_scale', 'valve_a', 'valve_b', 'load_cell_a',
            'load_cell_b', 'encoder'))
    cal = Calibration(
        c.quantity('adc_full_scale', 'V', 0.0, lo_open=True, default='10 V'),
        c.quantity('dac_full_scale', 'V', 0.0, lo_open=True, default='10 V'),
        (_valve(c.sub('valve_a')), _valve(c.sub('valve_b'))),
        (_load_cell(c.sub('load_cell_a')), _load_cell(c.sub('load_cell_b'))),
        _encoder(c.sub('encoder')))
    return IoBoardConfig(
        path=path, transport='udp' if 'udp' in r.data else 'serial', port=port,
        baud=int(r.number('baud', 1200, 1e8, default=1000000, integer=True)),
        host=host, udp_port=udp_port,
        board_watchdog_s=r.quantity('board_watchdog', 's', 1e-3, 65.535, default='50 ms'),
        link_timeout_s=r.quantity('link_timeout', 's', 0.0, 10.0, lo_open=True,
                                  default='50 ms'),
        handshake_timeout_s=r.quantity('handshake_timeout', 's', 0.0, 60.0, lo_open=True,
                                       default='2 s'),
        crc_error_rate_max=float(r.number('crc_error_rate_max', 0.0, 1.0, default=0.02)),
        crc_window=int(r.number('crc_window', 10, 1e6, default=500, integer=True)),
        calibration=cal, raw=data)


def load_config(path: str | Path) -> IoBoardConfig:
    """Read and validate a configuration file.

    Raises
    ------
    ParameterError
        One line: the file, the key, the value and what is allowed.
    """
    import yaml

    try:
        data = read_yaml(path, 'I/O board configuration', ParameterError)
    except yaml.YAMLError as e:                   # pragma: no cover - read_yaml wraps it
        raise ParameterError(f'{path}: not YAML ({e})') from e
    return config_from_data(data, str(path))


def write_calibration(config: IoBoardConfig, changes: Mapping[tuple[str, str], str],
                      text: str | None = None) -> str:
    """The file's text with calibration values replaced, e.g. ``{('load_cell_a', 'offset'):
    '1.0021 V'}``; validated before it is returned.

    Only the replaced values change: the comments, the order, the flow or block style and the
    line breaks stay as the user wrote them.  Each value is rewritten in place at the position
    ``ruamel.yaml`` gives for it; should the text there not be the value read (a value over
    several lines, an escape in quotes), the whole document is written by ``ruamel.yaml``'s
    round trip instead, which keeps the comments and the order but may rewrap long lines.

    Parameters
    ----------
    config : IoBoardConfig
        The validated configuration (its ``path`` is read unless ``text`` is given).
    changes : mapping
        ``(channel, key)`` under ``calibration`` to the new value, ``NUMBER UNIT``.
    text : str, optional
        The file's text (default: read from ``config.path``).

    Raises
    ------
    ParameterError
        The new values make the file invalid, or a changed value is shared with another
        through a YAML alias, or the file cannot be read again (one line, as
        :func:`load_config`).
    """
    import io

    import yaml
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    if text is None:
        try:
            text = Path(config.path).read_text(encoding='utf-8')
        except (OSError, UnicodeDecodeError) as e:
            raise ParameterError(f'{config.path}: cannot read it again to rewrite it ({e})') \
                from e
    rt = YAML()                                   # round trip: comments and layout kept
    rt.preserve_quotes = True
    try:
        doc = rt.load(text)
    except YAMLError as e:
        raise ParameterError(f'{config.path}: cannot be rewritten ({e})'.replace('\n', ' ')) \
            from e
    lines = text.splitlines(keepends=True)
    edits = []
    for (channel, key), value in changes.items():
        section = doc['calibration'][channel]
        old = section[key]
        line, col = section.lc.value(key)
        quote = getattr(old, 'style', None) or ''
        source = f'{quote}{old}{quote}'
        edits.append((line, col, source, f'{quote}{value}{quote}'))
        section[key] = type(old)(value) if quote else value
    out = _edit_in_place(lines, edits)
    expected = _copy_data(config.raw)
    for (channel, key), value in changes.items():
        expected['calibration'][channel][key] = value
    if out is None or yaml.safe_load(out) != expected:
        buf = io.StringIO()
        rt.dump(doc, buf)
        out = buf.getvalue()
        if yaml.safe_load(out) != expected:       # e.g. an alias shares a value changed
            raise ParameterError(
                f'{config.path}: cannot rewrite ' + ', '.join(
                    f'calibration.{c}.{k}' for c, k in changes) + ' alone (is a channel an '
                'alias of another?); set by hand: ' + ', '.join(
                    f'calibration.{c}.{k} = {v}' for (c, k), v in changes.items()))
    config_from_data(yaml.safe_load(out), config.path)
    return out


def _copy_data(data: Any) -> Any:
    """A deep copy of parsed YAML (mappings to dicts, sequences to lists)."""
    if isinstance(data, Mapping):
        return {k: _copy_data(v) for k, v in data.items()}
    if isinstance(data, list):
        return [_copy_data(v) for v in data]
    return data


def _edit_in_place(lines: list[str], edits) -> str | None:
    """``lines`` with each ``(line, col, old, new)`` replaced; None if ``old`` is not there."""
    lines = list(lines)
    # right to left on a line, so that an edit does not move the next one's column
    for line, col, old, new in sorted(edits, key=lambda e: (e[0], -e[1])):
        if line >= len(lines) or lines[line][col:col + len(old)] != old:
            return None
        lines[line] = lines[line][:col] + new + lines[line][col + len(old):]
    return ''.join(lines)
