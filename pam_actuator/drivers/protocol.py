# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""The I/O board's wire protocol, version 1 (``docs/ioboard_protocol.md``): frames and codec.

A frame on the wire is ``COBS(payload + CRC-16)`` and a zero byte: the payload is a one-byte type
and little-endian fields, the CRC is CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no
reflection; ``crc``'s ``Crc16.IBM_3740``) of the payload, little-endian, and COBS (``cobs``)
leaves the zero byte free as the delimiter.  :func:`encode` and :func:`decode` turn the frame
types below into bytes and back; :class:`FrameReader` splits a byte stream into frames and
:class:`SequenceCheck` finds dropped, duplicated and reordered ones.  No I/O, no ROS.

======  ==========  ==============  ==========================================================
type    name        direction       fields
======  ==========  ==============  ==========================================================
0x01    Hello       host -> board   protocol version, board watchdog (ms)
0x02    HelloAck    board -> host   protocol version, board id, ADC channels, sample rate
                                    (Hz), accepted watchdog (ms), ADC and DAC bits
0x10    Sample      board -> host   sequence, board time (us), encoder counts, 4 ADC codes,
                                    sequence of the last command applied, status bits
0x20    Command     host -> board   sequence, 2 DAC codes, flags (dump valve, re-arm)
======  ==========  ==============  ==========================================================
"""

from __future__ import annotations

import struct
from collections import deque
from typing import NamedTuple, Union

from cobs import cobs
from crc import Calculator, Crc16

__all__ = ['PROTOCOL_VERSION', 'Hello', 'HelloAck', 'Sample', 'Command', 'Frame', 'encode',
           'decode', 'crc16', 'FrameError', 'FrameReader', 'SequenceCheck', 'CODE_MAX',
           'STATUS_WATCHDOG', 'STATUS_SUPPLY_LOW', 'STATUS_OVERRUN', 'STATUS_DUMP_OPEN',
           'FLAG_DUMP', 'FLAG_REARM', 'FRAME_MAX']

#: The version this module speaks; a board answering another one is refused.
PROTOCOL_VERSION = 1
#: Every ADC and DAC code is 16 bits on the wire, 0 .. CODE_MAX over the full-scale voltage.
CODE_MAX = 0xFFFF
#: Longest encoded frame, delimiter included (a longer run of bytes is garbage).
FRAME_MAX = 64

#: Sample status bits.
STATUS_WATCHDOG = 0x01      # the board's watchdog tripped: vented, latched until re-armed
STATUS_SUPPLY_LOW = 0x02    # the valves' supply voltage is low
STATUS_OVERRUN = 0x04       # the board missed a sample period
STATUS_DUMP_OPEN = 0x08     # the dump valve is open (commanded, or by the watchdog)
#: Command flag bits.
FLAG_DUMP = 0x01            # open the dump valve (vent both muscles)
FLAG_REARM = 0x02           # clear a tripped board watchdog

_CRC = Calculator(Crc16.IBM_3740, optimized=True)


class Hello(NamedTuple):
    """Host -> board: start (or restart) a session; the board answers :class:`HelloAck`,
    clears its watchdog and streams samples from then on."""

    version: int
    watchdog_ms: int


class HelloAck(NamedTuple):
    """Board -> host: what the board is (ADC channels, sample rate Hz, the watchdog in force
    ms, the converters' real resolutions in bits)."""

    version: int
    board_id: int
    channels: int
    rate_hz: int
    watchdog_ms: int
    adc_bits: int
    dac_bits: int


class Sample(NamedTuple):
    """Board -> host, one per board period: ``seq`` counts from 0 at the handshake, ``time_us``
    the board's clock (wraps at 2**32), ``encoder`` the quadrature count, ``adc`` the four
    channel codes (pressure a, pressure b, load cell a, load cell b), ``command_seq`` the last
    command applied, ``status`` the STATUS_* bits."""

    seq: int
    time_us: int
    encoder: int
    adc: tuple[int, int, int, int]
    command_seq: int
    status: int


class Command(NamedTuple):
    """Host -> board: the two DAC codes (valve a, valve b) and FLAG_* bits."""

    seq: int
    dac: tuple[int, int]
    flags: int


Frame = Union[Hello, HelloAck, Sample, Command]

# type byte and the struct of the fields after it
_LAYOUT = {Hello: (0x01, struct.Struct('<BH')),
           HelloAck: (0x02, struct.Struct('<BIBHHBB')),
           Sample: (0x10, struct.Struct('<IIi4HIB')),
           Command: (0x20, struct.Struct('<I2HB'))}
_BY_TYPE = {t: (cls, s) for cls, (t, s) in _LAYOUT.items()}


class FrameError(ValueError):
    """Bytes that are no valid frame: bad COBS, CRC mismatch, unknown type, wrong length."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        #: ``cobs``, ``crc``, ``type`` or ``length``
        self.kind = kind


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (check value of b'123456789': 0x29B1)."""
    return _CRC.checksum(data)


def _flat(frame: Frame) -> tuple:
    if isinstance(frame, Sample):
        return (frame.seq, frame.time_us, frame.encoder, *frame.adc, frame.command_seq,
                frame.status)
    if isinstance(frame, Command):
        return (frame.seq, *frame.dac, frame.flags)
    return tuple(frame)


def payload(frame: Frame) -> bytes:
    """The type byte and the packed fields (no CRC, no COBS); raises ``struct.error`` for a
    field out of its range."""
    t, s = _LAYOUT[type(frame)]
    return bytes((t,)) + s.pack(*_flat(frame))


def encode(frame: Frame) -> bytes:
    """The frame as it goes on the wire, the 0x00 delimiter included."""
    body = payload(frame)
    return cobs.encode(body + crc16(body).to_bytes(2, 'little')) + b'\x00'


def decode(data: bytes) -> Frame:
    """One frame from its COBS bytes (with or without the trailing 0x00).

    Raises
    ------
    FrameError
        Bad COBS, CRC mismatch, unknown type or wrong length (``kind`` says which).
    """
    if data.endswith(b'\x00'):
        data = data[:-1]
    try:
        raw = cobs.decode(data)
    except cobs.DecodeError as e:
        raise FrameError('cobs', f'bad COBS encoding ({e})') from e
    if len(raw) < 3:
        raise FrameError('length', f'{len(raw)} bytes: a frame has at least 3')
    body, crc = raw[:-2], int.from_bytes(raw[-2:], 'little')
    if crc16(body) != crc:
        raise FrameError('crc', f'CRC 0x{crc:04x} where the payload gives '
                                f'0x{crc16(body):04x}')
    kind = _BY_TYPE.get(body[0])
    if kind is None:
        raise FrameError('type', f'unknown frame type 0x{body[0]:02x}')
    cls, s = kind
    if len(body) - 1 != s.size:
        raise FrameError('length', f'{cls.__name__} of {len(body) - 1} bytes: must be '
                                   f'{s.size}')
    v = s.unpack(body[1:])
    if cls is Sample:
        return Sample(v[0], v[1], v[2], tuple(v[3:7]), v[7], v[8])
    if cls is Command:
        return Command(v[0], (v[1], v[2]), v[3])
    return cls(*v)


class FrameReader:
    """Splits a byte stream at the 0x00 delimiters and decodes each frame.

    ``feed(data)`` returns the frames complete so far; a bad one is counted in
    :attr:`errors` by kind (``cobs``, ``crc``, ``type``, ``length``, ``overlong``) and
    skipped, so one corrupted frame costs that frame only.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self._overlong = False
        self.errors: dict[str, int] = dict.fromkeys(
            ('cobs', 'crc', 'type', 'length', 'overlong'), 0)
        self.frames = 0

    def feed(self, data: bytes) -> list[Frame]:
        """The frames completed by ``data``."""
        self._buf += data
        out: list[Frame] = []
        while True:
            end = self._buf.find(0)
            if end < 0:
                if len(self._buf) > FRAME_MAX:
                    # garbage: dropped up to the next delimiter, counted once there
                    self._overlong = True
                    self._buf.clear()
                return out
            chunk = bytes(self._buf[:end])
            del self._buf[:end + 1]
            if self._overlong or len(chunk) > FRAME_MAX:
                self._overlong = False
                self.errors['overlong'] += 1
                continue
            if not chunk:
                continue                    # back-to-back delimiters: a resync, not an error
            try:
                out.append(decode(chunk))
                self.frames += 1
            except FrameError as e:
                self.errors[e.kind] += 1

    @property
    def bad(self) -> int:
        """Frames refused so far, all kinds."""
        return sum(self.errors.values())


class SequenceCheck:
    """Classifies 32-bit sequence numbers as they arrive: in order, after a gap, a duplicate,
    or late (older than the newest).

    ``accept(seq)`` is True for a frame to use (the next one, or after a gap) and False for an
    older one, which is to be dropped: frames are never used out of order.  The counters:

    * ``dropped``: numbers skipped by a gap that have not come since;
    * ``reordered``: numbers that came after a newer one (late, or swapped on the way); one
      that a gap had counted as dropped is taken off ``dropped`` if it comes within
      :attr:`window` numbers of the newest;
    * ``duplicated``: numbers that came again (within :attr:`window` of the newest).
    """

    #: How far back (in sequence numbers) a missing number is remembered.
    window = 1024

    def __init__(self) -> None:
        self.last: int | None = None
        self.dropped = self.duplicated = self.reordered = 0
        self._span = 0                                # numbers from the first to the newest
        self._missing: set[int] = set()
        self._order: deque[int] = deque()         # the missing numbers, oldest first

    def accept(self, seq: int) -> bool:
        """Count ``seq``; True if it is newer than every one before."""
        if self.last is None:
            self.last, self._span = seq, 0
            return True
        ahead = (seq - self.last) & 0xFFFFFFFF        # modulo 2**32: a wrap is in order
        if ahead == 0:
            self.duplicated += 1
            return False
        if ahead >= 0x80000000:
            behind = 0x100000000 - ahead
            if seq in self._missing:
                self._missing.discard(seq)
                self.dropped -= 1
                self.reordered += 1
            elif behind <= min(self._span, self.window - 1):
                self.duplicated += 1                   # it came already
            else:
                self.reordered += 1                    # before the first, or too late to tell
            return False
        self.dropped += ahead - 1
        for k in range(max(1, ahead - self.window), ahead):
            missing = (self.last + k) & 0xFFFFFFFF
            self._missing.add(missing)
            self._order.append(missing)
        self.last = seq
        self._span = min(self._span + ahead, self.window)
        while self._order and (seq - self._order[0]) & 0xFFFFFFFF >= self.window:
            self._missing.discard(self._order.popleft())
        return True
