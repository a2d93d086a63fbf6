# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""ROS-level benchmarks: the node suite's loop latency against the transport's floor, deadline
misses, CPU per node, and how many joints one machine carries.

Every figure comes from the pressure commands as they arrive at a subscriber in a separate
process (this one), on the same topics and with the same QoS as ``hardware_interface``'s
subscriptions: each command carries the stamp of the sensor sample it answers (the node clock
when ``hardware_interface`` took the sample, just before publishing it), and its arrival is
read from the same clock (``CLOCK_REALTIME``, the ROS clock without sim time).

* loop latency of a sample: the later of its two commands' arrival (the middleware's
  receive timestamp) minus its stamp;
* a control period (from one ``joint_states`` stamp, a tick of ``hardware_interface``, to the
  next) is met when a fresh command (one answering a newer sample than any before it)
  arrived in it for each muscle: otherwise ``hardware_interface`` writes the previous
  command once more.  The periods are counted on the wall clock over the window (window /
  period), so ticks the timer never made count as misses too;
* the floor: the same message pattern through bare rclpy relays (:mod:`.relay`), in its own
  namespace, measured the same way.  The latency phase runs the suite, the floor and the
  composition each alone, in turn, twice (A B C A B C): eight processes on two cores at once
  would measure their contention, not the floor; each figure is the median of its windows;
* late and held periods: the hardware interface's own count (``late_periods``,
  ``held_periods`` over ``enabled_periods`` on ``diagnostics``), taken over the window.

Scheduling: every process at normal priority, except in the deadline phase with
``--realtime-priority N``: then the suite's nodes (``realtime_priority``) and this process run
under SCHED_FIFO at N.

Children run in their own process groups (:mod:`pam_actuator.tools.suite`), in a ROS domain of
their own on this host only, and are stopped (SIGINT, SIGTERM, SIGKILL) whatever happens.
"""

from __future__ import annotations

import bisect
import os
import shutil
import statistics
import struct
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Sequence

from .. import topics

__all__ = ['prepare_environment', 'Observer', 'analyse', 'interleaved', 'suite_alone',
           'pacing_ab', 'composed_cpu', 'max_joints', 'SUITE_NODES', 'rate_suffix', 'CpuHog']

#: The suite's processes, by the names used in ``cpu_percent_per_node``.
SUITE_NODES = ('hardware_interface', 'force_controller_a', 'force_controller_b', 'allocator')
#: Time the children may take to start and answer their first samples, s.
STARTUP_TIMEOUT_S = 90.0
#: Time after the first answers before the measurement starts (discovery settles), s.
WARMUP_S = 1.0
#: Time after the window for its last arrivals and the next diagnostics (5 Hz), s.
DIAGNOSTICS_WAIT_S = 0.3


def prepare_environment() -> dict:
    """Put this process (and so its children) in a ROS domain of its own on this host only.

    ``ROS_DOMAIN_ID`` and ``ROS_AUTOMATIC_DISCOVERY_RANGE`` are kept when already set, else
    a domain in [120, 219] is drawn from the process id and discovery is kept to localhost.
    """
    os.environ.setdefault('ROS_DOMAIN_ID', str(120 + os.getpid() % 100))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return {'ros_domain_id': int(os.environ['ROS_DOMAIN_ID']),
            'discovery_range': os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}


# -- children -------------------------------------------------------------------------------
def _params_files(rate_hz: float, priority: int = 0) -> list[str]:
    """The parameter files bringup gives every node by default, then one with the rate and
    the ``realtime_priority``.

    The rate goes in a file of its own, last: a ``-p controller.rate_hz:=...`` after
    ``--params-file config/nodes.yaml`` was seen not to override the file's 500 Hz.
    """
    from ..tools.suite import default_params_files

    files = [str(p) for p in default_params_files()]
    path = (Path(tempfile.gettempdir())
            / f'pam_actuator_bench_{float(rate_hz):g}hz_rt{priority}_{os.getpid()}.yaml')
    path.write_text(f'/**:\n  ros__parameters:\n    realtime_priority: {int(priority)}\n'
                    f'    controller:\n      rate_hz: {float(rate_hz)!r}\n')
    return files + [str(path)]


@contextmanager
def _observer_scheduling(priority: int):
    """While the suite runs at a real-time priority, this process (the observer, whose
    middleware threads take the arrival timestamps) runs at the same one; normal after.
    Yields why it could not (or '')."""
    from ..nodes.common import set_realtime_priority

    why = set_realtime_priority(priority)
    try:
        yield why
    finally:
        if priority > 0 and not why:
            for tid in os.listdir('/proc/self/task'):
                try:
                    os.sched_setscheduler(int(tid), os.SCHED_OTHER, os.sched_param(0))
                except ProcessLookupError:
                    pass


def rate_suffix(rate_hz: float) -> str:
    """The keys' rate suffix: ``1khz`` at 1000 Hz, ``500hz`` at 500 Hz."""
    return '1khz' if rate_hz == 1000.0 else f'{rate_hz:g}hz'


