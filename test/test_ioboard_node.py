# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""``hardware_interface`` with ``driver:=ioboard`` in the test process, on ``pam-actuator
emulate`` (a process of its own: the board, with the twin behind it, in real time).

The node runs in a private rclpy Context, spun by the test, which answers each of the board's
samples as the force controllers would (one pressure command per muscle, stamped with the
sample), so that the node can be enabled and drive the muscles without the rest of the suite.
A calibration file with a wrong unit or a missing channel is refused at configure and the
node stays up, unconfigured; a corrupted-frame rate above ``crc_error_rate_max`` while enabled
is a sensor fault and the node ramps into the safe state, which the board's own samples then
show.  No test asserts a time.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest

from helpers import Emulator

pytest.importorskip('rclpy')

from rclpy.lifecycle import TransitionCallbackReturn  # noqa: E402

pytestmark = pytest.mark.ros

RATE_HZ = 500.0
COMMAND_PA = (3.0e5, 2.5e5)
CLI = [sys.executable, '-m', 'pam_actuator.cli']


def make_node(ctx, config: Path):
    from pam_actuator.nodes.hardware_interface import HardwareInterface

    return HardwareInterface(context=ctx, cli_args=[
        '--ros-args', '-r', '__ns:=/ioboard_node', '-p', 'driver:=ioboard',
        '-p', f'driver_config:={config}', '-p', 'autostart:=false',
        '-p', f'controller.rate_hz:={RATE_HZ}', '-p', 'command_timeout_s:=0.25'])


def spin(node, executor, seconds: float, until=lambda: False) -> None:
    """Spin the node for ``seconds`` (or until ``until()``), answering each new sample."""
    from sensor_msgs.msg import FluidPressure

    end = time.monotonic() + seconds
    answered = None
    while time.monotonic() < end and not until():
        executor.spin_once(timeout_sec=0.001)
        sample = node.supervisor.sample
        if sample is None or sample.stamp_ns == answered:
            continue
        answered = sample.stamp_ns
        for subscription, p in zip(node.sub_cmd, COMMAND_PA):
            msg = FluidPressure()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(sample.stamp_ns, 10 ** 9)
            msg.fluid_pressure = p
            subscription.callback(msg)


@pytest.fixture
def executor(ros_context):
    from rclpy.executors import SingleThreadedExecutor

    ex = SingleThreadedExecutor(context=ros_context)
    yield ex
    ex.shutdown()


#: A wrong unit, a missing channel: what is changed in the emulator's file, and the refusal.
BAD_FILES = [
    (('load_cell_a: {gain: 1000 N/V, offset: 1 V}', 'load_cell_a: {gain: 1000 N/bar, '
      'offset: 1 V}'), "calibration.load_cell_a.gain = '1000 N/bar': unit 'N/bar'"),
    (('  load_cell_b: {gain: 1000 N/V, offset: 1 V}\n', ''),
     'calibration.load_cell_b: missing'),
]


def test_a_bad_calibration_is_refused_at_configure_and_the_node_stays_up(
        tmp_path, ros_context, executor):
    emu = Emulator(tmp_path, '--serial', rate_hz=RATE_HZ, board_watchdog_ms=1000)
    try:
        good = emu.config.read_text()
        path = tmp_path / 'bad.yaml'
        path.write_text(good)
        node = make_node(ros_context, path)
        executor.add_node(node)
        try:
            for change, message in BAD_FILES:
                assert change[0] in good
                path.write_text(good.replace(*change))
                assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
                assert node.lifecycle_state() == 'unconfigured' and not node.driver_open
                error = node._configure_error
                assert message in error and str(path) in error and '\n' not in error, error
                spin(node, executor, 0.2)                   # up, silent, nothing written
                assert len(node.written) == 0
            # the file put right, the same node configures on the board
            path.write_text(good)
            assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
            spin(node, executor, 10.0, until=lambda: node.driver.samples > 50)
            assert node.driver.samples > 50 and node.lifecycle_state() == 'inactive'
        finally:
            executor.remove_node(node)
            node.destroy_node()
    finally:
        emu.close()
    assert 'handshake: watchdog 1000 ms' in emu.log.read_text()


