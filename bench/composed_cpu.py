# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""The CPU one composed joint costs: ``bringup --composed``'s process at 500 Hz in real time.

One composition (``pam_actuator.nodes.composition``, twin driver, ``auto_enable``, default
parameters) runs alone for ``--seconds``; its process's CPU time (utime + stime from
``/proc/<pid>/stat``) over the window divided by the window is the CPU fraction of one core
that the joint costs (``composed_cpu_per_joint_500hz`` of ``pam-actuator bench``), beside
its deadline-miss fraction, as ``pam-actuator bench`` measures them (the same observer
subscribes the pressure commands, ``joint_states``, ``hardware_state`` and ``diagnostics``).

``--against DIR`` (repeatable) runs the composition of another source tree of the package
(its ``pam_actuator`` imported first through ``PYTHONPATH``, e.g. an export of another commit:
``git archive COMMIT | tar -x -C DIR``) in turn with this one, ``--rounds`` times
(A B A B ...), and prints the medians of each: CPU time per period is far less sensitive to
the machine's other load than deadline misses, but the windows alternate all the same.

    .venv/bin/python bench/composed_cpu.py [--rate-hz 500] [--seconds 10] [--rounds 3]
        [--against DIR] [--with KEY=VALUE] [--joints N] [--json FILE]

``--with KEY=VALUE`` (repeatable) runs this tree once more with a parameter of its hardware
interface set (``loop_pacing=deadline``, ``executor=single``), in turn with the rest.
``--joints N`` runs N compositions at once in each window (the figures are the means over
them, and the worst one's miss fraction beside).

Runs in a ROS domain of its own on this host only (as the bench does).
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

from pam_actuator.bench import ros


def _tree_of(pythonpath: str | None) -> str:
    """Where ``pam_actuator`` comes from with this PYTHONPATH (a check of the set-up)."""
    env = dict(os.environ)
    env.pop('PYTHONPATH', None)
    if pythonpath:
        env['PYTHONPATH'] = pythonpath
    out = subprocess.run([sys.executable, '-c', 'import pam_actuator, os; '
                          'print(os.path.dirname(os.path.dirname(pam_actuator.__file__)))'],
                         env=env, capture_output=True, text=True, check=True)
    return out.stdout.strip()


def one_window(rate_hz: float, seconds: float, pythonpath: str | None,
               hardware: dict | None = None, joints: int = 1) -> dict:
    """One composition alone: CPU fraction of one core, deadline misses, tick rate."""
    saved = os.environ.get('PYTHONPATH')
    try:
        os.environ.pop('PYTHONPATH', None)
        if pythonpath:
            os.environ['PYTHONPATH'] = pythonpath
        figures = ros.composed_cpu(seconds, rate_hz, hardware, joints)
    finally:
        os.environ.pop('PYTHONPATH', None)
        if saved is not None:
            os.environ['PYTHONPATH'] = saved
    return figures


def _value(text: str):
    """A ``--with`` value as YAML reads it (number, bool or string)."""
    import yaml

    return yaml.safe_load(text)


def main(argv: list[str] | None = None) -> int:
    """Run the windows in turn and print the medians."""
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--rate-hz', type=float, default=500.0)
    p.add_argument('--seconds', type=float, default=10.0, help='window per run, s')
    p.add_argument('--rounds', type=int, default=3)
    p.add_argument('--against', action='append', default=[], metavar='DIR',
                   help='another source tree of the package, run in turn with this one')
    p.add_argument('--with', dest='variants', action='append', default=[],
                   metavar='KEY=VALUE', help="this tree once more with a hardware interface "
                   "parameter (e.g. loop_pacing=deadline), run in turn with the others")
    p.add_argument('--joints', type=int, default=1,
                   help='compositions at once in each window (namespaces of their own); the '
                   'figures are the means over them, and the worst one\'s miss fraction')
    p.add_argument('--json', metavar='FILE', type=lambda f: Path(f).resolve(),
                   help='write every window')
    args = p.parse_args(argv)
    ros.prepare_environment()
    # name -> (PYTHONPATH or None, hardware interface parameters)
    runs: dict[str, tuple[str | None, dict]] = {'this': (None, {})}
    for d in args.against:
        runs[d] = (str(Path(d).resolve()), {})
    for v in args.variants:
        key, sep, text = v.partition('=')
        if not sep or not key:
            p.error(f'--with {v!r}: must be KEY=VALUE, a hardware interface parameter')
        runs[f'this, {key}={text}'] = (None, {key: _value(text)})
    # the children start in this directory, and ``python -m`` puts it first on sys.path:
    # away from any source tree, so that PYTHONPATH (or the installed package) decides
    os.chdir(tempfile.gettempdir())
    for name, (path, _) in runs.items():
        print(f'{name}: pam_actuator from {_tree_of(path)}', flush=True)
    with open('/proc/loadavg', encoding='ascii') as f:
        load0 = ' '.join(f.read().split()[:3])
    windows: dict[str, list[dict]] = {name: [] for name in runs}
    for r in range(args.rounds):
        for name, (path, hardware) in runs.items():
            w = one_window(args.rate_hz, args.seconds, path, hardware, args.joints)
            windows[name].append(w)
            print(f'round {r + 1} {name}: ' + ', '.join(
                f'{k} {v:.4g}' if isinstance(v, float) else f'{k} {v}'
                for k, v in w.items()), flush=True)
    with open('/proc/loadavg', encoding='ascii') as f:
        load1 = ' '.join(f.read().split()[:3])
    print(f'load average (1, 5, 15 min) {load0} at the start, {load1} at the end')
    print(f'medians of {args.rounds} windows of {args.seconds:g} s at {args.rate_hz:g} Hz, '
          f'in turn; {args.joints} composition(s) at once')
    keys = ('cpu_per_joint', 'cpu_us_per_tick', 'deadline_miss_fraction', 'tick_rate_hz')
    if args.joints > 1:
        keys += ('worst_deadline_miss_fraction',)
    width = max(len(n) for n in runs)
    print(f'  {"run":<{width}} ' + ' '.join(f'{k:>22}' for k in keys))
    for name, ws in windows.items():
        cells = []
        for k in keys:
            vals = [w[k] for w in ws if w.get(k) is not None]
            n = max(22, len(k))
            cells.append(f'{statistics.median(vals):{n}.4g}' if vals else f'{"-":>{n}}')
        print(f'  {name:<{width}} ' + ' '.join(cells))
    # each round's runs are neighbours in time: their ratio drifts less than the medians
    first = next(iter(runs))
    for name, ws in windows.items():
        if name == first:
            continue
        ratios = [w['cpu_us_per_tick'] / f['cpu_us_per_tick'] for w, f in zip(ws, windows[first])
                  if w.get('cpu_us_per_tick') and f.get('cpu_us_per_tick')]
        if ratios:
            print(f'  {name}: cpu_us_per_tick / {first}\'s in the same round, median '
                  f'{statistics.median(ratios):.3f} (rounds: '
                  + ', '.join(f'{x:.3f}' for x in ratios) + ')')
    if args.json:
        Path(args.json).write_text(json.dumps({'load_average': [load0, load1],
                                               'windows': windows}, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
