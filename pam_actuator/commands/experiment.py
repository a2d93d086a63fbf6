# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""``pam-actuator experiment SCENARIO``: a closed loop on the twin without ROS, with metrics."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..core.files import atomic_output
from ..core.params import CONTROLLER_TYPES
from ..core.metrics import TRACKED_NRMSE
from ..errors import UsageError
from ..sim.experiment import LOG_KEYS, column_unit, run_scenario
from ..sim.robustness import default_jobs, robustness
from ..sim.scenarios import BUILTIN, get_scenario
from .common import (add_controller_option, add_output_options, add_quiet_option,
                     add_settings_options, check_plot_path, check_writable,
                     command_line_overrides, fmt,
                     metrics_for_json, progress_bar, settings_from_args, write_json)
from .setpoint import check_profile

#: Metrics shown in the table, in order.
TABLE_KEYS = ('torque_rmse', 'torque_nrmse', 'torque_lag_ms', 'stiffness_rmse',
              'stiffness_nrmse', 'stiffness_true_rmse', 'stiffness_measured_rmse',
              'stiffness_measured_nrmse', 'force_a_nrmse', 'saturation_fraction',
              'stable', 'hit_end_stop')


def add_parser(sub) -> None:
    """Register the subcommand."""
    p = sub.add_parser('experiment', help='run a scenario on the twin offline and print metrics',
                       description='Run a closed-loop scenario on the simulated twin (no ROS) '
                       'and print the tracking metrics. Built-in scenarios: '
                       + ', '.join(BUILTIN) + '; or a scenario YAML file.')
    p.add_argument('scenario', metavar='SCENARIO', help='built-in name or YAML file')
    add_controller_option(p)
    add_settings_options(p)
    add_output_options(p, json='the metrics', plot='draw references against measurements')
    p.add_argument('--log', metavar='FILE',
                   help='write every logged column, one row per control period, to FILE.csv '
                   '(units on a first # line) or FILE.npz (with "columns" and "units"); with '
                   '--compare one file per controller, FILE_<controller>.csv')
    p.add_argument('--compare', action='store_true',
                   help='run all four controllers and print one table')
    p.add_argument('--clip-setpoints', action='store_true',
                   help='run a profile that leaves the limits (limits.torque_max_nm, '
                   'limits.stiffness_*): the allocator clips it, and the saturation report '
                   'says how much (default: refuse it, as setpoint does)')
    p.add_argument('--robustness', metavar='N', type=_seeds,
                   help='run the scenario on N twin seeds (twin.seed, twin.seed + 1, ...) and '
                   'once on the hard twin (slower valve, longer delay, wider spread, twice the '
                   'noise; docs/experiments.md) and print min / median / max of every metric')
    p.add_argument('--jobs', metavar='J', type=_jobs,
                   help='with --robustness: worker processes (default: one per CPU)')
    add_quiet_option(p)
    p.set_defaults(run=run)


def _positive(what: str, text: str, top: int) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if not 1 <= n <= top:
        raise argparse.ArgumentTypeError(f'{what} {text!r}: must be a whole number from 1 to '
                                         f'{top}')
    return n


def _seeds(text: str) -> int:
    return _positive('--robustness', text, 1000)


def _jobs(text: str) -> int:
    return _positive('--jobs', text, 64)


def run(args: argparse.Namespace) -> int:
    """Run the experiment(s); outputs are written only after every run has succeeded."""
    scenario = get_scenario(args.scenario)
    extra = {'controller.type': args.controller} if args.controller else {}
    settings = settings_from_args(args, extra, dict(scenario.overrides),
                                  f'scenario {scenario.name}\'s set:')
    overrides = command_line_overrides(args, extra)
    for message in check_profile(scenario, settings, played=False, clip=args.clip_setpoints):
        print(f'warning: {message}; clipped by the allocator (--clip-setpoints)',
              file=sys.stderr)
    if args.robustness:
        return _run_robustness(args, scenario, settings, overrides)
    if args.jobs:
        raise UsageError('--jobs: only with --robustness N')
    check_writable(args.json, '--json')
    check_plot_path(args.plot)
    check_writable(args.log, '--log')
    if args.log and Path(args.log).suffix not in LOG_FORMATS:
        raise UsageError(f'--log {args.log}: must end in {" or ".join(LOG_FORMATS)}')
    controllers = CONTROLLER_TYPES if args.compare else (settings['controller.type'],)
    results = {}
    for name in controllers:
        results[name] = run_scenario(scenario, settings,
                                     progress=progress_bar(f'{scenario.name} {name}', args.quiet),
                                     overrides=dict(overrides, **{'controller.type': name}))
    print(f'scenario {scenario.name}: {scenario.description}'.rstrip(': '))
    rate = settings['controller.rate_hz']
    print(f'twin, {rate:g} Hz control, {scenario.duration_s:g} s, metrics after '
          f'{scenario.settle_s:g} s')
    if args.compare:
        _compare_table(results)
        _ratio(results)
    else:
        _metrics_table(next(iter(results.values())).metrics)
    for name, r in results.items():
        _warnings(r, name if args.compare else '')
    if args.json:
        data = ({k: metrics_for_json(r.metrics) for k, r in results.items()} if args.compare
                else metrics_for_json(next(iter(results.values())).metrics))
        data = dict(data, scenario=scenario.name) if not args.compare else {
            'scenario': scenario.name, 'controllers': data}
        write_json(args.json, data)
        print(f'metrics written to {args.json}')
    if args.log:
        for name, r in results.items():
            path = Path(args.log)
            if args.compare:
                path = path.with_name(f'{path.stem}_{name}{path.suffix}')
            write_log(path, r.log)
            print(f'log written to {path}')
    if args.plot:
        from ..plotting import plot_result
        plot_result(next(iter(results.values())) if not args.compare
                    else results['passivity'], args.plot)
        print(f'plot written to {args.plot}')
    return 0