#: --fault options, and how the fault is named: clean for 2 s after the handshake, then a
#: quarter of the samples corrupted and a tenth dropped, reordered or late (far above
#: crc_error_rate_max 0.02 over crc_window 500), or no sample at all, or a board that no
#: longer reads the node's commands (its watchdog vents; the node's send buffer fills)
LINK_FAULTS = {
    'bad frames': (['after=2', 'corrupt=0.25', 'drop=0.1', 'reorder=0.1', 'delay=5', 'late=0.1'],
                   'link on /dev/', 'above crc_error_rate_max 0.02'),
    'quiet': (['stop=2'], 'link quiet on /dev/', 'link_timeout 400 ms'),
    'deaf': (['deaf=2'], 'watchdog tripped', 'no command for 1000 ms, the board vented'),
}


@pytest.mark.parametrize('kind', LINK_FAULTS)
def test_a_failing_link_puts_an_enabled_node_in_its_safe_state(
        tmp_path, ros_context, executor, kind):
    from pam_actuator.drivers import protocol as P

    faults, start_text, reason = LINK_FAULTS[kind]
    emu = Emulator(tmp_path, '--serial', *(a for f in faults for a in ('--fault', f)),
                   rate_hz=RATE_HZ, board_watchdog_ms=1000)
    try:
        node = make_node(ros_context, emu.config)
        executor.add_node(node)
        try:
            assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
            assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS
            sup, driver = node.supervisor, node.driver
            spin(node, executor, 10.0, until=lambda: sup.answered())
            ok, why = node._enable(type('Request', (), {'data': True})())
            assert ok, why
            spin(node, executor, 20.0, until=lambda: sup.state != 'enabled')
            assert sup.state == 'fault', sup.state
            assert sup.fault_reason.startswith(f'sensor fault: I/O board {start_text}'), \
                sup.fault_reason
            assert reason in sup.fault_reason, sup.fault_reason
            enabled = [r for r in node.written if r[3] == 'enabled']
            assert enabled and enabled[-1][1:3] == pytest.approx(COMMAND_PA)
            start = len(node.written)
            # the safe ramp (safe_ramp_s 0.2 s, on the node clock) to 0 Pa, written on, samples
            # or not (how many writes a loaded machine lets through is not the point here)
            spin(node, executor, 1.5)
            if kind == 'deaf':
                # the pty's buffer fills (about 1500 commands): the writes are lost, counted,
                # and the loop goes on ticking on the samples
                spin(node, executor, 20.0, until=lambda: driver.send_errors > 0)
                n, errors = driver.samples, driver.send_errors
                spin(node, executor, 0.5)
                assert errors > 0 and driver.send_errors > errors and driver.samples > n
            safe = list(node.written)[start:]
            assert len(safe) > 10 and all(r[3] == 'fault' for r in safe)
            pa = [r[1] for r in safe]
            assert all(b <= a for a, b in zip(pa, pa[1:])) and pa[-1] == 0.0
            d = driver.diagnostics()
            if kind == 'quiet':
                # the board got the ramp's commands: its watchdog did not trip
                assert 'board watchdog' not in emu.log.read_text(), emu.log.read_text()
            else:
                # the board's own readings: vented, by the node's commands or by its watchdog
                sample, _ = driver.latest_sample()
                cal = driver.cal
                measured = [v.pressure_pa(cal.adc_volts(code))
                            for v, code in zip(cal.valves, sample.adc[:2])]
                assert max(measured) < 0.2e5, measured
                assert bool(sample.status & P.STATUS_WATCHDOG) == (kind == 'deaf')
            if kind == 'bad frames':
                assert d['ioboard_bad_crc'] + d['ioboard_bad_cobs'] + d['ioboard_bad_length'] > 0
                assert d['ioboard_dropped'] > 0 and d['ioboard_reordered'] > 0
            if kind == 'deaf':
                assert d['ioboard_send_errors'] == driver.send_errors
                assert 'board watchdog: no command for 1000 ms: vented' in emu.log.read_text()
            assert node._callback_faults == 0
        finally:
            executor.remove_node(node)
            node.destroy_node()
    finally:
        emu.close()
