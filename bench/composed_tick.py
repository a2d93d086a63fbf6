# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""The CPU time of one composed joint's control period, the nodes' own work only.

The four nodes of ``bringup --composed`` (twin driver, ``auto_enable``, default parameters,
real time, in-process delivery) are built in a process of their own, and their hardware
interface's ``tick()`` is called ``--ticks`` times back to back, each followed by the
in-process delivery of what it published (the sample, the force references, the two answers) as
the composition's spin loop does; the thread's CPU time over those ticks, per tick, is the
figure. No executor wait, no timer and (without ``--listener``) no subscriber outside the
process: what is left is the work of the nodes themselves (messages built, the middleware's
publish of what it is handed, the core's steps), measured without the scheduling noise of a
real-time run, so that two source trees can be told apart on a busy machine.
``bench/composed_cpu.py`` measures the whole process in a real-time run.

    .venv/bin/python bench/composed_tick.py [--ticks 5000] [--rounds 5] [--against DIR]
        [--listener]

``--listener``: another process subscribes every topic of the joint meanwhile (raw, as a
recorder does), so that every message is built and handed to the middleware.

``--against DIR`` (repeatable): another source tree of the package (``git archive COMMIT |
tar -x -C DIR``), run in turn with this one (A B A B ...); the medians, and the median of
each round's ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

WARMUP_TICKS = 1000


def listen(namespace: str) -> None:
    """Subscribe every topic of the suite in ``namespace`` (raw, as a recorder does) and
    spin until stopped."""
    import importlib

    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from pam_actuator import topics
    from pam_actuator.nodes.common import qos_latched, qos_sample

    rclpy.init()
    node = rclpy.create_node('composed_tick_listener', namespace=namespace)
    latched = {topics.TORQUE_REFERENCE, topics.STIFFNESS_REFERENCE, topics.FORCE_REFERENCES,
               topics.HARDWARE_STATE}
    for name, kind in topics.TYPES.items():
        package, _, cls = kind.split('/')
        msg_type = getattr(importlib.import_module(f'{package}.msg'), cls)
        node.create_subscription(msg_type, name, lambda raw: None,
                                 qos_latched() if name in latched else qos_sample(), raw=True)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


def worker(ticks: int, with_listener: bool = False) -> dict:
    """Build the composition here and tick it; the figures (this process's package).
    ``with_listener``: a process of its own subscribes every topic meanwhile."""
    import signal
    import time

    ns = f'/tick_bench_{os.getpid()}'
    listener = None
    if with_listener:               # before this process starts any middleware thread
        listener = subprocess.Popen([sys.executable, os.path.abspath(__file__), '--listen', ns])

    import rclpy

    import pam_actuator
    from pam_actuator.nodes.composition import _nodes
    from pam_actuator.nodes.local import LocalBus
    from pam_actuator.tools.suite import composed_args, default_params_files

    args = ['composed_tick'] + composed_args(ns, default_params_files(),
                                             {'hardware_interface': {'auto_enable': True}})
    rclpy.init(args=args)
    bus = LocalBus()
    with bus.collecting():
        nodes = _nodes(args)
    bus.link()
    hw = nodes[0]
    try:
        if listener is not None:
            executor = rclpy.executors.SingleThreadedExecutor()
            for node in nodes:
                executor.add_node(node)
            s = hw.samples
            deadline = time.monotonic() + 60.0
            heard = (s.applied, s.truth, s.k_true, s.joint, s.muscles)
            while not all(p.get_subscription_count() for p in heard):
                if time.monotonic() > deadline:
                    raise RuntimeError('the listener did not match within 60 s')
                executor.spin_once(timeout_sec=0.05)
            executor.shutdown()
        for _ in range(WARMUP_TICKS):
            hw.tick()
            while bus.drain():
                pass
        state = hw.supervisor.state
        t0 = time.thread_time_ns()
        w0 = time.perf_counter_ns()
        for _ in range(ticks):
            hw.tick()
            while bus.drain():
                pass
        cpu_ns = time.thread_time_ns() - t0
        wall_ns = time.perf_counter_ns() - w0
        return {'tree': str(Path(pam_actuator.__file__).resolve().parents[1]),
                'state': state, 'ticks': ticks, 'cpu_us_per_tick': cpu_ns / ticks / 1e3,
                'wall_us_per_tick': wall_ns / ticks / 1e3,
                'state_after': hw.supervisor.state,
                'fault': hw.supervisor.status().fault_reason}
    finally:
        for node in reversed(nodes):
            node.close() if hasattr(node, 'close') else None
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
        if listener is not None:
            listener.send_signal(signal.SIGINT)
            try:
                listener.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                listener.kill()
                listener.wait()


def run_worker(ticks: int, pythonpath: str | None, with_listener: bool = False) -> dict:
    """:func:`worker` in a process of its own, with ``pythonpath`` first on its path."""
    env = dict(os.environ)
    env.pop('PYTHONPATH', None)
    if pythonpath:
        env['PYTHONPATH'] = pythonpath
    out = subprocess.run([sys.executable, os.path.abspath(__file__), '--worker',
                          '--ticks', str(ticks)] + (['--listener'] if with_listener else []),
                         env=env, capture_output=True, text=True,
                         cwd=tempfile.gettempdir())
    if out.returncode != 0:
        raise RuntimeError(f'worker exit {out.returncode}: {out.stderr.strip()[-500:]}')
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    """Run the trees in turn and print the medians."""
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--ticks', type=int, default=5000)
    p.add_argument('--rounds', type=int, default=5)
    p.add_argument('--against', action='append', default=[], metavar='DIR')
    p.add_argument('--listener', action='store_true',
                   help='a process of its own subscribes every topic of the joint meanwhile, '
                   'as a recorder does (each topic is then built and handed to the middleware)')
    p.add_argument('--worker', action='store_true', help=argparse.SUPPRESS)
    p.add_argument('--listen', metavar='NS', help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    from pam_actuator.bench.ros import prepare_environment

    prepare_environment()
    if args.listen:
        listen(args.listen)
        return 0
    if args.worker:
        print(json.dumps(worker(args.ticks, args.listener)))
        return 0
    trees = {'this': None, **{d: str(Path(d).resolve()) for d in args.against}}
    with open('/proc/loadavg', encoding='ascii') as f:
        load0 = ' '.join(f.read().split()[:3])
    runs: dict[str, list[dict]] = {name: [] for name in trees}
    for r in range(args.rounds):
        for name, path in trees.items():
            w = run_worker(args.ticks, path, args.listener)
            runs[name].append(w)
            fault = f' ({w["fault"]})' if w.get('fault') else ''
            print(f'round {r + 1} {name} ({w["tree"]}, {w["state"]} -> {w["state_after"]}'
                  f'{fault}): '
                  f'{w["cpu_us_per_tick"]:.1f} us CPU per tick, {w["wall_us_per_tick"]:.1f} '
                  'us wall', flush=True)
    with open('/proc/loadavg', encoding='ascii') as f:
        load1 = ' '.join(f.read().split()[:3])
    print(f'load average (1, 5, 15 min) {load0} at the start, {load1} at the end')
    print(f'medians of {args.rounds} runs of {args.ticks} ticks, in turn'
          + (', every topic subscribed by another process' if args.listener else
             ', nothing subscribed outside the process'))

    # a run that left the enabled state (a fault: the safe state is less work) does not count
    def ok(w):
        return w['state'] == w['state_after'] == 'enabled'

    first = next(iter(trees))
    for name, ws in runs.items():
        good = [w['cpu_us_per_tick'] for w in ws if ok(w)]
        line = (f'  {name}: {statistics.median(good):.1f} us CPU per tick' if good
                else f'  {name}: no run stayed enabled')
        if len(good) < len(ws):
            line += f' ({len(ws) - len(good)} of {len(ws)} runs left out: not enabled throughout)'
        if name != first:
            ratios = [w['cpu_us_per_tick'] / f['cpu_us_per_tick']
                      for w, f in zip(ws, runs[first]) if ok(w) and ok(f)]
            if ratios:
                line += (f'; / {first}\'s in the same round: median '
                         f'{statistics.median(ratios):.3f} ('
                         + ', '.join(f'{x:.3f}' for x in ratios) + ')')
        print(line)
    return 0


if __name__ == '__main__':
    sys.exit(main())