def _suite_children(namespace: str, rate_hz: float, priority: int = 0,
                    hardware: dict | None = None) -> list[tuple[str, list[str]]]:
    """The four node processes; ``hardware``: more parameters of the hardware interface."""
    from ..tools.suite import NODE_NAMES, find_executable, ros_args

    files = _params_files(rate_hz, priority)
    rate: dict = {}
    out = [('hardware_interface', [find_executable('hardware_interface')] + ros_args(
        namespace, NODE_NAMES['hardware_interface'], files,
        dict(rate, auto_enable=True, **(hardware or {}))))]
    for m in 'ab':
        name = f'force_controller_{m}'
        out.append((name, [find_executable('force_controller')] + ros_args(
            namespace, NODE_NAMES[name], files, dict(rate, muscle=m))))
    out.append(('allocator', [find_executable('allocator')] + ros_args(
        namespace, NODE_NAMES['allocator'], files, rate)))
    return out


def _composed_children(namespace: str, rate_hz: float) -> list[tuple[str, list[str]]]:
    """The one-process composition ``bringup --composed`` runs, enabled by itself."""
    return _joint_children(namespace, rate_hz, composed=True)


def _floor_children(namespace: str, rate_hz: float) -> list[tuple[str, list[str]]]:
    base = [sys.executable, '-m', 'pam_actuator.bench.relay']
    ros = ['--ros-args', '-r', f'__ns:={namespace}']
    return [('floor_source', base + ['source', '--rate-hz', repr(float(rate_hz))] + ros),
            ('floor_allocator', base + ['allocator'] + ros),
            ('floor_controller_a', base + ['controller', '--muscle', 'a'] + ros),
            ('floor_controller_b', base + ['controller', '--muscle', 'b'] + ros)]


def _cpu_ticks(pid: int) -> int | None:
    """utime + stime of a process, clock ticks (Linux /proc), or None."""
    try:
        with open(f'/proc/{pid}/stat', encoding='ascii') as f:
            fields = f.read().rsplit(')', 1)[1].split()
        return int(fields[11]) + int(fields[12])
    except (OSError, IndexError, ValueError):
        return None


# -- the observer ---------------------------------------------------------------------------
def _stamp_ns(raw: bytes) -> int:
    """Header stamp of a serialized message whose first field is std_msgs/Header, ns."""
    little = raw[1] == 1                     # CDR encapsulation: 0x0001 little, 0x0000 big
    sec, nanosec = struct.unpack_from('<iI' if little else '>iI', raw, 4)
    return sec * 1_000_000_000 + nanosec


