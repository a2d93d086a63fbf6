# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Two hosts: the commander in one network namespace, two joints in another, a veth between.

One robot file.  The joints' host (namespace b): ``bringup --robot FILE --no-interface``, two
joints (the twin, real time, 500 Hz, each one composition) with the file's
``setpoint_watchdog_s``.  The commander's host (namespace a): the robot interface and the
commander (``crosshost_commander.py``), which sends the setpoints on ``/exo/joint_commands``,
enables, stops and resets the robot across the link.  Every valve write is logged by the twin
with its monotonic time (``faults.twin_write_log``), the clock that both namespaces share, so
that what the valves got is read from the joints' host, when it happened, even while the link
is cut.  Times are printed, never asserted.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from helpers import PAM
from pam_actuator.tools.netns import NetnsPair, available
from pam_actuator.tools.suite import find_executable, start_child, stop_children

REASON = available()
pytestmark = [pytest.mark.process,
              pytest.mark.skipif(REASON is not None, reason=str(REASON))]

JOINTS = {'knee': (5.0, 60.0), 'hip': (-4.0, 50.0)}        # torque N m, stiffness N m/rad
WATCHDOG_S = 0.5
RATE_HZ = 500.0
COMMANDER = Path(__file__).with_name('crosshost_commander.py')


