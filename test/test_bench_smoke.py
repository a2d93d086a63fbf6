# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""``pam-actuator bench``: smoke runs with tiny durations (keys present and finite; no time is
asserted) and the latency / deadline analysis on constructed arrival logs."""

from __future__ import annotations

import ast
import json
import math
import os
import subprocess
from pathlib import Path

import pytest

from pam_actuator.bench.core import record_trace, step_costs
from helpers import PAM

CORE_KEYS = ('controller_step_us', 'allocator_step_us', 'twin_step_us',
             'offline_realtime_factor', 'twin_step_free_link_us')
ROS_KEYS = ('loop_latency_p50_us', 'loop_latency_p99_us', 'transport_floor_p50_us',
            'loop_latency_ratio')


def imported_modules(path: Path) -> set[str]:
    """Every module a file under ``pam_actuator/<pkg>/`` imports, relative imports resolved."""
    package = ['pam_actuator', path.parent.name]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package[:len(package) - node.level + 1] if node.level else []
            module = '.'.join(base + ([node.module] if node.module else []))
            out.add(module)
            out.update(f'{module}.{a.name}' for a in node.names)
    return out


def test_the_benchmarks_import_no_command():
    # commands/bench runs the benchmarks: an import back would make the two one tangle
    bench = Path(__file__).resolve().parents[1] / 'pam_actuator' / 'bench'
    paths = sorted(bench.glob('*.py'))
    assert 'ros.py' in [p.name for p in paths]
    for path in paths:
        up = {m for m in imported_modules(path) if m.startswith('pam_actuator.commands')}
        assert not up, f'{path.name} imports {sorted(up)}'


def _bench(tmp_path: Path, *args: str, env: dict | None = None) -> dict:
    out = tmp_path / 'bench.json'
    proc = subprocess.run([PAM, 'bench', '--quick', '--json', str(out), *args],
                          capture_output=True, text=True, env=env, timeout=240)
    assert proc.returncode == 0, proc.stderr + proc.stdout
    assert 'machine:' in proc.stdout
    return json.loads(out.read_text())


def test_core_phase_writes_every_core_key_finite(tmp_path):
    res = _bench(tmp_path, '--only', 'core')
    for key in CORE_KEYS:
        assert isinstance(res[key], float) and math.isfinite(res[key]) and res[key] > 0, key
    m = res['machine']
    assert m['nproc'] >= 1 and m['cpu_model'] and m['python'].count('.') == 2
    assert res['errors'] == {}
    assert 'loop_latency_p50_us' not in res          # ROS phases were not asked for


def test_step_costs_replay_what_the_loop_recorded():
    trace = record_trace(50)
    assert len(trace.controller_a) == len(trace.allocator) == len(trace.twin) == 50
    # the replayed inputs are the loop's: force references from the allocator's outputs
    assert all(len(args) == 5 and all(math.isfinite(x) for x in args)
               for args in trace.controller_a)
    costs = step_costs(trace)
    assert costs['step_trace_calls'] == 50
    assert costs['controller_step_us_p90'] >= costs['controller_step_us'] > 0


def test_analyse_counts_latency_and_missed_periods():
    ros = pytest.importorskip('pam_actuator.bench.ros')
    dt = 1_000_000                                   # 1 kHz, ns
    t0 = 10_000 * dt
    ticks = [t0 + k * dt for k in range(100)]
    a, b = [], []
    for k, s in enumerate(ticks):
        a.append((s, s + 300_000))                   # 0.3 ms
        if k % 10 == 5:
            continue                                 # muscle b never answers these
        b.append((s, s + 400_000 + (k % 2) * 100_000))
    # muscle a answers the samples b skipped, so only b leaves those periods without news
    res = ros.analyse(a, b, ticks, 1000.0, (t0, t0 + 100 * dt))
    assert res['samples'] == 100 and res['periods'] == 100
    assert res['samples_answered'] == 90
    assert res['latency_p50_us'] == pytest.approx(400.0, abs=100.0)
    assert res['latency_p99_us'] == pytest.approx(500.0)
    # 10 periods without a fresh command from b, and the last period has no next tick
    assert res['deadline_miss_fraction'] == pytest.approx(0.11)


def test_analyse_counts_ticks_that_never_came():
    ros = pytest.importorskip('pam_actuator.bench.ros')
    dt = 2_000_000                                   # 500 Hz
    ticks = [k * 2 * dt for k in range(50)]          # the timer ran at half the rate
    a = [(s, s + 100_000) for s in ticks]
    res = ros.analyse(a, list(a), ticks, 500.0, (0, 100 * dt))
    assert res['periods'] == 100
    assert res['deadline_miss_fraction'] == pytest.approx(0.51)


def test_late_and_held_fractions_are_those_of_the_window():
    ros = pytest.importorskip('pam_actuator.bench.ros')
    assert ros._lateness((100, 5, 10), (300, 25, 70)) == {'late_fraction': 0.1,
                                                          'held_fraction': 0.3}
    none = {'late_fraction': None, 'held_fraction': None}
    assert ros._lateness(None, (300, 25, 70)) == none
    assert ros._lateness((300, 25, 70), (300, 25, 70)) == none   # not enabled meanwhile
    assert ros.rate_suffix(1000.0) == '1khz' and ros.rate_suffix(500.0) == '500hz'


def _ros_env(base: int, span: int) -> dict[str, str]:
    """This process's environment with a ROS domain of its own (``base`` + pid % ``span``),
    discovery on this host only."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(base + os.getpid() % span)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return env


