# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""The I/O board in software, with the twin behind it (``pam-actuator emulate``).

:class:`BoardFirmware` is the board's side of the protocol (``docs/ioboard_protocol.md``) as
plain state, what the C reference in ``c/ioboard/`` does too: the handshake, the sample
counter, the commands (newer sequence numbers only), the dump valve and the watchdog.
:class:`Emulator` runs it in real time: each board period it applies the DAC codes in force
to the twin (through the calibration, at the DAC's resolution), steps the twin one period,
converts its sensors to ADC codes and encoder counts (at the ADC's resolution) and sends the
sample, over a pseudo-terminal (:class:`PtyLink`) or a UDP socket (:class:`UdpLink`).
:class:`LinkFaults` drops, corrupts, duplicates, reorders or delays frames at set rates, stops
the stream, or trips the watchdog, so that every failure path of the driver can be tried.
"""

from __future__ import annotations

import dataclasses
import os
import random
import select
import socket
import time
from collections import deque
from typing import Callable

from ..core.params import ParameterError
from ..sim.faults import FaultyTwin
from . import protocol as P
from .calibration import Calibration

__all__ = ['BoardFirmware', 'Emulator', 'LinkFaults', 'PtyLink', 'UdpLink', 'parse_faults',
           'FAULT_KINDS']


class BoardFirmware:
    """The board's protocol state, without hardware or clock of its own (times are given).

    Parameters
    ----------
    rate_hz : int
        Sample rate, Hz (reported in the HelloAck).
    board_id : int
    adc_bits, dac_bits : int
        The converters' resolutions, 1-16 bits.
    """

    def __init__(self, rate_hz: int, board_id: int = 0x50414D31, adc_bits: int = 12,
                 dac_bits: int = 12) -> None:
        self.rate_hz, self.board_id = int(rate_hz), board_id
        self.adc_bits, self.dac_bits = adc_bits, dac_bits
        self.session = False
        self.watchdog_s = 0.05
        self.dac = (0, 0)
        self.dump = True
        self.tripped = False
        self.command_seq = 0
        self._applied_any = False
        self._last_command_s = 0.0
        self._seq = 0
        self.overrun = False

    def on_frame(self, frame: P.Frame, now_s: float) -> list[P.Frame]:
        """A frame from the host; returns the frames to answer with."""
        if isinstance(frame, P.Hello):
            if frame.version != P.PROTOCOL_VERSION:
                return []                          # another protocol: not answered
            self.session = True
            self.watchdog_s = max(frame.watchdog_ms, 1) * 1e-3
            self.dac, self.dump, self.tripped = (0, 0), True, False
            self.command_seq, self._applied_any, self._seq = 0, False, 0
            self._last_command_s = now_s
            return [P.HelloAck(P.PROTOCOL_VERSION, self.board_id, 4, self.rate_hz,
                               max(frame.watchdog_ms, 1), self.adc_bits, self.dac_bits)]
        if isinstance(frame, P.Command) and self.session:
            ahead = (frame.seq - self.command_seq) & 0xFFFFFFFF
            if self._applied_any and (ahead == 0 or ahead >= 0x80000000):
                return []                          # a duplicate or older: ignored
            self._applied_any = True
            self.command_seq = frame.seq
            self._last_command_s = now_s
            if frame.flags & P.FLAG_REARM:
                self.tripped = False
            if not self.tripped:
                self.dump = bool(frame.flags & P.FLAG_DUMP)
                self.dac = (0, 0) if self.dump else frame.dac
        return []

    def check_watchdog(self, now_s: float) -> bool:
        """Trip if no command came for the watchdog time since the last one; True at the
        trip.  Armed by the first command: before it the board is vented anyway."""
        if self.session and self._applied_any and not self.tripped \
                and now_s - self._last_command_s > self.watchdog_s:
            self.trip()
            return True
        return False

    def trip(self) -> None:
        """Vent: DACs 0, dump open, latched until REARM or Hello."""
        self.tripped, self.dump, self.dac = True, True, (0, 0)

    def sample(self, time_us: int, encoder: int, adc: tuple[int, int, int, int],
               supply_low: bool = False) -> P.Sample:
        """The next sample frame (numbered from 0 at the handshake)."""
        status = ((P.STATUS_WATCHDOG if self.tripped else 0)
                  | (P.STATUS_SUPPLY_LOW if supply_low else 0)
                  | (P.STATUS_OVERRUN if self.overrun else 0)
                  | (P.STATUS_DUMP_OPEN if self.dump else 0))
        self.overrun = False
        s = P.Sample(self._seq, time_us & 0xFFFFFFFF, encoder, adc, self.command_seq, status)
        self._seq = (self._seq + 1) & 0xFFFFFFFF
        return s


#: ``--fault`` kinds: probabilities per frame, a delay in ms, times in s after the handshake.
FAULT_KINDS = {'drop': 'probability that a sample frame is not sent',
               'corrupt': 'probability that one byte of a sample frame is flipped',
               'duplicate': 'probability that a sample frame is sent twice',
               'reorder': 'probability that a sample frame is held back and sent after the '
                          'next one',
               'delay': 'sample frames sent this many ms late',
               'late': 'with delay: probability that a sample frame is delayed (default 1: '
                       'every one)',
               'after': 'the frame faults above begin this many s after the handshake '
                        '(default 0)',
               'stop': 'stop streaming this many s after the handshake',
               'deaf': 'stop reading the host\'s frames this many s after the handshake (the '
                       'host\'s send buffer fills; the board watchdog vents)',
               'watchdog': 'trip the board watchdog this many s after the handshake'}
_PROBABILITIES = ('drop', 'corrupt', 'duplicate', 'reorder', 'late')


@dataclasses.dataclass(frozen=True)
class LinkFaults:
    """What the emulated board does wrong (see :data:`FAULT_KINDS`); 0 / None: nothing.

    Probabilities are per sample frame, drawn independently; ``delay`` in ms; ``after``,
    ``stop``, ``deaf`` and ``watchdog`` in s after the handshake.
    """

    drop: float = 0.0
    corrupt: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    delay: float = 0.0
    late: float = 1.0
    after: float = 0.0
    stop: float | None = None
    deaf: float | None = None
    watchdog: float | None = None


def parse_faults(texts: list[str]) -> LinkFaults:
    """``KIND=VALUE`` options to :class:`LinkFaults`; ParameterError with one line on a bad
    one."""
    values: dict[str, float] = {}
    for text in texts:
        kind, _, value = text.partition('=')
        kind = kind.strip()
        if kind not in FAULT_KINDS:
            raise ParameterError(f'--fault {text!r}: unknown kind; allowed: '
                                 + ', '.join(f'{k}=VALUE ({v})' for k, v in FAULT_KINDS.items()))
        try:
            v = float(value)
        except ValueError:
            v = float('nan')
        hi = 1.0 if kind in _PROBABILITIES else 1e6
        if not 0.0 <= v <= hi:
            raise ParameterError(f'--fault {text!r}: {kind} must be a number in [0, {hi:g}] '
                                 f'({FAULT_KINDS[kind]})')
        values[kind] = v
    if 'late' in values and not values.get('delay'):
        raise ParameterError(f'--fault late={values["late"]:g}: needs delay=MS (how late), '
                             'e.g. --fault delay=5 --fault late=0.1')
    return LinkFaults(**values)


class PtyLink:
    """The board's end of a pseudo-terminal; :attr:`path` is the host's end (a tty)."""

    def __init__(self) -> None:
        import tty

        self.master, slave = os.openpty()
        tty.setraw(slave)
        self.path = os.ttyname(slave)
        # the slave stays open here so that the pty survives a host that closes and reopens
        self._slave = slave
        os.set_blocking(self.master, False)

    def fileno(self) -> int:
        return self.master

    def recv(self) -> bytes:
        try:
            return os.read(self.master, 4096)
        except (BlockingIOError, InterruptedError):
            return b''
        except OSError:
            return b''

    def send(self, data: bytes) -> None:
        try:
            os.write(self.master, data)
        except (BlockingIOError, OSError):
            pass                                   # nobody reads: the frame is lost

    def close(self) -> None:
        for fd in (self.master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass


class UdpLink:
    """A UDP socket bound to ``host:port``; samples go to the host that sent the last Hello."""

    def __init__(self, host: str, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET6 if ':' in host else socket.AF_INET,
                                  socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.peer = None
        self.path = f'{host}:{self.sock.getsockname()[1]}'
        self._from = None

    def fileno(self) -> int:
        return self.sock.fileno()

    def recv(self) -> bytes:
        try:
            data, self._from = self.sock.recvfrom(2048)
            return data
        except (BlockingIOError, InterruptedError, OSError):
            return b''

    def hello_from_last(self) -> None:
        """The sender of the last datagram said Hello: stream to it."""
        self.peer = self._from

    def send(self, data: bytes) -> None:
        if self.peer is not None:
            try:
                self.sock.sendto(data, self.peer)
            except OSError:
                pass

    def close(self) -> None:
        self.sock.close()


class Emulator:
    """The board and the twin behind it, in real time (see the module docs).

    Parameters
    ----------
    settings : Settings
        The twin's (``twin.*``, ``geometry.*``, ``faults.*``) and the board's rate
        (``controller.rate_hz``, which is also the twin's step).
    calibration : Calibration
        Volts and counts of the emulated sensors and valves.
    link : PtyLink or UdpLink
    faults : LinkFaults
    log : callable
        Gets one line per event (handshake, watchdog trip, stream stopped).
    seed : int
        Of the link faults' random draws.
    """

    def __init__(self, settings, calibration: Calibration, link, faults: LinkFaults = LinkFaults(),
                 log: Callable[[str], None] = print, seed: int = 1, adc_bits: int = 12,
                 dac_bits: int = 12) -> None:
        rate = settings['controller.rate_hz']
        if rate != int(rate) or not 1 <= rate <= 65535:
            raise ParameterError(f'controller.rate_hz = {rate!r}: the board\'s rate must be a '
                                 'whole number of Hz in [1, 65535]')
        self.dt_s = 1.0 / rate
        self.twin = FaultyTwin.from_settings(settings)
        self.theta0 = settings['geometry.theta0_rad']
        self.cal = calibration
        self.link = link
        self.faults = faults
        self.log = log
        self.board = BoardFirmware(int(rate), adc_bits=adc_bits, dac_bits=dac_bits)
        self.reader = P.FrameReader()
        self._rng = random.Random(seed)
        self._pending: deque = deque()
        self._held: bytes | None = None          # a frame held back by the reorder fault
        self._handshake_s: float | None = None
        self._stopped = False
        self._was_deaf = False
        self.sent = self.commands = self.trips = 0
        #: Per Command received: the time since the newest Sample was sent, us (board sample
        #: to command frame, both transfers included).
        self.latencies_us: deque = deque(maxlen=1_000_000)
        self._last_sent = None
        self._t0 = time.monotonic()

    def _clock(self) -> float:
        return time.monotonic() - self._t0

    def run(self, stop: Callable[[], bool] = lambda: False) -> None:
        """Run until ``stop()`` is true (checked every period)."""
        self._t0 = time.monotonic()
        k = 0
        while not stop():
            due = k * self.dt_s
            while True:
                now = self._clock()
                wait = min(due, self._next_pending()) - now
                if wait <= 0:
                    if now >= due:
                        break
                    self._flush_pending(now)
                    continue
                r, _, _ = select.select([] if self._deaf(now) else [self.link], [], [], wait)
                if r:
                    self._receive(self._clock())
            now = self._clock()
            self._receive(now)
            if now - due > self.dt_s:                # a period missed: say so, and catch up
                self.board.overrun = True
                k = int(now / self.dt_s)
            self.period(now)
            self._flush_pending(self._clock())
            k += 1

    def _next_pending(self) -> float:
        return self._pending[0][0] if self._pending else float('inf')

    def _flush_pending(self, now: float) -> None:
        while self._pending and self._pending[0][0] <= now:
            self.link.send(self._pending.popleft()[1])
            self._last_sent = now

    def _deaf(self, now: float) -> bool:
        f = self.faults
        if f.deaf is None or self._handshake_s is None or now - self._handshake_s < f.deaf:
            return False
        if not self._was_deaf:
            self._was_deaf = True
            self.log(f'reading stopped by --fault deaf={f.deaf:g}')
        return True

    def _receive(self, now: float) -> None:
        if self._deaf(now):
            return
        data = self.link.recv()
        while data:
            for frame in self.reader.feed(data):
                if isinstance(frame, P.Hello) and isinstance(self.link, UdpLink):
                    self.link.hello_from_last()
                for answer in self.board.on_frame(frame, now):
                    self.link.send(b'\x00' + P.encode(answer))
                    self._handshake_s = now
                    self._stopped = False
                    self.log(f'handshake: watchdog {self.board.watchdog_s * 1e3:g} ms, '
                             f'{self.board.rate_hz} Hz')
                if isinstance(frame, P.Command):
                    self.commands += 1
                    if self._last_sent is not None:
                        self.latencies_us.append((now - self._last_sent) * 1e6)
            data = self.link.recv()

    def period(self, now: float) -> None:
        """One board period: the DACs to the twin, one twin step, the sample out."""
        b, cal, f = self.board, self.cal, self.faults
        since = None if self._handshake_s is None else now - self._handshake_s
        if since is not None and f.watchdog is not None and since >= f.watchdog \
                and not b.tripped and self.trips == 0:
            b.trip()
            self.trips += 1
            self.log(f'board watchdog tripped by --fault watchdog={f.watchdog:g}: vented')
        if b.check_watchdog(now):
            self.trips += 1
            self.log(f'board watchdog: no command for {b.watchdog_s * 1e3:g} ms: vented '
                     '(dump valve open, DACs at 0)')
        if b.dump:
            pa = pb = 0.0
        else:
            pa, pb = (max(v.command_pa(cal.dac_volts(c, b.dac_bits)), 0.0)
                      for v, c in zip(cal.valves, b.dac))
        self.twin.step(pa, pb)
        if since is None or not b.session:
            return
        if f.stop is not None and since >= f.stop:
            if not self._stopped:
                self._stopped = True
                self.log(f'stream stopped by --fault stop={f.stop:g}')
            return
        m = self.twin.read()
        adc = (cal.adc_code(cal.valves[0].output_v(m.pressure_a_pa), b.adc_bits),
               cal.adc_code(cal.valves[1].output_v(m.pressure_b_pa), b.adc_bits),
               cal.adc_code(cal.load_cells[0].volts(m.force_a_n), b.adc_bits),
               cal.adc_code(cal.load_cells[1].volts(m.force_b_n), b.adc_bits))
        enc = cal.counts(m.theta_rad, self.theta0)
        enc = max(min(enc, 2 ** 31 - 1), -2 ** 31)
        frame = P.encode(b.sample(int(now * 1e6), enc, adc))
        if since < f.after:
            self._emit(frame, now, delayed=False)
            return
        rng = self._rng
        if f.drop and rng.random() < f.drop:
            return
        if f.corrupt and rng.random() < f.corrupt:
            wire = bytearray(frame)
            i = rng.randrange(len(wire) - 1)
            wire[i] ^= rng.randrange(1, 256)
            if wire[i] == 0:
                wire[i] = 0x55
            frame = bytes(wire)
        copies = 2 if f.duplicate and rng.random() < f.duplicate else 1
        if f.reorder and self._held is None and rng.random() < f.reorder:
            self._held = frame                  # it goes out after the next one
            copies -= 1
        delayed = bool(f.delay) and (f.late >= 1.0 or rng.random() < f.late)
        for _ in range(copies):
            self._emit(frame, now, delayed)
            if self._held is not None and self._held is not frame:
                self._emit(self._held, now, delayed)
                self._held = None

    def _emit(self, frame: bytes, now: float, delayed: bool) -> None:
        """A sample frame on the link now, or ``faults.delay`` late (in the order due)."""
        if delayed:
            due = now + self.faults.delay * 1e-3
            k = len(self._pending)
            while k and self._pending[k - 1][0] > due:
                k -= 1
            self._pending.insert(k, (due, frame))
        else:
            self.link.send(frame)
            self._last_sent = self._clock()
        self.sent += 1