class Commander:
    """The commander process in namespace a: one command a line, one JSON answer a line."""

    def __init__(self, net: NetnsPair, env: dict) -> None:
        joints = [f'{name}=/{name}' for name in JOINTS]
        self.proc = net.run('a', [sys.executable, str(COMMANDER), '/exo', *joints], env=env,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        self.states: list[dict] = []

    def read(self, key: str, timeout_s: float = 60.0) -> dict:
        """The next answer that has ``key`` (state changes are kept on the way)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            line = self.proc.stdout.readline()
            assert line, f'the commander ended (exit {self.proc.poll()})'
            msg = json.loads(line)
            if 'state' in msg and 'joint' in msg:
                self.states.append(msg)
            if key in msg:
                return msg
        raise AssertionError(f'no {key!r} from the commander in {timeout_s} s')

    def ok(self, line: str) -> dict:
        """A service call through the robot interface that must succeed."""
        answer = self.ask(line)
        assert answer['answer'] and answer['answer'][0], answer
        return answer

    def ask(self, line: str, timeout_s: float = 60.0) -> dict:
        self.proc.stdin.write(line + '\n')
        self.proc.stdin.flush()
        return self.read('ok', timeout_s)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.stdin.close()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def writes(log: Path) -> np.ndarray:
    """The valve writes: rows (twin time s, P_a Pa, P_b Pa, monotonic s)."""
    rows = [line.split(',') for line in log.read_text().splitlines() if line]
    return np.array([[float(x) for x in r] for r in rows if len(r) == 4])


def vented_from(w: np.ndarray, after_s: float, until_s: float) -> float:
    """Monotonic time of the write from which every write in (``after_s``, ``until_s``) is
    zero (the safe state: vent without a ramp)."""
    window = w[(w[:, 3] > after_s) & (w[:, 3] < until_s)]
    busy = np.flatnonzero(window[:, 1:3].max(axis=1) > 0.0)
    start = busy[-1] + 1 if busy.size else 0
    assert start < len(window), f'not vented in ({after_s}, {until_s})'
    return window[start, 3]


def robot_file(tmp_path: Path, logs: dict[str, Path]) -> Path:
    """Two composed twin joints, the watchdog on, vented without a ramp, writes logged."""
    joints = ''.join(
        f'  - name: {name}\n    composed: true\n    setpoint_watchdog_s: {WATCHDOG_S}\n'
        f'    set: {{twin.seed: {k + 1}, safe_ramp_s: 0.0, '
        f'faults.twin_write_log: "{logs[name]}"}}\n'
        for k, name in enumerate(JOINTS))
    path = tmp_path / 'robot.yaml'
    path.write_text('robot: {name: exo, estop_all_on_fault: false}\njoints:\n' + joints)
    return path


def test_commander_across_the_link_tracks_stops_and_a_cut_link_is_the_safe_state(
        tmp_path, ros_domain_id):
    env = NetnsPair.dds_env(ROS_DOMAIN_ID=str(ros_domain_id))
    logs = {name: tmp_path / f'{name}_writes.csv' for name in JOINTS}
    robot = robot_file(tmp_path, logs)
    with NetnsPair() as net:
        children = []
        commander = None
        try:
            joints = [PAM, 'bringup', '--robot', str(robot), '--no-interface', '--log-dir',
                      str(tmp_path / 'joints')]
            children.append(start_child('joints', net.command('b', joints), tmp_path / 'logs',
                                        env))
            interface = [find_executable('robot_interface'), '--ros-args', '-p',
                         f'robot_file:={robot}', '-r', '__ns:=/exo']
            children.append(start_child('robot_interface', net.command('a', interface),
                                        tmp_path / 'logs', env))
            commander = Commander(net, env)
            ready = commander.read('ready', 120.0)
            assert ready['ready'], ready
            commander.ask('setpoints ' + ' '.join(f'{t} {k}' for t, k in JOINTS.values()))
            # the setpoints reach both joints before the enable (else their watchdog would be
            # right to stop them)
            ages = commander.ask('wait_setpoints')['ages']
            assert all(a is not None and a < 0.2 for a in ages.values()), ages
            commander.ok('enable')

            # setpoints across the link: each joint tracks its own torque
            time.sleep(2.5)
            track = commander.ask('track 1.0')['joints']
            print(f'tracking across the veth: {track}')
            for name, (torque, _) in JOINTS.items():
                t = track[name]
                assert t['samples'] > 50, t
                assert abs(t['mean'] - torque) < 0.5 and t['rms_error'] < 1.0, (name, t)

            # the emergency stop across the link
            stop = commander.ask('estop')
            assert set(stop['fault_seen']) == set(JOINTS), stop
            stop_reset_at = time.monotonic()
            commander.ok('reset')
            commander.ok('enable')
            time.sleep(1.0)

            # the link cut: each joint's watchdog puts it in the safe state, and says why
            cut = time.monotonic()
            net.link_down()
            time.sleep(WATCHDOG_S + 1.5)
            up = time.monotonic()
            net.link_up()
            # the link back: nothing moves, the fault is latched with its reason.  The state
            # changed while the link was down: the latched hardware_state comes with the
            # writer's next heartbeat (Fast DDS: every 3 s), the diagnostics at their rate
            end = up + 15.0
            status = commander.ask('status')['joints']
            while (any(status[name]['state'] != 'fault' for name in JOINTS)
                   and time.monotonic() < end):
                time.sleep(0.2)
                status = commander.ask('status')['joints']
            print(f'after link up: the commander had both faults after '
                  f'{time.monotonic() - up:.1f} s')
            for name in JOINTS:
                assert status[name]['state'] == 'fault', status
                assert 'no setpoint for' in status[name]['diagnostics'], status
            time.sleep(1.0)
            reset_at = time.monotonic()
            commander.ok('reset')
            time.sleep(0.5)
            status = commander.ask('status')['joints']
            assert all(s['state'] == 'disabled' for s in status.values()), status
            enable_at = time.monotonic()
            commander.ok('enable')
            time.sleep(1.0)
        except BaseException:
            for c in children:
                print(f'--- {c.name}\n{c.log_tail(20)}')
            for log in sorted((tmp_path / 'joints').glob('*.log')):
                print(f'--- {log.name}\n' + '\n'.join(log.read_text().splitlines()[-15:]))
            raise
        finally:
            if commander is not None:
                commander.close()
            codes = stop_children(children)        # the write logs are flushed on close
    print(f'exit codes {codes}')
    assert codes['robot_interface'] == 0, codes
    # the joints' host rode out both faults: its run went on for the commander to reset
    told = (tmp_path / 'logs' / 'joints.log').read_text()
    for name in JOINTS:
        assert f'{name}: fault' in told, told[-2000:]
    w = {name: writes(logs[name]) for name in JOINTS}
    # the e-stop: both joints' valves vented, until the reset
    vented = {name: vented_from(w[name], stop['asked'], stop_reset_at) for name in JOINTS}
    print('e-stop across the veth: vented after '
          + ', '.join(f'{name} {(vented[name] - stop["asked"]) * 1e3:.1f} ms' for name in JOINTS)
          + '; the commander saw the fault after '
          + ', '.join(f'{name} {(t - stop["asked"]) * 1e3:.1f} ms'
                      for name, t in stop['fault_seen'].items()))
    for name in JOINTS:
        x = w[name]
        # under pressure before the cut; vented from the watchdog's fault while the link was
        # down, through its return and the reset, until the enable
        assert np.any(x[(x[:, 3] > cut - 1.0) & (x[:, 3] < cut), 1:3] > 5e4), name
        safe = vented_from(x, cut, enable_at)
        print(f'link cut (setpoint_watchdog_s {WATCHDOG_S:g} s): {name} vented '
              f'{(safe - cut) * 1e3:.0f} ms after the cut')
        assert safe < up, name
        held = x[(x[:, 3] > safe) & (x[:, 3] < enable_at)]
        assert len(held) > 0.5 * RATE_HZ * (enable_at - safe), (name, len(held))
        assert reset_at < enable_at
        # and it moves again after reset and enable
        assert np.any(x[x[:, 3] > enable_at, 1:3] > 5e4), name
