# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""``pam-actuator bench``: the cost of the control loop, its latency against the transport's
floor, deadline misses, CPU per node, joints per machine, and the identification fit time.

Phases, in this order (each can be skipped):

``core``      step costs of the controller, allocator and twin; the offline loop's speed
``latency``   the suite, a bare rclpy relay of the same pattern (the floor) and the
              composition at 1 kHz, each alone, in turn, twice (A B C A B C)
``deadline``  one suite alone at 500 Hz and at 1 kHz: deadline misses, late and held
              periods, CPU per node; then the one-process composition at 1 kHz, with its
              inner topics in the process and through DDS
``pacing``    one suite at 500 Hz with ``loop_pacing`` timer and deadline in turn, twice
``joints``    1, 2, ... suites in separate namespaces at 500 Hz until one misses > 1 %
              (then the same with compositions, after the CPU one composition alone costs)
``ioboard``   board sample to command frame through driver:=ioboard over a pty at 500 Hz
              (the emulated board), beside the twin driver's loop latency at 500 Hz
``identify``  the fit of eq. (1) to 60 s of 1 kHz data of one muscle (one BLAS thread)
``crosshost`` the commander-to-joint setpoint latency across a veth between two network
              namespaces, two compositions running on the joints' side (needs root; skipped
              with the reason otherwise)

``--quick`` shortens every duration (a smoke run, not a measurement); ``--hog`` runs a one-core
CPU hog beside the ROS phases.  Absolute times mean
little without the machine: the output starts with nproc, the CPU model, Python and the load.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time

from ..errors import UsageError
from .common import add_output_options, check_writable, fmt, write_json

PHASES = ('core', 'latency', 'deadline', 'pacing', 'joints', 'robot', 'identify', 'ioboard',
          'crosshost')

#: (key, target text, test) of the table; None: reported, no target.
TARGETS = (
    ('controller_step_us', '<= 20', lambda v: v <= 20.0),
    ('allocator_step_us', '<= 30', lambda v: v <= 30.0),
    ('twin_step_us', '<= 30', lambda v: v <= 30.0),
    ('twin_step_free_link_us', '-', None),
    ('offline_realtime_factor', '>= 50', lambda v: v >= 50.0),
    ('offline_realtime_factor_cpu', '-', None),
    ('loop_latency_p50_us', '-', None),
    ('loop_latency_p99_us', '-', None),
    ('transport_floor_p50_us', '-', None),
    ('loop_latency_ratio', '<= 1.5', lambda v: v <= 1.5),
    ('composed_loop_latency_p50_us', '-', None),
    ('composed_loop_latency_ratio', '-', None),
    ('side_by_side_deadline_miss_fraction', '-', None),
    ('floor_deadline_miss_fraction', '-', None),
    ('composed_deadline_miss_fraction', '-', None),
    ('deadline_miss_fraction_500hz', '<= 0.02', lambda v: v <= 0.02),
    ('late_fraction', '-', None),
    ('held_fraction', '-', None),
    ('deadline_miss_fraction_1khz', '-', None),
    ('composed_deadline_miss_fraction_1khz', '<= 0.01', lambda v: v <= 0.01),
    ('composed_dds_deadline_miss_fraction_1khz', '-', None),
    ('cpu_percent_per_node', 'reported', None),
    ('composed_cpu_percent_per_node', '-', None),
    ('composed_dds_cpu_percent_per_node', '-', None),
    ('pacing_deadline_miss_fraction_500hz', '-', None),
    ('pacing_late_fraction_500hz', '-', None),
    ('pacing_held_fraction_500hz', '-', None),
    ('pacing_tick_rate_hz_500hz', '-', None),
    ('composed_cpu_per_joint_500hz', '-', None),
    ('composed_cpu_us_per_tick_500hz', '-', None),
    ('max_joints_500hz', '>= 2', lambda v: v >= 2),
    ('composed_max_joints_500hz', '>= 3', lambda v: v >= 3),
    ('robot_max_joints_500hz', '>= 3', lambda v: v >= 3),
    ('robot_estop_ms_max', '-', None),
    ('identify_fit_s', '<= 10', lambda v: v <= 10.0),
    ('ioboard_loop_latency_p50_us', '-', None),
    ('ioboard_loop_latency_p99_us', '-', None),
    ('ioboard_twin_loop_latency_p50_us', '-', None),
    ('ioboard_twin_loop_latency_p99_us', '-', None),
    ('crosshost_setpoint_latency_p50_us', '-', None),
    ('crosshost_setpoint_latency_p99_us', '-', None),
)

