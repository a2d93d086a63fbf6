# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""driver:=ioboard against the emulated board, over a pseudo-terminal and UDP on loopback:
scaling, every link fault as a LinkFault, the board watchdog, calibration files refused.

The emulator runs in a thread of the test process; the link timeouts are generous (the machine
is shared) except where the timeout itself is under test.  No test asserts a time.
"""

from __future__ import annotations

import math
import threading
import time

import pytest

from pam_actuator.core.params import ParameterError, Settings, load_yaml_text
from pam_actuator.core.samples import Measurement
from pam_actuator.drivers import protocol as P
from pam_actuator.drivers.base import LinkFault, load_driver
from pam_actuator.drivers.calibration import DEFAULT_CONFIG, config_from_data
from pam_actuator.drivers.emulator import (BoardFirmware, Emulator, LinkFaults, PtyLink, UdpLink,
                                           parse_faults)
from pam_actuator.drivers.ioboard import IoBoardDriver
from pam_actuator.supervisor.supervisor import FAULT, Supervisor, SupervisorConfig

RATE_HZ = 500.0


def settings() -> Settings:
    return Settings({'controller.rate_hz': RATE_HZ})


class Board:
    """An emulator thread on a link, and the configuration that reaches it."""

    def __init__(self, kind: str, faults: LinkFaults = LinkFaults(), **config) -> None:
        data = load_yaml_text(DEFAULT_CONFIG)
        # a stall of this process's threads on a loaded machine is neither a quiet link nor a
        # lost command unless the test asks for short limits
        data.update({'link_timeout': '2 s', 'board_watchdog': '2 s', **config})
        self.link = PtyLink() if kind == 'pty' else UdpLink('127.0.0.1', 0)
        del data['udp']
        data['port' if kind == 'pty' else 'udp'] = self.link.path
        self.data = data
        self.config = config_from_data(data)
        self.log: list[str] = []
        self.emulator = Emulator(settings(), self.config.calibration, self.link, faults,
                                 log=self.log.append)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self.emulator.run, args=(self._stop.is_set,),
                                       daemon=True)
        self.thread.start()

    def close(self) -> None:
        self._stop.set()
        self.thread.join(5.0)
        self.link.close()


@pytest.fixture(params=['pty', 'udp'])
def kind(request):
    return request.param


def run(driver: IoBoardDriver, n: int, pressure_pa: float = 3e5,
        until=None) -> list[Measurement | LinkFault]:
    """``n`` periods of write-then-read, as the hardware interface ticks; faults collected."""
    out = []
    for _ in range(n):
        time.sleep(1.0 / RATE_HZ)
        driver.write(pressure_pa, pressure_pa)
        try:
            out.append(driver.read())
        except LinkFault as e:
            out.append(e)
            if until is not None and until(e):
                break
    return out


def wait(predicate, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


def test_driver_reads_the_twin_through_the_board_in_si(kind):
    board = Board(kind)
    try:
        driver = IoBoardDriver(settings(), board.config)
        try:
            assert driver.ack == P.HelloAck(1, driver.ack.board_id, 4, 500, 2000, 12, 12)
            out = run(driver, 400)
            assert all(isinstance(m, Measurement) for m in out[-100:]), out[-1]
            m = out[-1]
            # 3 bar commanded to both valves: the twin's pressures, through the DAC, the
            # valve, the ADC (12 bits over 10 V = 0.195 mbar per count at 1.25 V/bar)
            assert m.pressure_a_pa == pytest.approx(3e5, abs=0.05e5)
            assert m.pressure_b_pa == pytest.approx(3e5, abs=0.05e5)
            assert 0.0 < m.force_a_n < 8000.0 and 0.0 < m.force_b_n < 8000.0
            assert math.isfinite(m.theta_rad)
            assert driver.sequence.dropped == 0 and driver.reader.bad == 0
            # every write after the first sample is timed (the first may come before it)
            assert driver.samples > 300 and len(driver.latency_us) in (399, 400)
            assert driver.diagnostics()['ioboard_status'] == 'ok'
            # commands are applied in order: the board echoes the newest it applied
            assert driver._latest[0].command_seq > 300
        finally:
            driver.safe_write(0.0, 0.0)
            assert wait(lambda: board.emulator.board.dump)
            driver.close()
    finally:
        board.close()


def test_a_quiet_link_is_a_link_fault_within_the_timeout(kind):
    board = Board(kind, parse_faults(['stop=0.3']), link_timeout='100 ms')
    try:
        driver = IoBoardDriver(settings(), board.config)
        try:
            out = run(driver, 3000, until=lambda e: True)
            fault = out[-1]
            assert isinstance(fault, LinkFault), 'no fault after the stream stopped'
            assert 'link quiet' in str(fault) and 'link_timeout 100 ms' in str(fault)
            assert any('stream stopped' in line for line in board.log)
        finally:
            driver.close()
    finally:
        board.close()


def test_corrupted_and_dropped_frames_are_counted_then_a_fault_above_the_rate():
    board = Board('pty', parse_faults(['corrupt=0.2', 'drop=0.1', 'duplicate=0.1']),
                  crc_window=100, crc_error_rate_max=0.05)
    try:
        driver = IoBoardDriver(settings(), board.config)
        try:
            out = run(driver, 3000, until=lambda e: 'frames bad' in str(e))
            fault = out[-1]
            assert isinstance(fault, LinkFault) and 'above crc_error_rate_max 0.05' in str(fault)
            d = driver.diagnostics()
            assert d['ioboard_bad_crc'] + d['ioboard_bad_cobs'] + d['ioboard_bad_length'] > 0
            assert d['ioboard_dropped'] > 0 and d['ioboard_duplicated'] > 0
            # every good sample before it came through scaled; no crash, nothing non-finite
            assert all(all(math.isfinite(x) for x in m) for m in out[:-1])
        finally:
            driver.close()
    finally:
        board.close()


def test_below_the_rate_corruption_is_only_counted():
    board = Board('udp', parse_faults(['corrupt=0.01']), crc_window=100,
                  crc_error_rate_max=0.5)
    try:
        driver = IoBoardDriver(settings(), board.config)
        try:
            out = run(driver, 600)
            assert all(isinstance(m, Measurement) for m in out[-500:])
            assert driver.reader.bad > 0
        finally:
            driver.close()
    finally:
        board.close()


def test_reordered_and_late_frames_are_counted_and_never_used_out_of_order(kind):
    # a tenth of the frames swapped with the next one, a tenth 7 ms (3.5 periods) late
    board = Board(kind, parse_faults(['reorder=0.1', 'delay=7', 'late=0.1']))
    try:
        driver = IoBoardDriver(settings(), board.config)
        try:
            used, times = [], []
            for m in run(driver, 1000):
                assert isinstance(m, Measurement), m        # never a fault: nothing is bad
                used.append(driver.latest_sample()[0].seq)
                times.append(m.time_s)
            assert used == sorted(used) and times == sorted(times)
            seq = driver.sequence
            # about 0.19 of the samples reordered; the late ones are not counted as dropped
            assert 0.05 * driver.samples < seq.reordered < 0.4 * driver.samples, vars(seq)
            assert seq.dropped < seq.reordered / 4 and seq.duplicated == 0, vars(seq)
            assert driver.reader.bad == 0
            d = driver.diagnostics()
            assert (d['ioboard_reordered'], d['ioboard_dropped']) == (seq.reordered,
                                                                      seq.dropped)
        finally:
            driver.close()
    finally:
        board.close()


def test_a_full_send_buffer_loses_frames_without_blocking_and_the_loop_goes_on():
    """The board stops reading (its receive path hung): the pty's buffer fills, writes and
    safe writes fail at once and are counted, the samples are still read, and the board's
    watchdog, which no longer gets a command, vents and is reported."""
    board = Board('pty', parse_faults(['deaf=0.3']), board_watchdog='100 ms')
    try:
        driver = IoBoardDriver(settings(), board.config)
        try:
            run(driver, 50)
            assert wait(lambda: any('reading stopped' in line for line in board.log))
            assert driver.send_errors == 0
            sent = 0
            while driver.send_errors < 100:                  # a blocking write hangs here
                driver.write(3e5, 3e5) if sent % 2 else driver.safe_write(0.0, 0.0)
                sent += 1
                assert sent < 100_000, 'the buffer never filled'
            assert driver.diagnostics()['ioboard_send_errors'] == driver.send_errors
            out = run(driver, 300, until=lambda e: 'watchdog tripped' in str(e))
            assert isinstance(out[-1], LinkFault), out[-1]
            assert any('no command for 100 ms: vented' in line for line in board.log)
            # the samples still come: the reads go on past the fault
            n = driver.samples
            out = run(driver, 50)
            assert driver.samples > n and isinstance(out[-1], Measurement)
            assert driver.latest_sample()[0].status & P.STATUS_WATCHDOG
        finally:
            driver.close()
    finally:
        board.close()


def test_a_frame_written_in_part_costs_that_frame_only():
    """A non-blocking port that takes part of a frame: the next frame starts with a
    delimiter, so that every frame reported sent is decoded by the board."""
    import os
    import tty

    from pam_actuator.drivers.ioboard import SerialTransport

    master, slave = os.openpty()
    tty.setraw(slave)
    transport = SerialTransport(os.ttyname(slave), 1000000)
    try:
        sent, refused = [], 0
        for k in range(1, 100_000):
            frame = P.Command(k, (k & 0xFFFF, 7), 0)
            try:
                transport.send(P.encode(frame))
                sent.append(frame)
            except BlockingIOError:
                refused += 1
                if refused == 3:
                    break
        # the board reads all; then the host sends again
        os.set_blocking(master, False)
        reader = P.FrameReader()
        got = []
        while True:
            try:
                data = os.read(master, 65536)
            except BlockingIOError:
                break
            got += reader.feed(data)
        frame = P.Command(10 ** 6, (1, 2), 0)
        transport.send(P.encode(frame))
        sent.append(frame)
        got += reader.feed(os.read(master, 65536))
        assert got == sent and refused == 3
        assert reader.bad <= 1                  # the part of a frame, if one was cut
    finally:
        transport.close()
        os.close(master)
        os.close(slave)


def test_board_watchdog_vents_when_commands_stop_and_is_reported_once_then_rearmed():
    board = Board('pty', board_watchdog='50 ms')
    try:
        driver = IoBoardDriver(settings(), board.config)
        try:
            run(driver, 50)
            assert not board.emulator.board.dump
            time.sleep(0.3)                              # the host stops commanding
            assert board.emulator.board.tripped and board.emulator.board.dump
            assert any('no command for 50 ms: vented' in line for line in board.log)
            with pytest.raises(LinkFault, match='watchdog tripped'):
                driver.read()
            # reported once; the next writes re-arm the board (the supervisor, in fault,
            # writes its safe command)
            out = run(driver, 100, pressure_pa=0.0)
            assert all(isinstance(m, Measurement) for m in out[-50:])
            assert not board.emulator.board.tripped
        finally:
            driver.close()
    finally:
        board.close()


def test_link_fault_is_a_latched_sensor_fault_of_the_supervisor():
    sup = Supervisor(SupervisorConfig.from_values({'controller.rate_hz': RATE_HZ}))
    assert sup.sensor_fault('I/O board link quiet') == (0.0, 0.0)
    assert sup.state == FAULT and sup.fault_reason == 'sensor fault: I/O board link quiet'
    sup.sensor_fault('again')
    assert sup.fault_reason == 'sensor fault: I/O board link quiet'
    assert sup.status().counts['sensor'] == 2


def test_handshake_refusals_name_the_problem(tmp_path):
    board = Board('udp')
    try:
        with pytest.raises(ParameterError, match='samples at 500 Hz, controller.rate_hz is '
                           '1000 Hz'):
            IoBoardDriver(Settings({'controller.rate_hz': 1000.0}), board.config)
    finally:
        board.close()
    data = dict(board.data, udp='127.0.0.1:9', handshake_timeout='0.3 s')
    with pytest.raises(ParameterError, match='no handshake from the I/O board on '
                       '127.0.0.1:9 within 0.3 s'):
        IoBoardDriver(settings(), config_from_data(data))


@pytest.mark.parametrize('change, message', [
    (('calibration', 'load_cell_a', 'gain', '1000 N/bar'),
     "calibration.load_cell_a.gain = '1000 N/bar': unit 'N/bar'"),
    (('calibration', 'valve_b', None, None), 'calibration.valve_b: missing'),
    (('calibration', 'valve_a', 'input_gain', 1.25),
     'calibration.valve_a.input_gain = 1.25: must be a number with its unit'),
    (('calibration', 'encoder', 'direction', 2), 'encoder.direction = 2: must be 1 or -1'),
    (('calibration', 'valve_a', 'range', ['10 V', '0 V']), 'low end must be below'),
    ((None, None, 'bogus', 1), "bogus = 1: unknown key"),
    ((None, None, 'port', '/dev/ttyACM0'), 'give exactly one'),
])
def test_bad_calibration_file_refused_at_configure_in_one_line(tmp_path, change, message):
    import yaml

    data = load_yaml_text(DEFAULT_CONFIG)
    section, channel, key, value = change
    target = data if section is None else data[section]
    if key is None:
        del target[channel]
    else:
        (target if channel is None else target[channel])[key] = value
    path = tmp_path / 'board.yaml'
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ParameterError, match='ioboard') as e:
        load_driver('ioboard', settings(), str(path))
    assert message in str(e.value) and '\n' not in str(e.value)
    assert str(path) in str(e.value)


def test_firmware_applies_newer_commands_only():
    fw = BoardFirmware(500)
    assert fw.on_frame(P.Hello(1, 20), 0.0)[0].watchdog_ms == 20
    fw.on_frame(P.Command(5, (100, 200), 0), 0.001)
    fw.on_frame(P.Command(4, (1, 2), 0), 0.002)         # reordered: ignored
    fw.on_frame(P.Command(5, (3, 4), 0), 0.002)         # duplicate: ignored
    assert fw.dac == (100, 200) and fw.command_seq == 5 and not fw.dump
    assert not fw.check_watchdog(0.015)
    assert fw.check_watchdog(0.03) and fw.dump and fw.dac == (0, 0)
    fw.on_frame(P.Command(6, (7, 8), 0), 0.031)          # tripped: stays vented
    assert fw.dac == (0, 0) and fw.sample(0, 0, (0, 0, 0, 0)).status & P.STATUS_WATCHDOG
    fw.on_frame(P.Command(7, (7, 8), P.FLAG_REARM), 0.032)
    assert fw.dac == (7, 8) and not fw.tripped
    assert fw.on_frame(P.Hello(2, 20), 0.04) == []       # another version: not answered


def test_firmware_watchdog_is_armed_by_the_first_command():
    fw = BoardFirmware(500)
    fw.on_frame(P.Hello(1, 20), 0.0)
    assert not fw.check_watchdog(5.0) and fw.dump     # vented already: nothing to trip
    fw.on_frame(P.Command(1, (9, 9), 0), 5.0)
    assert not fw.dump and not fw.check_watchdog(5.02)
    assert fw.check_watchdog(5.021) and fw.dump
