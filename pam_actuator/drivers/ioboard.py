# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""``driver:=ioboard``: the actuator module's I/O board over a serial port or UDP.

One driver, two transports (:class:`SerialTransport` with pyserial, :class:`UdpTransport`
with a socket), chosen by the ``driver_config`` file (``port:`` or ``udp:``; see
:mod:`.calibration`).  At construction it opens the transport, does the handshake of
``docs/ioboard_protocol.md`` (protocol version, the board's rate must be
``controller.rate_hz``, the board watchdog) and starts a reader thread that decodes the
board's samples as they come.

* ``read()`` returns the newest sample in SI (calibrated).  It raises
  :class:`~.base.LinkFault` (a sensor fault for the supervisor) when no sample has come for
  ``link_timeout``, when more than ``crc_error_rate_max`` of the last ``crc_window`` frames
  were bad, or once when the board reports its watchdog tripped.
* ``write()`` sends one Command frame (DAC codes from the calibration); ``safe_write()`` the
  same, and opens the dump valve at 0 Pa on both; neither waits for the link (a full buffer
  loses the frame: the board keeps its last command until its watchdog vents).
* ``streaming``: the board's samples clock the loop; :attr:`samples` counts them (the
  hardware interface ticks when it grows).
"""

from __future__ import annotations

import errno
import math
import os
import select
import socket
import threading
import time
from collections import deque
from ..core.params import ParameterError, Settings
from ..core.samples import Measurement
from . import protocol as P
from .base import LinkFault
from .calibration import IoBoardConfig, load_config

__all__ = ['IoBoardDriver', 'SerialTransport', 'UdpTransport', 'make_driver', 'open_transport']

#: Hello is sent again this often until the board answers, s.
HELLO_RETRY_S = 0.2
#: The reader thread's longest wait for bytes, s (how soon it notices close()).
_POLL_S = 0.02


class SerialTransport:
    """A serial port (USB CDC or UART) through pyserial; sends never wait."""

    def __init__(self, port: str, baud: int) -> None:
        import serial

        try:
            self.port = serial.Serial(port, baud, timeout=_POLL_S, write_timeout=0)
        except (serial.SerialException, OSError, ValueError) as e:
            raise ParameterError(f'port = {port!r}: cannot open the serial port ({e})') from e
        self._fd = self.port.fileno()
        os.set_blocking(self._fd, False)
        self._cut = False                # the last frame went out in part only

    def recv(self) -> bytes:
        """Bytes that came, waiting at most the poll time."""
        r, _, _ = select.select([self._fd], [], [], _POLL_S)
        if not r:
            return b''
        try:
            return os.read(self._fd, 4096)
        except (BlockingIOError, InterruptedError):
            return b''

    def send(self, data: bytes) -> None:
        """Write without waiting (the port is non-blocking); a full buffer raises
        BlockingIOError.  A frame that went out in part only is lost: the next one starts with
        a delimiter, so that the board drops the part and decodes the next frame."""
        if self._cut:
            data = b'\x00' + data
        n = os.write(self._fd, data)
        self._cut = n < len(data)
        if self._cut:
            raise BlockingIOError(errno.EAGAIN, f'send buffer full: {n} of {len(data)} bytes '
                                  'of a frame written')

    def close(self) -> None:
        self.port.close()


class UdpTransport:
    """One UDP socket to the board's ``host:port``; one frame per datagram; sends never
    wait."""

    def __init__(self, host: str, port: int) -> None:
        try:
            infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
            family, _, _, _, addr = infos[0]
            self.sock = socket.socket(family, socket.SOCK_DGRAM)
            self.sock.connect(addr)
        except OSError as e:
            raise ParameterError(f'udp = {host}:{port}: cannot reach the board ({e})') from e
        self.sock.setblocking(False)

    def recv(self) -> bytes:
        r, _, _ = select.select([self.sock], [], [], _POLL_S)
        if not r:
            return b''
        try:
            return self.sock.recv(2048)
        except (BlockingIOError, InterruptedError, ConnectionRefusedError):
            return b''                  # nobody listens yet (ICMP port unreachable)

    def send(self, data: bytes) -> None:
        try:
            self.sock.send(data)
        except ConnectionRefusedError:
            pass                        # the last datagram found nobody; the link timeout tells

    def close(self) -> None:
        self.sock.close()


def open_transport(config: IoBoardConfig):
    """The transport the configuration names."""
    if config.transport == 'serial':
        return SerialTransport(config.port, config.baud)
    return UdpTransport(config.host, config.udp_port)


class IoBoardDriver:
    """The I/O board driver (see the module docs).

    Parameters
    ----------
    settings : Settings
        ``controller.rate_hz`` (the board must stream at it) and ``geometry.theta0_rad``.
    config : IoBoardConfig
        Transport, link limits, calibration.
    transport : optional
        An open transport (default: the one the configuration names).
    any_rate : bool
        Accept the board's own rate (``calibrate``, which runs no control loop).

    Raises
    ------
    ParameterError
        The transport cannot be opened, the board does not answer the handshake within
        ``handshake_timeout``, or answers with another version, rate or watchdog.
    """

    simulated = False
    streaming = True

    def __init__(self, settings: Settings, config: IoBoardConfig, transport=None,
                 any_rate: bool = False) -> None:
        self._any_rate = any_rate
        self.config = config
        self.cal = config.calibration
        self.theta0 = settings['geometry.theta0_rad']
        self.rate_hz = settings['controller.rate_hz']
        self.reader = P.FrameReader()
        self.sequence = P.SequenceCheck()
        self.ack: P.HelloAck | None = None
        self.latency_us: deque = deque(maxlen=200_000)
        self._lock = threading.Lock()
        self._latest: tuple[P.Sample, float, float] | None = None   # sample, time s, rx wall
        self._window: deque = deque(maxlen=config.crc_window)
        self._window_bad = 0
        self._time_us = 0
        self._last_us: int | None = None
        self._watchdog_new = False
        self._rearm = False
        self._seq = 0
        self._acked = threading.Event()
        self._acked_wall = math.inf
        self._first = threading.Event()
        self._stop = threading.Event()
        self.samples = 0
        self.send_errors = 0
        self.transport = transport if transport is not None else open_transport(config)
        self._thread = threading.Thread(target=self._run, name='ioboard-reader', daemon=True)
        self._thread.start()
        try:
            self._handshake()
        except BaseException:
            self.close()
            raise

    # -- the handshake and the reader thread ----------------------------------------------
    def _handshake(self) -> None:
        c = self.config
        watchdog_ms = int(round(c.board_watchdog_s * 1e3))
        hello = b'\x00' + P.encode(P.Hello(P.PROTOCOL_VERSION, watchdog_ms))
        deadline = time.monotonic() + c.handshake_timeout_s
        while not self._acked.is_set():
            left = deadline - time.monotonic()
            if left <= 0:
                raise ParameterError(
                    f'{c.path}: no handshake from the I/O board on {c.address} within '
                    f'{c.handshake_timeout_s:g} s (is it connected, powered, at protocol '
                    f'version {P.PROTOCOL_VERSION}?)')
            try:
                self.transport.send(hello)
            except OSError:
                pass
            self._acked.wait(min(HELLO_RETRY_S, left))
        a = self.ack
        problems = []
        if a.version != P.PROTOCOL_VERSION:
            problems.append(f'protocol version {a.version}, this driver speaks '
                            f'{P.PROTOCOL_VERSION}')
        if a.rate_hz != self.rate_hz and not self._any_rate:
            problems.append(f'it samples at {a.rate_hz} Hz, controller.rate_hz is '
                            f'{self.rate_hz:g} Hz (set it to the board\'s rate)')
        if a.watchdog_ms != watchdog_ms:
            problems.append(f'its watchdog is {a.watchdog_ms} ms, board_watchdog asks '
                            f'{watchdog_ms} ms')
        if a.channels < 4:
            problems.append(f'{a.channels} ADC channels, 4 needed')
        if problems:
            raise ParameterError(f'{c.path}: I/O board 0x{a.board_id:08x} on {c.address} '
                                 'refused: ' + '; '.join(problems))

    def _run(self) -> None:
        """The reader thread: bytes -> frames -> the newest sample, counters."""
        reader = self.reader
        while not self._stop.is_set():
            try:
                data = self.transport.recv()
            except (OSError, ValueError, TypeError):
                if self._stop.is_set():
                    return
                time.sleep(_POLL_S)           # the port went away: the link timeout tells
                continue
            if not data:
                continue
            now = time.monotonic()
            good, bad = reader.frames, reader.bad
            frames = reader.feed(data)
            self._count(reader.frames - good, reader.bad - bad)
            for frame in frames:
                if isinstance(frame, P.Sample):
                    self._on_sample(frame, now)
                elif isinstance(frame, P.HelloAck):
                    self.ack = frame
                    self._acked_wall = now
                    self._acked.set()

    def _count(self, good: int, bad: int) -> None:
        w = self._window
        for outcome in (0,) * good + (1,) * bad:
            if len(w) == w.maxlen:
                self._window_bad -= w[0]
            w.append(outcome)
            self._window_bad += outcome

    def _on_sample(self, s: P.Sample, now: float) -> bool:
        if not self._acked.is_set() or not self.sequence.accept(s.seq):
            return False
        if self._last_us is not None:
            self._time_us += (s.time_us - self._last_us) & 0xFFFFFFFF
        self._last_us = s.time_us
        watchdog = bool(s.status & P.STATUS_WATCHDOG)
        with self._lock:
            old = self._latest
            if watchdog and not (old is not None and old[0].status & P.STATUS_WATCHDOG):
                self._watchdog_new = True
            if not watchdog:
                self._rearm = False
            self._latest = (s, self._time_us * 1e-6, now)
            self.samples += 1
        self._first.set()
        return True

    # -- the Driver protocol ----------------------------------------------------------------
    @property
    def crc_error_rate(self) -> float:
        """Bad frames per frame over the last ``crc_window`` frames (0 before any)."""
        n = len(self._window)
        return self._window_bad / n if n else 0.0

    def read(self) -> Measurement:
        """The newest sample in SI; :class:`LinkFault` on a quiet link, a CRC error rate
        above the bound, or (once) a tripped board watchdog.  Before the board's first
        sample it waits for it, at most until ``link_timeout`` after the handshake."""
        c = self.config
        if self._latest is None:
            self._first.wait(max(self._acked_wall + c.link_timeout_s - time.monotonic(), 0.0))
        now = time.monotonic()
        with self._lock:
            latest = self._latest
            watchdog, self._watchdog_new = self._watchdog_new, False
            if watchdog:
                self._rearm = True
        since = self._acked_wall if latest is None else latest[2]
        if now - since > c.link_timeout_s:
            age = (f'no sample in the {(now - since) * 1e3:.0f} ms since the handshake'
                   if latest is None else f'no sample for {(now - since) * 1e3:.0f} ms')
            raise LinkFault(f'I/O board link quiet on {c.address}: {age} (link_timeout '
                            f'{c.link_timeout_s * 1e3:g} ms)')
        if watchdog:
            raise LinkFault('I/O board watchdog tripped: no command for '
                            f'{c.board_watchdog_s * 1e3:g} ms, the board vented (dump valve '
                            'open)')
        n = len(self._window)
        if n == self._window.maxlen and self.crc_error_rate > c.crc_error_rate_max:
            raise LinkFault(f'I/O board link on {c.address}: {self._window_bad} of the last {n} '
                            f'frames bad ({self.crc_error_rate:.1%}), above crc_error_rate_max '
                            f'{c.crc_error_rate_max:g}')
        s, t, _ = latest
        return self.cal.measurement(s, t, self.theta0)

    def latest_sample(self) -> tuple[P.Sample, float] | None:
        """The newest raw sample and its board time (s), or None before the first."""
        latest = self._latest
        return None if latest is None else (latest[0], latest[1])

    def _send(self, pressure_a_pa: float, pressure_b_pa: float, flags: int) -> None:
        if not (math.isfinite(pressure_a_pa) and math.isfinite(pressure_b_pa)):
            raise ValueError(f'non-finite valve command ({pressure_a_pa!r}, {pressure_b_pa!r})')
        self._seq = (self._seq + 1) & 0xFFFFFFFF
        if self._rearm:
            flags |= P.FLAG_REARM
        frame = P.encode(P.Command(self._seq, self.cal.dac_codes(pressure_a_pa, pressure_b_pa),
                                   flags))
        latest = self._latest
        self.transport.send(frame)
        if latest is not None:
            self.latency_us.append((time.monotonic() - latest[2]) * 1e6)

    def write(self, pressure_a_pa: float, pressure_b_pa: float) -> None:
        """One Command frame; raises if the link refuses it (the node's driver fault)."""
        try:
            self._send(pressure_a_pa, pressure_b_pa, 0)
        except BlockingIOError:
            self.send_errors += 1          # the buffer is full: this frame is lost, not late

    def safe_write(self, pressure_a_pa: float, pressure_b_pa: float) -> None:
        """As :meth:`write`, the dump valve opened at 0 Pa on both; never raises or waits."""
        try:
            dump = P.FLAG_DUMP if pressure_a_pa <= 0.0 and pressure_b_pa <= 0.0 else 0
            self._send(pressure_a_pa if math.isfinite(pressure_a_pa) else 0.0,
                       pressure_b_pa if math.isfinite(pressure_b_pa) else 0.0, dump)
        except Exception:
            self.send_errors += 1

    def close(self) -> None:
        """Stop the reader thread and close the transport."""
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(1.0)
        try:
            self.transport.close()
        except Exception:
            pass

    def diagnostics(self) -> dict[str, object]:
        """Link counters for the hardware interface's diagnostics."""
        latest = self._latest
        status = latest[0].status if latest is not None else 0
        return {'ioboard_samples': self.samples,
                'ioboard_dropped': self.sequence.dropped,
                'ioboard_duplicated': self.sequence.duplicated,
                'ioboard_reordered': self.sequence.reordered,
                **{f'ioboard_bad_{k}': v for k, v in self.reader.errors.items()},
                'ioboard_crc_error_rate': self.crc_error_rate,
                'ioboard_send_errors': self.send_errors,
                'ioboard_status': ' '.join(n for bit, n in (
                    (P.STATUS_WATCHDOG, 'watchdog'), (P.STATUS_SUPPLY_LOW, 'supply_low'),
                    (P.STATUS_OVERRUN, 'overrun'), (P.STATUS_DUMP_OPEN, 'dump_open'))
                    if status & bit) or 'ok'}


def make_driver(settings: Settings, config_path: str) -> IoBoardDriver:
    """The entry point: ``driver:=ioboard``, ``driver_config:=FILE``."""
    if not config_path:
        raise ParameterError('driver = \'ioboard\' needs driver_config: the path of its YAML '
                             'file (port or udp, and the calibration; docs/ioboard.md)')
    return IoBoardDriver(settings, load_config(config_path))