def _run_robustness(args: argparse.Namespace, scenario, settings, overrides) -> int:
    """``--robustness N``: the scenario over N seeds and on the hard twin, one table."""
    if args.compare:
        raise UsageError('--compare with --robustness: one controller at a time '
                         '(--controller NAME)')
    for option, given in (('--log', args.log), ('--plot', args.plot)):
        if given:
            raise UsageError(f'{option} with --robustness: it is one run\'s output; run the '
                             'seed of interest alone (--set twin.seed=S)')
    check_writable(args.json, '--json')
    r = robustness(scenario, settings, args.robustness, overrides,
                   jobs=args.jobs or default_jobs(),
                   progress=progress_bar(f'{scenario.name} robustness', args.quiet))
    print(f'scenario {scenario.name}: {scenario.description}'.rstrip(': '))
    print(f'{r.controller} on twin seeds {r.seeds[0]}..{r.seeds[-1]} ({len(r.seeds)} seeds) '
          f'and on the hard twin at seed {r.seeds[0]}: '
          + ', '.join(f'{k} = {v:g}' for k, v in r.hard_overrides.items()))
    _robustness_table(r.summary)
    if args.json:
        write_json(args.json, {
            'scenario': r.scenario, 'controller': r.controller, 'seeds': r.seeds,
            'summary': r.summary, 'hard_twin': r.hard_overrides,
            'per_seed': {str(s): metrics_for_json(m) for s, m in r.per_seed.items()},
            'hard': metrics_for_json(r.hard)})
        print(f'metrics written to {args.json}')
    return 0


def _robustness_table(summary: dict) -> None:
    keys = [k for k in TABLE_KEYS if k in summary]
    width = max(len(k) for k in keys)
    print(f'  {"metric":<{width}}  {"min":>9}  {"median":>9}  {"max":>9}  {"worst seed":>10}  '
          f'{"hard twin":>9}  {"hard/first":>10}')
    for key in keys:
        row = summary[key]
        if 'true_seeds' in row:
            seeds = f'{row["true_seeds"]} of {row["of"]} seeds'
            print(f'  {key:<{width}}  {seeds:>31}  {"":>10}  {_cell(key, row.get("hard")):>9}')
            continue
        print(f'  {key:<{width}}  {fmt(row.get("min")):>9}  {fmt(row.get("median")):>9}  '
              f'{fmt(row.get("max")):>9}  {fmt(row.get("worst_seed")):>10}  '
              f'{fmt(row.get("hard")):>9}  {fmt(row.get("hard_ratio"), 3):>10}')


#: The --log formats by suffix.
LOG_FORMATS = ('.csv', '.npz')


def write_log(path: Path, log: dict) -> None:
    """Write a run's log (:data:`pam_actuator.sim.experiment.LOG_KEYS`): CSV with a ``# units:``
    line before the header (``pandas.read_csv(path, comment='#')``), or NPZ with the columns
    by name and the arrays ``columns`` and ``units``."""
    import numpy as np

    names = [k for k in LOG_KEYS if k in log]
    units = [column_unit(k) for k in names]
    if path.suffix == '.npz':
        with atomic_output(path, '--log', UsageError, binary=True) as f:
            np.savez_compressed(f, columns=np.array(names), units=np.array(units),
                                **{k: np.asarray(log[k]) for k in names})
        return
    table = np.column_stack([np.asarray(log[k], float) for k in names])
    with atomic_output(path, '--log', UsageError) as f:
        f.write('# units: ' + ','.join(units) + '\n' + ','.join(names) + '\n')
        np.savetxt(f, table, delimiter=',', fmt='%.17g')


def _cell(key: str, value) -> str:
    """A table cell; a flag in capitals when it is the bad news (stable NO, hit_end_stop YES)."""
    if key == 'hit_end_stop' and isinstance(value, bool):
        return 'YES' if value else 'no'
    return fmt(value)