@pytest.mark.process
@pytest.mark.slow
def test_latency_phase_runs_the_suite_and_the_floor(tmp_path):
    pytest.importorskip('rclpy')
    env = _ros_env(60, 40)
    res = _bench(tmp_path, '--only', 'latency', env=env)
    assert res['errors'] == {}, res['errors']
    # a --quick window on a loaded 2-core machine may leave a latency without an answered
    # sample (None: seen for each of the three, the suite's when it went to fault at once);
    # every key is there, and at least one latency is measured
    for key in ROS_KEYS:
        assert key in res, key
        value = res[key]
        assert value is None or (isinstance(value, float) and math.isfinite(value)
                                 and value > 0), (key, value)
    assert isinstance(res['side_by_side_samples'], int)
    assert res['latency_rounds'] == 1                   # --quick: A B C, each alone, once
    latencies = [res[k] for k in ('loop_latency_p50_us', 'transport_floor_p50_us',
                                  'composed_loop_latency_p50_us')]
    assert any(isinstance(v, float) and v > 0 for v in latencies), latencies
    assert res['ros']['ros_domain_id'] == int(env['ROS_DOMAIN_ID'])


@pytest.mark.process
@pytest.mark.slow
def test_deadline_and_joints_phases_measure_processes_and_composition(tmp_path):
    pytest.importorskip('rclpy')
    env = _ros_env(100, 20)
    res = _bench(tmp_path, '--only', 'deadline', '--only', 'pacing', '--only', 'joints',
                 env=env)
    assert res['errors'] == {}, res['errors']
    miss = res['deadline_miss_fraction_500hz']
    assert isinstance(miss, float) and 0.0 <= miss <= 1.0, miss
    for key in ('late_fraction', 'held_fraction'):       # None: no enabled period in the window
        assert res[key] is None or 0.0 <= res[key] <= 1.0, (key, res[key])
    for pacing in ('timer', 'deadline'):
        value = res['pacing_deadline_miss_fraction_500hz'][pacing]
        assert isinstance(value, float) and 0.0 <= value <= 1.0, (pacing, value)
        assert res['pacing_tick_rate_hz_500hz'][pacing] > 0
    for pre, nodes in (('', {'hardware_interface', 'force_controller_a', 'force_controller_b',
                             'allocator'}), ('composed_', {'composed'})):
        miss = res[f'{pre}deadline_miss_fraction_1khz']
        assert isinstance(miss, float) and 0.0 <= miss <= 1.0, (pre, miss)
        assert set(res[f'{pre}cpu_percent_per_node']) == nodes
        assert all(v > 0 for v in res[f'{pre}cpu_percent_per_node'].values())
        assert res[f'{pre}alone_samples'] > 0
        trials = res[f'{pre}max_joints_trials']
        assert trials and trials[0]['joints'] == 1
        assert res[f'{pre}max_joints_500hz'] in (0, 1)
        assert all(c is None or c > 0 for c in trials[0]['cpu_per_joint'])
    # the composition's process, a fraction of one core (no more than the machine has)
    assert 0.0 < res['composed_cpu_per_joint_500hz'] <= os.cpu_count()
    assert res['composed_cpu_us_per_tick_500hz'] > 0


@pytest.mark.process
@pytest.mark.slow
def test_ioboard_phase_measures_board_sample_to_command(tmp_path):
    pytest.importorskip('rclpy')
    env = _ros_env(140, 20)
    res = _bench(tmp_path, '--only', 'ioboard', env=env)
    assert res['errors'] == {}, res['errors']
    # the board received Command frames answering its samples, and timed each
    assert res['ioboard_commands'] > 0 and res['ioboard_samples_sent'] > 0
    p50, p99 = res['ioboard_loop_latency_p50_us'], res['ioboard_loop_latency_p99_us']
    assert 0.0 < p50 <= p99
    for key in ('ioboard_twin_loop_latency_p50_us', 'ioboard_twin_loop_latency_p99_us'):
        assert res[key] is None or res[key] > 0.0, key


@pytest.mark.process
@pytest.mark.slow
def test_robot_phase_measures_a_robot_and_its_emergency_stop(tmp_path):
    pytest.importorskip('rclpy')
    env = _ros_env(160, 20)
    res = _bench(tmp_path, '--only', 'robot', env=env)
    assert res['errors'] == {}, res['errors']
    trial = res['robot_trials'][0]
    assert trial['joints'] == 1 and trial['errors'] == []
    # the interface served its state to this process, and ran beside the joint
    assert trial['robot_states_received'] > 0
    cpu = trial['cpu_percent']['/bench_robot_j1']
    assert set(cpu) == {'composed', 'robot_interface'} and all(v > 0 for v in cpu.values())
    # the robot's e-stop reached the joint: its time measured
    assert isinstance(res['robot_estop_ms_max'], float) and res['robot_estop_ms_max'] > 0
    assert res['robot_max_joints_500hz'] in (0, 1)


@pytest.mark.process
def test_crosshost_phase_measures_the_setpoint_latency_across_a_veth_or_says_why_not(tmp_path):
    pytest.importorskip('rclpy')
    from pam_actuator.tools.netns import available

    res = _bench(tmp_path, '--only', 'crosshost')
    reason = available()
    if reason is not None:
        assert reason in res['errors']['crosshost']
        return
    assert res['errors'] == {}, res['errors']
    p50, p99 = (res['crosshost_setpoint_latency_p50_us'],
                res['crosshost_setpoint_latency_p99_us'])
    assert 0.0 < p50 <= p99
    received, sent = map(int, res['crosshost_setpoints'].split('/'))
    assert 0 < received <= sent