class Observer:
    """Subscribes the pressure commands of some namespaces and notes (stamp, arrival) pairs.

    Parameters
    ----------
    context : rclpy.context.Context
    namespaces : sequence of str
        Absolute namespaces of suites or floors, e.g. ``/bench_suite``.
    """

    def __init__(self, context, namespaces: Sequence[str]) -> None:
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import FluidPressure, JointState
        from std_msgs.msg import String

        from ..nodes.common import qos_latched

        from rclpy.qos import QoSProfile, ReliabilityPolicy

        # reliable and volatile as hardware_interface's subscriptions (qos_command); a deep
        # history so that a busy moment here drops nothing: the arrival is the middleware's
        # receive time, not the time this process gets to the callback
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.node = Node('bench_observer', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.arrivals: dict[str, dict[str, list]] = {}
        #: Stamps of the samples (ticks) per namespace, ns.
        self.ticks: dict[str, list] = {}
        #: hardware_state values seen per namespace (the suites only).
        self.states: dict[str, list] = {}
        #: The newest values of the hardware interface's diagnostics per namespace.
        self.hardware: dict[str, dict[str, str]] = {}
        for ns in namespaces:
            self.arrivals[ns] = {}
            ticks: list = []
            self.ticks[ns] = ticks
            self.node.create_subscription(
                JointState, f'{ns.rstrip("/")}/{topics.JOINT_STATES}',
                lambda raw, ticks=ticks: ticks.append(_stamp_ns(raw)), qos, raw=True)
            states: list = []
            self.states[ns] = states
            self.hardware[ns] = {}
            self.node.create_subscription(
                DiagnosticArray, f'{ns.rstrip("/")}/{topics.DIAGNOSTICS}',
                lambda msg, ns=ns: self._on_diagnostics(ns, msg), 10)
            self.node.create_subscription(
                String, f'{ns.rstrip("/")}/{topics.HARDWARE_STATE}',
                lambda msg, states=states: states.append(msg.data), qos_latched())
            for m in 'ab':
                log: list = []
                self.arrivals[ns][m] = log
                topic = f'{ns.rstrip("/")}/{topics.pressure_command(m)}'

                def on_raw(raw, info, log=log) -> None:
                    log.append((_stamp_ns(raw), info['received_timestamp']))
                self.node.create_subscription(FluidPressure, topic, on_raw, qos, raw=True)

    def _on_diagnostics(self, ns: str, msg) -> None:
        for st in msg.status:
            if st.name.endswith(': hardware'):
                self.hardware[ns] = {kv.key: kv.value for kv in st.values}

    def lateness(self, ns: str) -> tuple[int, int, int] | None:
        """(enabled, late, held) periods as the hardware interface of ``ns`` last reported
        them, or None before its first diagnostics."""
        h = self.hardware.get(ns, {})
        try:
            return (int(h['enabled_periods']), int(h['late_periods']), int(h['held_periods']))
        except (KeyError, ValueError):
            return None

    def spin_until(self, done: Callable[[], bool], timeout_s: float) -> bool:
        """Spin until ``done()`` or the timeout; True if done."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)
            if done():
                return True
        return False

    def answering(self) -> bool:
        """Every namespace has answered on both commands, and its samples arrive here too.

        Each topic is matched on its own: on a busy machine the commands can be heard seconds
        before the samples, and a window measured meanwhile counts no periods.
        """
        return (all(log for per_ns in self.arrivals.values() for log in per_ns.values())
                and all(self.ticks.values()))

    def clear(self) -> None:
        """Forget everything seen so far."""
        for per_ns in self.arrivals.values():
            for log in per_ns.values():
                log.clear()
        for ticks in self.ticks.values():
            ticks.clear()

    def close(self) -> None:
        """Destroy the node."""
        self.executor.remove_node(self.node)
        self.node.destroy_node()


def _percentile(values: list[float], q: float) -> float | None:
    if not values:
        return None
    values = sorted(values)
    k = min(len(values) - 1, max(0, int(round(q / 100.0 * (len(values) - 1)))))
    return values[k]


def analyse(arrivals_a: list, arrivals_b: list, ticks_ns: list, rate_hz: float,
            window_ns: tuple[int, int]) -> dict:
    """Latency percentiles (us) and the deadline-miss fraction of one namespace.

    Parameters
    ----------
    arrivals_a, arrivals_b : list of (stamp ns, arrival ns)
        The commands of muscle a and b as observed.
    ticks_ns : list of int
        Stamps of the samples (the ticks of the loop), ns.
    rate_hz : float > 0
        The control rate.
    window_ns : (start, end)
        Samples stamped in this wall-clock window count; the periods are counted over it.
    """
    t0, t1 = window_ns
    dt_ns = 1e9 / rate_hz
    first: list[dict[int, int]] = [{}, {}]
    fresh_times: list[list[int]] = [[], []]
    for i, log in enumerate((arrivals_a, arrivals_b)):
        newest = -1
        for stamp, arrival in sorted(log, key=lambda x: x[1]):
            if stamp > newest:                 # a fresh command: newer than any before it
                newest = stamp
                fresh_times[i].append(arrival)
            if t0 <= stamp < t1 and stamp not in first[i]:
                first[i][stamp] = arrival
    both = sorted(set(first[0]) & set(first[1]))
    latencies_us = [(max(first[0][s], first[1][s]) - s) * 1e-3 for s in both]
    ticks = sorted({t for t in ticks_ns if t0 <= t < t1})
    met = 0
    for start, end in zip(ticks, ticks[1:]):
        met += all(bisect.bisect_left(times, start) < bisect.bisect_left(times, end)
                   for times in fresh_times)
    periods = max(1, int(round((t1 - t0) / dt_ns)))
    return {'latency_p50_us': _percentile(latencies_us, 50.0),
            'latency_p99_us': _percentile(latencies_us, 99.0),
            'samples': len(ticks),
            'tick_rate_hz': len(ticks) / ((t1 - t0) * 1e-9) if t1 > t0 else None,
            'samples_answered': len(both),
            'periods': periods,
            'deadline_miss_fraction': min(1.0, max(0.0, 1.0 - met / periods))}


# -- runs -----------------------------------------------------------------------------------
def _run(groups: dict[str, list[tuple[str, list[str]]]], rates: dict[str, float],
         duration_s: float, log_dir: Path, hook=None) -> dict:
    """Start every group's children, wait for answers, measure ``duration_s``, stop them.

    Returns per namespace the :func:`analyse` figures and ``cpu_percent`` per child, plus
    ``errors`` (children that ended early, or no answers in time).  ``hook``: an object whose
    ``start(observer)`` runs once the children answer (before the window; it may add to the
    observer's node) and whose ``finish(observer) -> dict`` runs after the window, its figures
    under the key ``hook``.
    """
    from ..tools.rosutil import ros_context
    from ..tools.suite import start_child, stop_children

    children = []
    result: dict = {'errors': []}
    try:
        # children first, before this process starts any DDS thread (fork safety)
        for ns, group in groups.items():
            for name, argv in group:
                children.append((ns, start_child(f'{ns.strip("/")}_{name}', argv, log_dir,
                                                 os.environ)))
        with ros_context() as context:
            observer = Observer(context, list(groups))
            try:
                ok = observer.spin_until(
                    lambda: observer.answering() or any(c.poll() is not None
                                                        for _, c in children),
                    STARTUP_TIMEOUT_S)
                dead = [c for _, c in children if c.poll() is not None]
                if not ok or dead:
                    result['errors'].append(
                        'no samples and answers within %g s' % STARTUP_TIMEOUT_S if not dead else
                        'ended early: ' + ', '.join(f'{c.name} (exit {c.poll()}): '
                                                    f'{c.log_tail(2)}' for c in dead))
                    return result
                if hook is not None:
                    hook.start(observer)
                observer.spin_until(lambda: False, WARMUP_S)
                observer.clear()
                late0 = {ns: observer.lateness(ns) for ns in groups}
                ticks0 = {c.name: _cpu_ticks(c.pid) for _, c in children}
                wall0 = time.monotonic()
                t0 = time.time_ns()
                observer.spin_until(lambda: False, duration_s)
                t1 = time.time_ns()
                wall = time.monotonic() - wall0
                ticks1 = {c.name: _cpu_ticks(c.pid) for _, c in children}
                # late arrivals of the window's last samples; the diagnostics that follow it
                observer.spin_until(lambda: False, DIAGNOSTICS_WAIT_S)
                late1 = {ns: observer.lateness(ns) for ns in groups}
                if hook is not None:
                    result['hook'] = hook.finish(observer)
            finally:
                observer.close()
        for ns in groups:
            res = analyse(observer.arrivals[ns]['a'], observer.arrivals[ns]['b'],
                          observer.ticks[ns], rates[ns], (t0, t1))
            res['hardware_states'] = sorted(set(observer.states[ns]))
            res.update(_lateness(late0[ns], late1[ns]))
            res['cpu_percent'] = _cpu_percent(
                ns, [c for cns, c in children if cns == ns], ticks0, ticks1, wall)
            result[ns] = res
        dead = [c for _, c in children if c.poll() is not None]
        if dead:
            result['errors'].append('ended during the run: ' + ', '.join(c.name for c in dead))
        return result
    finally:
        codes = stop_children([c for _, c in children], sigint_wait_s=5.0, sigterm_wait_s=3.0)
        failed = {name: code for name, code in codes.items() if code != 0}
        if failed:
            result['errors'].append('exit codes after the stop: ' + ', '.join(
                f'{name} {code}' for name, code in sorted(failed.items())))
        if result['errors']:
            result['errors'].append(f'children\'s logs kept in {log_dir}')
        else:
            shutil.rmtree(log_dir, ignore_errors=True)


def _cpu_percent(ns: str, children: list, ticks0: dict, ticks1: dict,
                 wall_s: float) -> dict[str, float]:
    """Per child of namespace ``ns`` (by its name without the namespace), the CPU it used
    between two readings of its clock ticks, in per cent of one core over ``wall_s``."""
    hz = os.sysconf('SC_CLK_TCK')
    out = {}
    for c in children:
        if ticks0[c.name] is not None and ticks1[c.name] is not None:
            used_s = (ticks1[c.name] - ticks0[c.name]) / hz
            out[c.name[len(ns.strip('/')) + 1:]] = 100.0 * used_s / wall_s
    return out


def _lateness(before, after) -> dict:
    """``late_fraction`` and ``held_fraction`` of the enabled periods between two reports
    of the hardware interface (None without both, or without enabled periods between)."""
    if before is None or after is None or after[0] <= before[0]:
        return {'late_fraction': None, 'held_fraction': None}
    n = after[0] - before[0]
    return {'late_fraction': (after[1] - before[1]) / n,
            'held_fraction': (after[2] - before[2]) / n}


def _log_dir() -> Path:
    return Path(tempfile.mkdtemp(prefix='pam_actuator_bench_'))


class CpuHog:
    """A process that keeps one CPU busy (``while True: pass``) while it is open: the
    benchmarks on a machine where something else runs."""

    def __init__(self) -> None:
        import subprocess

        self.proc = subprocess.Popen([sys.executable, '-c', 'while True: pass'],
                                     start_new_session=True)

    def __enter__(self) -> 'CpuHog':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Stop the hog."""
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()


def _windows(kind: str, rate_hz: float, duration_s: float, hardware: dict | None = None):
    """One window of ``kind`` alone: suite, floor or composed; (figures or None, errors)."""
    ns = f'/bench_{kind}'
    children = {'suite': lambda: _suite_children(ns, rate_hz, hardware=hardware),
                'floor': lambda: _floor_children(ns, rate_hz),
                'composed': lambda: _composed_children(ns, rate_hz)}[kind]()
    r = _run({ns: children}, {ns: rate_hz}, duration_s, _log_dir())
    return r.get(ns), r['errors']


def _median_of(windows: list[dict], key: str):
    return median_or_none([w.get(key) for w in windows])


def interleaved(duration_s: float, rate_hz: float = 1000.0, rounds: int = 2,
                composed: bool = True) -> dict:
    """Loop latency of the suite against the floor (and the composition): each alone, in
    turn, ``rounds`` times (A B C A B C), ``duration_s / rounds`` per window; each figure the
    median of its windows, the ratios those of the medians."""
    kinds = ('suite', 'floor') + (('composed',) if composed else ())
    windows: dict[str, list[dict]] = {k: [] for k in kinds}
    errors: list = []
    for _ in range(rounds):
        for kind in kinds:
            res, errs = _windows(kind, rate_hz, duration_s / rounds)
            errors += [f'{kind}: {e}' for e in errs]
            if res is not None:
                windows[kind].append(res)
    out: dict = {'errors': errors, 'latency_rounds': rounds}
    s, f, c = (windows.get(k, []) for k in ('suite', 'floor', 'composed'))

    def ratio(a, b):
        return a / b if a and b else None

    floor_p50 = _median_of(f, 'latency_p50_us')
    if f:
        out.update({'transport_floor_p50_us': floor_p50,
                    'transport_floor_p99_us': _median_of(f, 'latency_p99_us'),
                    'floor_deadline_miss_fraction': _median_of(f, 'deadline_miss_fraction'),
                    'floor_tick_rate_hz': _median_of(f, 'tick_rate_hz')})
    if s:
        p50 = _median_of(s, 'latency_p50_us')
        out.update({
            'loop_latency_p50_us': p50,
            'loop_latency_p99_us': _median_of(s, 'latency_p99_us'),
            'loop_latency_ratio': ratio(p50, floor_p50),
            # the suite's figures in the latency phase's windows (the names predate the
            # interleaving; the suite no longer runs beside the floor)
            'side_by_side_deadline_miss_fraction': _median_of(s, 'deadline_miss_fraction'),
            'side_by_side_samples': int(sum(w['samples'] for w in s)),
            'side_by_side_tick_rate_hz': _median_of(s, 'tick_rate_hz'),
            'side_by_side_samples_answered': int(sum(w['samples_answered'] for w in s)),
            'side_by_side_cpu_percent': {n: _median_of([w['cpu_percent'] for w in s], n)
                                         for n in s[0]['cpu_percent']},
            'hardware_states_seen': sorted({x for w in s for x in w['hardware_states']}),
        })
    if c:
        p50 = _median_of(c, 'latency_p50_us')
        out.update({
            'composed_loop_latency_p50_us': p50,
            'composed_loop_latency_p99_us': _median_of(c, 'latency_p99_us'),
            'composed_loop_latency_ratio': ratio(p50, floor_p50),
            'composed_deadline_miss_fraction': _median_of(c, 'deadline_miss_fraction'),
            'composed_tick_rate_hz': _median_of(c, 'tick_rate_hz'),
            'composed_cpu_percent': _median_of([w['cpu_percent'] for w in c], 'composed'),
        })
    return out


def pacing_ab(duration_s: float, rate_hz: float = 500.0, rounds: int = 2) -> dict:
    """The four processes with ``loop_pacing`` timer and deadline, in turn (A B A B),
    ``duration_s / rounds`` per window: the deadline misses, late and held fractions of each
    (medians of its windows)."""
    out: dict = {'errors': []}
    windows: dict[str, list[dict]] = {'timer': [], 'deadline': []}
    for _ in range(rounds):
        for pacing in windows:
            res, errs = _windows('suite', rate_hz, duration_s / rounds,
                                 hardware={'loop_pacing': pacing})
            out['errors'] += [f'loop_pacing {pacing}: {e}' for e in errs]
            if res is not None:
                windows[pacing].append(res)
    suffix = rate_suffix(rate_hz)
    for key in ('deadline_miss_fraction', 'late_fraction', 'held_fraction', 'tick_rate_hz',
                'latency_p50_us'):
        out[f'pacing_{key}_{suffix}'] = {p: _median_of(w, key) for p, w in windows.items()}
    return out


def _joint_children(namespace: str, rate_hz: float, priority: int = 0,
                    composed: bool = False, inner_over_dds: bool = False,
                    hardware: dict | None = None) -> list[tuple[str, list[str]]]:
    if composed:
        from ..nodes.composition import DDS_ONLY_FLAG
        from ..tools.suite import composed_args

        argv = ([sys.executable, '-m', 'pam_actuator.nodes.composition']
                + ([DDS_ONLY_FLAG] if inner_over_dds else [])) + composed_args(
            namespace, _params_files(rate_hz, priority),
            {'hardware_interface': {'auto_enable': True, **(hardware or {})}})
        return [('composed', argv)]
    return _suite_children(namespace, rate_hz, priority, hardware=hardware)


def suite_alone(duration_s: float, rate_hz: float = 1000.0, priority: int = 0,
                composed: bool = False, inner_over_dds: bool = False) -> dict:
    """One suite alone: deadline misses and CPU per node; ``priority`` > 0: the nodes (and this
    process meanwhile) at that SCHED_FIFO priority, as ``realtime_priority`` runs them;
    ``composed``: the one-process composition, its keys prefixed ``composed_``, and with
    ``inner_over_dds`` its inner topics through the middleware as between processes (keys
    prefixed ``composed_dds_``)."""
    ns = '/bench_alone'
    with _observer_scheduling(priority) as why:
        r = _run({ns: _joint_children(ns, rate_hz, priority, composed, inner_over_dds)},
                 {ns: rate_hz}, duration_s, _log_dir())
    if why:
        r['errors'].append(f'bench process: realtime priority {priority} not applied ({why})')
    pre = ('composed_dds_' if composed and inner_over_dds else
           'composed_' if composed else '')
    suffix = rate_suffix(rate_hz)
    out = {'errors': r['errors']}
    if ns in r:
        s = r[ns]
        # the 1 kHz run's figures are the alone_* keys, another rate's alone_<rate>_*
        alone = f'{pre}alone_' if suffix == '1khz' else f'{pre}alone_{suffix}_'
        out.update({f'{pre}deadline_miss_fraction_{suffix}': s['deadline_miss_fraction'],
                    f'{pre}late_fraction_{suffix}': s['late_fraction'],
                    f'{pre}held_fraction_{suffix}': s['held_fraction'],
                    f'{alone}tick_rate_hz': s['tick_rate_hz'],
                    f'{alone}loop_latency_p50_us': s['latency_p50_us'],
                    f'{alone}loop_latency_p99_us': s['latency_p99_us'],
                    f'{alone}hardware_states_seen': s['hardware_states']})
        if suffix == '1khz':
            out.update({f'{pre}alone_realtime_priority': priority,
                        f'{pre}cpu_percent_per_node': s['cpu_percent'],
                        f'{pre}alone_periods': s['periods'],
                        f'{pre}alone_samples': s['samples'],
                        f'{pre}alone_samples_answered': s['samples_answered']})
    return out


def composed_cpu(duration_s: float, rate_hz: float = 500.0,
                 hardware: dict | None = None, joints: int = 1) -> dict:
    """One composition alone at ``rate_hz`` (or ``joints`` of them at once, in namespaces of
    their own): the CPU fraction of one core its process takes (utime + stime over the window
    / the window), its CPU time per tick it made (us; a loaded machine that makes it skip ticks
    lowers the fraction, not this), its deadline-miss fraction and tick rate, each the mean
    over the joints, and the worst joint's miss fraction; ``errors``.  ``hardware``: more
    parameters of the hardware interfaces."""
    names = ['/bench_cpu'] if joints == 1 else [f'/bench_cpu{i}' for i in range(1, joints + 1)]
    r = _run({ns: _joint_children(ns, rate_hz, composed=True, hardware=hardware)
              for ns in names}, {ns: rate_hz for ns in names}, duration_s, _log_dir())
    out: dict = {'errors': r['errors'], 'cpu_per_joint': None, 'cpu_us_per_tick': None,
                 'deadline_miss_fraction': None, 'tick_rate_hz': None,
                 'worst_deadline_miss_fraction': None}
    each = [r[ns] for ns in names if ns in r and 'composed' in r[ns]['cpu_percent']]
    if len(each) == len(names):
        cpu = [s['cpu_percent']['composed'] / 100.0 for s in each]
        per_tick = [c / s['tick_rate_hz'] * 1e6 for c, s in zip(cpu, each)
                    if s['tick_rate_hz']]
        misses = [s['deadline_miss_fraction'] for s in each]
        out.update({'cpu_per_joint': statistics.fmean(cpu),
                    'cpu_us_per_tick': statistics.fmean(per_tick) if per_tick else None,
                    'deadline_miss_fraction': statistics.fmean(misses),
                    'tick_rate_hz': statistics.fmean(s['tick_rate_hz'] for s in each),
                    'worst_deadline_miss_fraction': max(misses)})
    return out


def max_joints(duration_s: float, rate_hz: float = 500.0, limit: int = 4,
               miss_limit: float = 0.01, composed: bool = False) -> dict:
    """Suites in separate namespaces at once, 1, 2, ... until one misses more than 1 %
    (``composed``: one-process compositions, keys prefixed ``composed_``).

    At normal scheduling: more suites than the CPUs carry at a real-time priority would starve
    the machine (seen: two processes at 95 % each under SCHED_FIFO, nothing else running).
    """
    best = 0
    trials = []
    for k in range(1, limit + 1):
        names = [f'/bench_joint{i}' for i in range(1, k + 1)]
        r = _run({ns: _joint_children(ns, rate_hz, composed=composed) for ns in names},
                 {ns: rate_hz for ns in names}, duration_s, _log_dir())
        misses = [r[ns]['deadline_miss_fraction'] if ns in r else 1.0 for ns in names]
        worst = max(misses)
        # CPU fraction of one core per joint (its processes together)
        cpu = [sum(r[ns]['cpu_percent'].values()) / 100.0 if ns in r else None for ns in names]
        trials.append({'joints': k, 'worst_deadline_miss_fraction': worst,
                       'deadline_miss_fractions': misses, 'cpu_per_joint': cpu,
                       'errors': r['errors']})
        if worst > miss_limit or r['errors']:
            break
        best = k
    pre = 'composed_' if composed else ''
    return {f'{pre}max_joints_500hz': best, f'{pre}max_joints_trials': trials}


def median_or_none(values: list) -> float | None:
    """Median of the values that are not None."""
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None