def _warnings(result, controller: str) -> None:
    """A warning line on stderr for each thing the numbers alone would hide."""
    m, who = result.metrics, f' ({controller})' if controller else ''
    clipped = [f'{what} {100 * r["fraction"]:.3g} % of the samples (worst '
               f'{r["worst_excess"]:.4g} {r["unit"]} beyond)'
               for what, r in m.get('saturation', {}).items() if r['fraction'] > 0.0]
    if clipped:
        print(f'warning{who}: saturated: ' + '; '.join(clipped), file=sys.stderr)
    if m.get('hit_end_stop'):
        print(f'warning{who}: the link touched its end stops (|theta| > twin.joint_limit_rad = '
              f'{result.settings["twin.joint_limit_rad"]:g} rad) in '
              f'{100 * m["end_stop_fraction"]:.3g} % of the samples', file=sys.stderr)


def _metrics_table(m: dict) -> None:
    width = max(len(k) for k in TABLE_KEYS)
    for key in TABLE_KEYS:
        if key in m:
            why = f'  ({m[key + "_reason"]})' if m[key] is None and key + '_reason' in m else ''
            print(f'  {key:<{width}}  {_cell(key, m[key])}{why}')
    for what, unit in (('torque', 'N m'), ('stiffness', 'N m/rad')):
        if m.get(f'{what}_steps'):
            _steps_table(what, unit, m[f'{what}_steps'])
    if 'posture_drift_rad' in m:
        print(f'  {"posture_drift_rad":<{width}}  {fmt(m["posture_drift_rad"])}')
        for h in m['posture_holds']:
            print(f'    hold {h["start_s"]:5.1f}-{h["end_s"]:5.1f} s at {h["angle_rad"]:+.3f} rad:'
                  f' drift {h["drift_rad"]:.4f} rad')
    if 'bandwidth' in m:
        _bandwidth_table(m)


def _bandwidth_table(m: dict) -> None:
    rows = m['bandwidth']['response']
    print('  torque frequency response (measured / reference):')
    print('    f [Hz]   gain [dB]   phase [deg]    NRMSE   stable')
    for row in rows:
        print(f'    {row["frequency_hz"]:6.2f}   {row["gain_db"]:9.2f}   '
              f'{row["phase_deg"]:11.1f}   {fmt(row["nrmse"], 3):>6}   {fmt(row["stable"]):>6}')
    top = f'above {rows[-1]["frequency_hz"]:.3g} Hz' if rows else '-'

    def at(key: str) -> str:
        value, why = m[key], m.get(f'{key}_reason', '')
        if value is not None:
            return f'{value:.3g} Hz'
        return f'- ({why})' if why.startswith('non-finite') else top

    print(f'  torque -3 dB frequency: {at("torque_minus3db_hz")}; peak '
          f'{m["torque_peak_db"]:+.2f} dB at {m["torque_peak_hz"]:.3g} Hz; NRMSE above '
          f'{TRACKED_NRMSE:g} from {at("torque_nrmse_0p1_hz")}')


#: Columns of the --compare tables, in order; those that no controller has a value for are
#: left out (a constant reference has no NRMSE and no lag, but an RMSE), the step metrics'
#: table is there only for a profile with steps.
COMPARE_KEYS = ('torque_rmse', 'torque_nrmse', 'torque_lag_ms', 'stiffness_rmse',
                'stiffness_nrmse', 'force_a_nrmse', 'stable', 'hit_end_stop')
COMPARE_STEP_KEYS = tuple(f'{what}_{key}' for what in ('torque', 'stiffness')
                          for key in ('rise_ms', 'overshoot_pct', 'settling_ms',
                                      'steady_state_error'))


def _steps_table(what: str, unit: str, steps: list[dict]) -> None:
    print(f'  {what} steps ({unit}; rise 10-90 %, settling to 2 %):')
    print('    at [s]   from -> to           rise [ms]  overshoot [%]  settling [ms]  '
          'steady-state error')
    for s in steps:
        print(f'    {s["time_s"]:6.3f}   {s["from"]:7.4g} -> {s["to"]:<7.4g}  '
              f'{fmt(s["rise_ms"]):>9}  {fmt(s["overshoot_pct"]):>13}  '
              f'{fmt(s["settling_ms"]):>13}  {fmt(s["steady_state_error"]):>18}')


def _compare_table(results: dict) -> None:
    for keys in (COMPARE_KEYS, COMPARE_STEP_KEYS):
        present = [c for c in keys if any(c in r.metrics for r in results.values())]
        if present:
            _columns(results, present)


def _columns(results: dict, present: list[str]) -> None:
    """One row per controller; the columns that none has a value for named below."""
    cols = [c for c in present if any(r.metrics[c] is not None for r in results.values())]
    print(f'  {"controller":<10}  ' + '  '.join(f'{c:>{len(c)}}' for c in cols))
    for name, r in results.items():
        print(f'  {name:<10}  ' + '  '.join(f'{_cell(c, r.metrics[c]):>{len(c)}}' for c in cols))
    first = next(iter(results.values())).metrics
    for c in present:
        if c not in cols:
            print(f'  {c}: {first.get(c + "_reason", "undefined")} (every controller)')


def _ratio(results: dict) -> None:
    p, ff = results['passivity'].metrics, results['pid_ff'].metrics
    if p['torque_nrmse'] and ff['torque_nrmse']:
        print(f'  passivity / pid_ff torque_nrmse: {p["torque_nrmse"] / ff["torque_nrmse"]:.3f}')
