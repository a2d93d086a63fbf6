# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""The C reference of the board side (c/ioboard/) compiled with the system C compiler: it and
the Python codec agree frame for frame on the golden stream (test/data/ioboard_golden.txt), and
the C board's protocol state serves the Python driver over a pseudo-terminal."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pam_actuator.drivers import protocol as P

REPO = Path(__file__).resolve().parents[1]
C_DIR = REPO / 'c' / 'ioboard'
GOLDEN = REPO / 'test' / 'data' / 'ioboard_golden.txt'
sys.path.insert(0, str(GOLDEN.parent))
from make_ioboard_golden import describe  # noqa: E402


def compiler() -> str:
    """gcc or cc; installed with apt-get where it is missing and can be (root, Debian)."""
    found = shutil.which('gcc') or shutil.which('cc')
    if found is None and shutil.which('apt-get') and hasattr(__import__('os'), 'geteuid') \
            and __import__('os').geteuid() == 0:
        subprocess.run(['apt-get', 'install', '-y', '-q', 'gcc'], capture_output=True,
                       timeout=600)
        found = shutil.which('gcc') or shutil.which('cc')
    if found is None:
        pytest.skip('no C compiler (gcc or cc) on PATH and none could be installed with '
                    'apt-get: the C reference cannot be built here')
    return found


@pytest.fixture(scope='module')
def build(tmp_path_factory):
    """Compile a program of c/ioboard with the codec, strictly (C99, every warning an error)."""
    cc = compiler()
    out = tmp_path_factory.mktemp('c')

    def make(main: str) -> Path:
        exe = out / Path(main).stem
        done = subprocess.run([cc, '-std=c99', '-Wall', '-Wextra', '-pedantic', '-Werror',
                               '-D_XOPEN_SOURCE=600', '-O2', str(C_DIR / main),
                               str(C_DIR / 'ioboard_protocol.c'), '-o', str(exe)],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        return exe
    return make


def golden() -> list[tuple[str, bytes]]:
    out = []
    for line in GOLDEN.read_text().splitlines():
        if line.startswith('#') or '|' not in line:
            continue
        fields, wire = line.split('|')
        out.append((fields.strip(), bytes.fromhex(wire.strip())))
    return out


def python_report() -> list[str]:
    """What conformance.c prints, from the Python codec."""
    out, stream = [], b''
    for n, (fields, wire) in enumerate(golden(), 1):
        if not fields.startswith('bad '):
            out.append(f'L{n} encode {P.encode(parse(fields)).hex()}')
        try:
            out.append(f'L{n} decode {describe(P.decode(wire))}')
        except P.FrameError as e:
            out.append(f'L{n} decode error {e.kind}')
        stream += wire
    # the stream reader, byte by byte as a UART delivers it
    reader = P.FrameReader()
    for byte in stream:
        before = dict(reader.errors)
        for frame in reader.feed(bytes([byte])):
            out.append(f'S decode {describe(frame)}')
        out += [f'S decode error {k}' for k, v in reader.errors.items() if v > before[k]]
    return out


def parse(fields: str) -> P.Frame:
    kind, *v = fields.split()
    v = [int(x) for x in v]
    return {'hello': lambda: P.Hello(*v), 'ack': lambda: P.HelloAck(*v),
            'sample': lambda: P.Sample(v[0], v[1], v[2], tuple(v[3:7]), v[7], v[8]),
            'command': lambda: P.Command(v[0], (v[1], v[2]), v[3])}[kind]()


def test_python_codec_reproduces_the_golden_file():
    lines = golden()
    assert len(lines) > 50 and sum(f.startswith('bad ') for f, _ in lines) == 4
    for fields, wire in lines:
        if fields.startswith('bad '):
            with pytest.raises(P.FrameError) as e:
                P.decode(wire)
            assert e.value.kind == fields.split()[1]
        else:
            assert P.encode(parse(fields)) == wire, fields
            assert describe(P.decode(wire)) == fields


def test_c_reference_agrees_with_python_frame_for_frame(build):
    exe = build('conformance.c')
    done = subprocess.run([str(exe)], stdin=GOLDEN.open(), capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    c_lines = done.stdout.splitlines()
    py_lines = python_report()
    assert len(c_lines) == len(py_lines) > 100
    for c, py in zip(c_lines, py_lines):
        assert c == py
    # and the C encodes exactly the recorded bytes
    encoded = [line.split()[2] for line in c_lines if ' encode ' in line]
    assert encoded == [w.hex() for f, w in golden() if not f.startswith('bad ')]


def test_c_board_serves_the_python_driver_over_a_pty(build):
    """The C board's protocol state behind a pty (a loopback of the DACs into the pressure
    ADCs): the Python driver's handshake, its commands read back through the board, and the
    board watchdog venting when the commands stop."""
    from pam_actuator.core.params import Settings, load_yaml_text
    from pam_actuator.drivers.base import LinkFault
    from pam_actuator.drivers.calibration import DEFAULT_CONFIG, config_from_data
    from pam_actuator.drivers.ioboard import IoBoardDriver

    exe = build('pty_board.c')
    proc = subprocess.Popen([str(exe), '30', '500'], stdout=subprocess.PIPE, text=True)
    try:
        port = proc.stdout.readline().strip()
        data = load_yaml_text(DEFAULT_CONFIG)
        del data['udp']
        data.update(port=port, link_timeout='1 s')
        driver = IoBoardDriver(Settings({'controller.rate_hz': 500.0}), config_from_data(data))
        try:
            assert driver.ack == P.HelloAck(1, 0x43524546, 4, 500, 100, 16, 16)
            for _ in range(200):
                time.sleep(0.002)
                driver.write(3.2e5, 1.1e5)
                m = driver.read()
            # the DAC codes come back through the loopback, scaled by the same calibration
            assert m.pressure_a_pa == pytest.approx(3.2e5, abs=20.0)
            assert m.pressure_b_pa == pytest.approx(1.1e5, abs=20.0)
            assert m.force_a_n == pytest.approx(0.0, abs=0.2)
            # every frame decodes; the board drops a frame rather than block when the pty is
            # full (pty_board.c), which a stall of this process on a loaded machine causes:
            # counted, and rare
            assert driver.reader.bad == 0 and driver.sequence.duplicated == 0
            assert driver.sequence.dropped <= 0.05 * driver.samples, vars(driver.sequence)
            sample, _ = driver.latest_sample()
            assert sample.command_seq > 150 and not sample.status & P.STATUS_DUMP_OPEN
            time.sleep(0.5)                               # the host stops: the board vents
            with pytest.raises(LinkFault, match='watchdog tripped'):
                driver.read()
            assert driver.latest_sample()[0].status & P.STATUS_DUMP_OPEN
        finally:
            driver.close()
    finally:
        proc.terminate()
        out = proc.communicate(timeout=10)[0]
    assert 'watchdog tripped: vented' in out