#: The full run's and --quick's durations (s), rounds and limits, and whether the deadline
#: phase also runs the composition with its inner topics over DDS.
DURATIONS = {
    False: {'steps': 5000, 'offline_s': 12.0, 'latency_s': 10.0, 'latency_rounds': 2,
            'deadline_s': 30.0, 'deadline_inner_over_dds': True,
            'pacing_s': 20.0, 'pacing_rounds': 2, 'joints_s': 10.0, 'joints_limit': 4,
            'identify_s': 60.0,
            'identify_repeat': 3, 'ioboard_s': 10.0, 'robot_s': 10.0, 'robot_limit': 4,
            'crosshost_s': 20.0},
    True: {'steps': 300, 'offline_s': 1.0, 'latency_s': 1.0, 'latency_rounds': 1,
           'deadline_s': 1.0, 'deadline_inner_over_dds': False,
           'pacing_s': 1.0, 'pacing_rounds': 1, 'joints_s': 1.0, 'joints_limit': 1,
           'identify_s': 5.0,
           'identify_repeat': 1, 'ioboard_s': 2.0, 'robot_s': 1.0, 'robot_limit': 1,
           'crosshost_s': 1.0},
}


def add_parser(sub) -> None:
    """Register the subcommand."""
    p = sub.add_parser('bench', help='benchmarks: step costs, offline speed, loop latency, '
                       'deadline misses, joints per machine',
                       description=__doc__.split('\n\n')[0].replace('``', ''))
    p.add_argument('--quick', action='store_true',
                   help='tiny durations (a smoke run; the figures are not measurements)')
    add_output_options(p, json='every figure')
    p.add_argument('--skip', action='append', default=[], choices=PHASES, metavar='PHASE',
                   help='skip a phase (repeatable): ' + ', '.join(PHASES))
    p.add_argument('--only', action='append', default=[], choices=PHASES, metavar='PHASE',
                   help='run only these phases (repeatable)')
    p.add_argument('--hog', action='store_true',
                   help='run a one-core CPU hog (a busy Python process) beside the ROS phases: '
                   'the figures of a machine where something else runs')
    p.add_argument('--realtime-priority', type=int, default=0, metavar='N',
                   help='deadline phase: run the suite (and the bench) under SCHED_FIFO at N '
                   '(1-98, as the nodes\' realtime_priority does; default 0: normal)')
    p.set_defaults(run=run)


def _phase(name: str, text: str) -> None:
    print(f'[{time.strftime("%H:%M:%S")}] {name}: {text}', file=sys.stderr, flush=True)


def run_phases(phases: tuple[str, ...], quick: bool, priority: int = 0,
               hog: bool = False) -> dict:
    """Run the phases; returns every figure by key (missing phases leave their keys out).
    ``hog``: a one-core CPU hog runs beside the ROS phases."""
    from ..bench.machine import describe_machine

    d = DURATIONS[quick]
    out: dict = {'machine': describe_machine(), 'quick': quick, 'phases': list(phases),
                 'errors': {}, 'hog': hog}
    if 'core' in phases:
        from ..bench.core import offline_realtime_factor, record_trace, step_costs

        _phase('core', f'step costs over {d["steps"]} fig7 periods, offline fig7 '
               f'{d["offline_s"]:g} s')
        out.update(step_costs(record_trace(d['steps'])))
        # the free link moves the lengths every substep: no step repeats the last one's terms
        out['twin_step_free_link_us'] = step_costs(
            record_trace(d['steps'], 'gravity'))['twin_step_us']
        out.update(offline_realtime_factor('fig7', d['offline_s']))
    ros_phases = [p for p in ('latency', 'deadline', 'pacing', 'joints', 'robot', 'ioboard',
                              'crosshost')
                  if p in phases]
    if ros_phases:
        try:
            from ..bench import ros
        except ImportError as e:                          # no rclpy in this environment
            for p in ros_phases:
                out['errors'][p] = f'rclpy not available: {e}'
            ros_phases = []
        else:
            out['ros'] = ros.prepare_environment()
    if ros_phases:
        import contextlib

        with ros.CpuHog() if hog else contextlib.nullcontext():
            _ros_phases(out, ros, ros_phases, d, priority)
    if 'identify' in phases:
        _phase('identify', f'fit of {d["identify_s"]:g} s of 1 kHz data, one BLAS thread')
        out.update(_identify(out, d['identify_s'], d['identify_repeat']))
    out['machine']['load_average_after'] = describe_machine()['load_average_1_5_15']
    return out


def _ros_phases(out: dict, ros, phases: list[str], d: dict, priority: int) -> None:
    fifo = f', SCHED_FIFO {priority}' if priority else ''
    if 'latency' in phases:
        _phase('latency', f'suite, bare relay and composition each alone in turn, '
               f'{d["latency_rounds"]} time(s), 1 kHz, {d["latency_s"]:g} s each')
        _merge(out, 'latency', ros.interleaved(d['latency_s'], rounds=d['latency_rounds']))
    if 'deadline' in phases:
        runs = [(f'one suite alone, {rate:g} Hz', dict(rate_hz=rate)) for rate in (500.0, 1000.0)]
        runs += [('one composition (bringup --composed) alone, 1 kHz', dict(composed=True))]
        if d['deadline_inner_over_dds']:
            runs += [('the composition with its inner topics through DDS, 1 kHz',
                      dict(composed=True, inner_over_dds=True))]
        for text, how in runs:
            _phase('deadline', f'{text}, {d["deadline_s"]:g} s{fifo}')
            _merge(out, 'deadline', ros.suite_alone(d['deadline_s'], priority=priority, **how))
        out['late_fraction'] = out.get('late_fraction_500hz')
        out['held_fraction'] = out.get('held_fraction_500hz')
    if 'pacing' in phases:
        _phase('pacing', f'one suite, loop_pacing timer and deadline in turn, '
               f'{d["pacing_rounds"]} time(s), 500 Hz, '
               f'{d["pacing_s"]:g} s each')
        _merge(out, 'pacing', ros.pacing_ab(d['pacing_s'], rounds=d['pacing_rounds']))
    if 'joints' in phases:
        _phase('joints', f'one composition alone at 500 Hz, {d["joints_s"]:g} s: its CPU')
        cpu = ros.composed_cpu(d['joints_s'])
        _errors(out, 'joints', [f'composed CPU: {e}' for e in cpu.pop('errors')])
        out['composed_cpu_per_joint_500hz'] = cpu['cpu_per_joint']
        out['composed_cpu_us_per_tick_500hz'] = cpu['cpu_us_per_tick']
        for composed in (False, True):
            _phase('joints', f'{"compositions" if composed else "suites"} at 500 Hz, '
                   f'{d["joints_s"]:g} s each, up to {d["joints_limit"]}')
            out.update(ros.max_joints(d['joints_s'], limit=d['joints_limit'],
                                      composed=composed))
    if 'robot' in phases:
        from ..bench.robot import robot_max_joints

        _phase('robot', f'robots of composed joints and their robot interface at 500 Hz, '
               f'{d["robot_s"]:g} s each, up to {d["robot_limit"]}; then the robot\'s e-stop')
        _merge(out, 'robot', robot_max_joints(d['robot_s'], limit=d['robot_limit']))
    if 'ioboard' in phases:
        from ..bench.ioboard import ioboard_latency

        _phase('ioboard', f'driver:=ioboard over a pty, the composition, 500 Hz, '
               f'{d["ioboard_s"]:g} s; then the twin driver\'s composition, 500 Hz')
        _merge(out, 'ioboard', ioboard_latency(d['ioboard_s']))
    if 'crosshost' in phases:
        from ..bench.crosshost import crosshost_latency

        _phase('crosshost', f'setpoints at 100 Hz from one network namespace to another, two '
               f'compositions at 500 Hz on the receiving side, {d["crosshost_s"]:g} s')
        _merge(out, 'crosshost', crosshost_latency(d['crosshost_s']))


def _merge(out: dict, phase: str, figures: dict) -> None:
    """A phase's figures into ``out``, its ``errors`` into ``out['errors'][phase]``."""
    _errors(out, phase, figures.pop('errors'))
    out.update(figures)


def _errors(out: dict, phase: str, errors: list) -> None:
    if errors:
        before = out['errors'].get(phase)
        out['errors'][phase] = '; '.join(([before] if before else []) + list(errors))


def _identify(out: dict, duration_s: float, repeat: int) -> dict:
    """identify_fit_s from its own process (one BLAS thread), or an error noted."""
    try:
        import pam_actuator.identification.fit  # noqa: F401
    except ImportError as e:
        out['errors']['identify'] = f'identification not available: {e}'
        return {}
    proc = subprocess.run([sys.executable, '-m', 'pam_actuator.bench.identify',
                           '--duration-s', repr(duration_s), '--repeat', str(repeat)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ['?'])[-1]
        out['errors']['identify'] = f'exit {proc.returncode}: {tail}'
        return {}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def print_table(res: dict) -> None:
    """Machine, then key / value / target / met."""
    m = res['machine']
    print(f'machine: {m["nproc"]} CPUs, {m["cpu_model"]}, Python {m["python"]} '
          f'({m["implementation"]}), load average {m["load_average_1_5_15"]} before, '
          f'{m.get("load_average_after")} after')
    if res.get('hog'):
        print('--hog: a one-core CPU hog ran beside the ROS phases')
    if res.get('quick'):
        print('--quick: tiny durations; these figures are a smoke run, not measurements')
    width = max(len(k) for k, _, _ in TARGETS)
    print(f'  {"key":<{width}}  {"value":>12}  {"target":>9}  met')
    for key, target, test in TARGETS:
        if key not in res:
            continue
        value = res[key]
        if isinstance(value, dict):
            text = ', '.join(f'{k} {fmt(v, 3)}' for k, v in value.items())
            print(f'  {key:<{width}}  {text}')
            continue
        met = '' if test is None or value is None else ('yes' if test(value) else 'NO')
        print(f'  {key:<{width}}  {fmt(value):>12}  {target:>9}  {met}')
    for phase, error in res['errors'].items():
        print(f'  {phase}: not measured: {error}')


def run(args: argparse.Namespace) -> int:
    """Run the chosen phases, print the table, write the JSON."""
    check_writable(args.json, '--json')
    if not 0 <= args.realtime_priority <= 98:
        raise UsageError(f'--realtime-priority {args.realtime_priority}: must be an integer in '
                         '[0, 98] (0: normal scheduling)')
    phases = tuple(p for p in PHASES if (not args.only or p in args.only)
                   and p not in args.skip)
    res = run_phases(phases, args.quick, args.realtime_priority, args.hog)
    print_table(res)
    if args.json:
        write_json(args.json, res)
        print(f'figures written to {args.json}')
    finite = all(math.isfinite(res[k]) for k, _, _ in TARGETS
                 if isinstance(res.get(k), float))
    return 0 if finite else 1
