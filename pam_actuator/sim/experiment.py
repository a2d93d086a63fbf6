# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""The closed loop on the twin without ROS: allocator, two force controllers, twin.

Per control period (the same order as the node suite in lockstep mode):

1. the twin's sensors are read (angle, load cells, pressures);
2. the joint velocity is estimated by a filtered differentiator of the angle;
3. the allocator turns the torque and stiffness references into force references at the
   measured angle (eq. 16-20);
4. each force controller computes its pressure command (eq. 28, or a baseline);
5. the twin applies the commands for one period.

The controller and allocator objects are the very ones the ROS nodes wrap.  What the loop only
observes (the stiffness estimate of eq. 6 from the measured pressures, as the allocator node
publishes it; the twin's true stiffness; the torques) feeds nothing back, so
:func:`run_scenario` computes it after the loop, over the whole log at once, with the same
functions.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np

from ..core.allocator import Allocator
from ..core.controllers import ControllerConfig, ForceController
from ..core.filters import Differentiator
from ..core.metrics import frequency_response, is_stable, saturation, scenario_metrics
from ..core.params import Settings, layered
from ..core.probe import StiffnessLoop, fit_stiffness, on_grid
from .scenarios import Scenario
from .twin import Twin, gravity_moment_kgm

__all__ = ['ClosedLoop', 'Result', 'run_scenario', 'gravity_torque', 'end_stop_contact',
           'twin_probe_hz', 'HAND_STIFFNESS_NM_PER_RAD', 'LOG_KEYS', 'SATURATION_KEYS',
           'column_unit']

#: The experimenter's hand in the gravity test: a stiff PD pull toward the commanded posture.
HAND_STIFFNESS_NM_PER_RAD = 150.0
HAND_DAMPING_NMS_PER_RAD = 15.0

#: What the allocator and the controllers did with the references, period by period: the
#: torque and stiffness the force references realise, the feasible stiffness interval, and
#: which limit clipped (the saturation report, :func:`pam_actuator.core.metrics.saturation`).
SATURATION_KEYS = ('torque_realised_nm', 'stiffness_realised_nm_per_rad',
                   'stiffness_feasible_min_nm_per_rad', 'stiffness_feasible_max_nm_per_rad',
                   'torque_clipped', 'stiffness_clipped', 'degenerate', 'model_range_clipped',
                   'pressure_clipped_a', 'pressure_clipped_b', 'pressure_cmd_unclamped_a_pa',
                   'pressure_cmd_unclamped_b_pa')
_FLAGS = ('saturated', 'torque_clipped', 'stiffness_clipped', 'degenerate',
          'model_range_clipped', 'pressure_clipped_a', 'pressure_clipped_b')

#: The log's columns (the names of a bag's log, tools.baglog, where the two overlap).
LOG_KEYS = ('time_s', 'torque_ref_nm', 'torque_nm', 'stiffness_ref_nm_per_rad',
            'stiffness_est_nm_per_rad', 'stiffness_true_nm_per_rad',
            'stiffness_measured_nm_per_rad', 'force_ref_a_n',
            'force_a_n', 'force_ref_b_n', 'force_b_n', 'pressure_a_pa', 'pressure_b_pa',
            'pressure_cmd_a_pa', 'pressure_cmd_b_pa', 'theta_rad', 'theta_true_rad',
            'torque_true_nm', 'external_torque_nm', 'saturated', *SATURATION_KEYS)


def column_unit(name: str) -> str:
    """The unit of a log column, from its name's suffix ('1' for a 0/1 flag)."""
    for suffix, unit in (('_nm_per_rad', 'N m/rad'), ('_nm', 'N m'), ('_pa', 'Pa'),
                         ('_n', 'N'), ('_rad', 'rad'), ('_s', 's')):
        if name.endswith(suffix):
            return unit
    return '1'


def gravity_torque(settings: Settings, theta_rad: float) -> float:
    """Torque (N m) that holds the link and tip mass at ``theta_rad`` against gravity."""
    s = settings.section('twin')
    moment = gravity_moment_kgm(s['link_mass_kg'], s['link_length_m'], s['tip_mass_kg'])
    return moment * s['gravity_mps2'] * math.cos(theta_rad - s['horizontal_angle_rad'])


def twin_probe_hz(settings) -> float | None:
    """The twin's stiffness probe's frequency, Hz, when the settings run it (a locked link
    and an amplitude above 0), else None."""
    probed = (settings['twin.link_locked']
              and settings['twin.stiffness_probe_amplitude_rad'] > 0.0)
    return settings['twin.stiffness_probe_frequency_hz'] if probed else None


class ClosedLoop:
    """One joint's control loop around a twin.

    Parameters
    ----------
    settings : Settings
        All parameters (controller, model, limits, twin).
    """

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.twin = Twin.from_settings(settings)
        self.allocator = Allocator.from_settings(settings)
        # The controllers share the allocator's models of the muscles (the same constants from
        # the same settings), and take the terms the allocator has just evaluated at the same
        # (L, L') instead of evaluating eq. (1)-(15) again.
        config = ControllerConfig.from_settings(settings)
        self.controller_a = ForceController(config, self.allocator.model_a)
        self.controller_b = ForceController(config, self.allocator.model_b)
        self.dt_s = 1.0 / settings['controller.rate_hz']
        self.velocity = Differentiator(settings['controller.rate_filter_s'], self.dt_s)
        self.geometry = self.allocator.geometry
        #: the slow outer loop on the probe's measured stiffness (``probe.stiffness_loop_s``)
        self.stiffness_loop = None
        tau = settings['probe.stiffness_loop_s']
        if tau > 0.0:
            if twin_probe_hz(settings) is None:
                raise ValueError(f'probe.stiffness_loop_s = {tau!r}: the loop needs the '
                                 'stiffness probe (twin.link_locked and '
                                 'twin.stiffness_probe_amplitude_rad > 0)')
            self.stiffness_loop = StiffnessLoop(
                settings['twin.stiffness_probe_frequency_hz'], self.dt_s, tau,
                settings['probe.stiffness_loop_limit_nm_per_rad'])

    def start(self, torque_ref_nm: float, stiffness_ref_nm_per_rad: float) -> None:
        """Reset the twin, at rest, to the pressures that realise the first references (N m,
        N m/rad): a run starts from equilibrium."""
        self.twin.reset(*_initial_pressures(self, torque_ref_nm, stiffness_ref_nm_per_rad))

    def step(self, torque_ref_nm: float, stiffness_ref_nm_per_rad: float) -> tuple:
        """One period; returns (measurement, allocation, output a, output b)."""
        m = self.twin.read()
        self.allocator.observe(m.force_a_n, m.force_b_n, m.pressure_a_pa, m.pressure_b_pa)
        theta_rate = self.velocity.step(m.theta_rad)
        stiffness = stiffness_ref_nm_per_rad
        if self.stiffness_loop is not None:
            stiffness += self.stiffness_loop.step(
                m.theta_rad, self.geometry.torque(m.force_a_n, m.force_b_n),
                stiffness_ref_nm_per_rad)
        alloc = self.allocator.step(torque_ref_nm, stiffness, m.theta_rad, theta_rate)
        la, lb = self.geometry.lengths(m.theta_rad)
        ra, rb = self.geometry.rates(theta_rate)
        terms_a, terms_b = self.allocator.muscle_terms
        out_a = self.controller_a.step(alloc.force_a_n, m.force_a_n, m.pressure_a_pa, la, ra,
                                       terms_a)
        out_b = self.controller_b.step(alloc.force_b_n, m.force_b_n, m.pressure_b_pa, lb, rb,
                                       terms_b)
        self.twin.step(out_a.pressure_cmd_pa, out_b.pressure_cmd_pa)
        return m, alloc, out_a, out_b


@dataclass
class Result:
    """Log (arrays by name, SI), metrics and the settings of one run."""

    scenario: Scenario
    settings: Settings
    log: dict[str, np.ndarray]
    metrics: dict[str, Any]


def _initial_pressures(loop: ClosedLoop, torque_nm: float,
                       stiffness: float) -> tuple[float, float]:
    """Pressures that realise the first references, so a run starts from equilibrium."""
    theta = loop.twin.theta_rad
    a = loop.allocator.step(torque_nm, stiffness, theta, 0.0)
    return a.pressure_a_pa, a.pressure_b_pa


def run_scenario(scenario: Scenario, settings: Settings | None = None,
                 progress: Callable[[float], None] | None = None,
                 overrides: Mapping[str, Any] | None = None) -> Result:
    """Run a scenario on the twin and compute its metrics.

    Parameters
    ----------
    scenario : Scenario
    settings : Settings, optional
        Base settings (defaults and parameter files); the scenario's ``set:`` is applied on
        top, then ``overrides``.
    progress : callable, optional
        Called with the fraction done, now and then.
    overrides : mapping, optional
        Parameters that beat the scenario's own (the command line's ``--set``), by
        :func:`pam_actuator.core.params.layered`.
    """
    settings = layered(settings or Settings(), scenario.overrides, overrides)
    loop = ClosedLoop(settings)
    dt = loop.dt_s
    n = int(round(scenario.duration_s / dt))
    torque_ref, stiffness_ref = scenario.references(np.arange(n) * dt)
    gravity = scenario.torque_source == 'gravity'
    loop.start(gravity_torque(settings, loop.twin.theta_rad) if gravity else float(torque_ref[0]),
               float(stiffness_ref[0]))
    rows = _run_loop(loop, scenario, torque_ref, stiffness_ref, progress)
    log = _log_from_rows(rows, loop)
    if progress is not None:
        progress(1.0)
    probe_hz = (settings['twin.stiffness_probe_frequency_hz'],
                ) if 'stiffness_measured_nm_per_rad' in log else ()
    metrics = scenario_metrics(log, scenario.settle_s, dt, probe_hz)
    if scenario.bandwidth:
        metrics.update(_bandwidth_metrics(log, scenario.bandwidth, dt))
    if scenario.hand:
        metrics.update(posture_drift(log, scenario))
    metrics.update(end_stop_contact(log, settings))
    metrics['saturation'] = saturation(log, log['time_s'] >= scenario.settle_s,
                                       settings['limits.pressure_max_pa'],
                                       settings['limits.angle_max_rad'],
                                       settings['geometry.theta0_rad'])
    metrics['controller'] = settings['controller.type']
    metrics['rate_hz'] = settings['controller.rate_hz']
    return Result(scenario, settings, log, metrics)


def _run_loop(loop: ClosedLoop, scenario: Scenario, torque_ref: np.ndarray,
              stiffness_ref: np.ndarray,
              progress: Callable[[float], None] | None) -> np.ndarray:
    """The closed loop over the references, one row of :data:`_ROW_KEYS` per period.

    A gravity scenario's torque reference is the gravity torque at the measured angle, taken
    each period (the references' torque is not used).
    """
    twin, step, dt = loop.twin, loop.step, loop.dt_s
    hand = scenario.hand
    n = len(torque_ref)
    report_every = max(1, n // 50)
    if scenario.torque_source == 'gravity':
        tw = loop.settings.section('twin')
        hold_nm = (gravity_moment_kgm(tw['link_mass_kg'], tw['link_length_m'], tw['tip_mass_kg'])
                   * tw['gravity_mps2'])                 # gravity_torque() out of the loop
        horizontal_rad = tw['horizontal_angle_rad']
    else:
        hold_nm = None
    # The loop runs on plain floats and packs one row of doubles per period into a buffer
    # that becomes the log array without a copy: numpy scalars from indexing the reference
    # arrays would make every step's arithmetic numpy arithmetic, a row assignment into an
    # array costs more than the packing, and so does numpy's conversion of a list of tuples
    # (0.75 us per row of 19).  Same values, same results.
    torque_refs, stiffness_refs = torque_ref.tolist(), stiffness_ref.tolist()
    row = struct.Struct(f'{len(_ROW_KEYS)}d')
    rows = bytearray(row.size * n)
    pack, size, at = row.pack_into, row.size, 0
    for k in range(n):
        if hand:
            twin.external_torque_nm = _hand_torque(hand, k * dt, twin.theta_rad,
                                                   twin.theta_rate_rad_s)
        tr = torque_refs[k]
        if hold_nm is not None:
            tr = hold_nm * math.cos(twin.read_angle() - horizontal_rad)
        kr = stiffness_refs[k]
        m, alloc, oa, ob = step(tr, kr)
        # the twin's true state after the step, as truth() reports it
        true_pa, true_pb = twin.pressures_pa
        true_fa, true_fb = twin.forces_n
        pack(rows, at, m.time_s, tr, kr, alloc.force_a_n, m.force_a_n, alloc.force_b_n,
             m.force_b_n, m.pressure_a_pa, m.pressure_b_pa, oa.pressure_cmd_pa,
             ob.pressure_cmd_pa, m.theta_rad, twin.external_torque_nm,
             alloc.saturated or oa.saturated or ob.saturated,            # a bool packs as 0/1
             twin.theta_rad, true_pa, true_pb, true_fa, true_fb,
             alloc.torque_nm, alloc.stiffness_nm_per_rad, alloc.stiffness_min_nm_per_rad,
             alloc.stiffness_max_nm_per_rad, alloc.torque_clipped, alloc.stiffness_clipped,
             alloc.degenerate, alloc.input_clipped, oa.saturated, ob.saturated,
             oa.pressure_unclamped_pa, ob.pressure_unclamped_pa)
        at += size
        if progress is not None and k % report_every == 0:
            progress(k / n)
    return np.frombuffer(rows, dtype=float).reshape(n, len(_ROW_KEYS))


def _bandwidth_metrics(log: dict[str, np.ndarray], bw: Mapping[str, Any],
                       dt: float) -> dict[str, Any]:
    """A sweep's frequency response (gain, phase, NRMSE per window), its -3 dB point, peak and
    NRMSE crossing, and stability window by window (a sweep's error grows with frequency by
    design, so the run as a whole would not be judged fairly)."""
    t = log['time_s']
    response = frequency_response(t, log['torque_ref_nm'], log['torque_nm'], bw['windows'],
                                  bw['phase'])
    for row, (a, b, _) in zip(response['response'], bw['windows']):
        row['stable'] = is_stable(log, (t >= a) & (t < b), dt)
    out = {'bandwidth': response, 'torque_peak_db': response['peak_db'],
           'torque_peak_hz': response['peak_hz'],
           'stable': all(row['stable'] for row in response['response'])}
    for key in ('minus3db_hz', 'nrmse_0p1_hz'):
        out[f'torque_{key}'] = response[key]
        if f'{key}_reason' in response:
            out[f'torque_{key}_reason'] = response[f'{key}_reason']
    return out


#: Columns of the loop's per-period rows; the true_* ones are the twin's state after the step.
_ROW_KEYS = ('time_s', 'torque_ref_nm', 'stiffness_ref_nm_per_rad', 'force_ref_a_n',
             'force_a_n', 'force_ref_b_n', 'force_b_n', 'pressure_a_pa', 'pressure_b_pa',
             'pressure_cmd_a_pa', 'pressure_cmd_b_pa', 'theta_rad', 'external_torque_nm',
             'saturated', 'true_theta_rad', 'true_pressure_a_pa', 'true_pressure_b_pa',
             'true_force_a_n', 'true_force_b_n', *SATURATION_KEYS)


def _log_from_rows(rows: np.ndarray, loop: ClosedLoop) -> dict[str, np.ndarray]:
    """The log (:data:`LOG_KEYS`) from the loop's rows, the observed quantities computed over
    all samples at once (row k: the sample read before step k, the truth after it)."""
    cols = {key: rows[:, i] for i, key in enumerate(_ROW_KEYS)}
    twin = loop.twin
    cols.update({
        'torque_nm': loop.geometry.torque(cols['force_a_n'], cols['force_b_n']),          # eq. (4)
        'stiffness_est_nm_per_rad': loop.allocator.stiffness_estimate(               # eq. (6)
            cols['pressure_a_pa'], cols['pressure_b_pa'], cols['theta_rad']),
        # what truth() reports: the twin's own geometry and constants
        'stiffness_true_nm_per_rad': twin.intrinsic_stiffness(
            cols['true_theta_rad'], cols['true_pressure_a_pa'], cols['true_pressure_b_pa']),
        'torque_true_nm': twin.geometry.torque(cols['true_force_a_n'], cols['true_force_b_n']),
        'theta_true_rad': cols['true_theta_rad'],
    })
    # the stiffness probe: the measured torque's answer to the probe's angle sine (core.probe)
    c = twin.config
    if c.link_locked and c.stiffness_probe_amplitude_rad > 0.0:
        fit = fit_stiffness(cols['time_s'], cols['theta_rad'], cols['torque_nm'],
                            c.stiffness_probe_frequency_hz)
        cols['stiffness_measured_nm_per_rad'] = on_grid(fit, cols['time_s'])
    cols.update({key: cols[key] > 0.5 for key in _FLAGS})
    return {key: cols[key] for key in LOG_KEYS if key in cols}


def _hand_torque(hand, t: float, theta: float, theta_rate: float) -> float:
    for p in hand:
        if p.start_s <= t < p.end_s:
            x = (t - p.start_s) / (p.end_s - p.start_s)
            target = p.from_rad + x * (p.to_rad - p.from_rad)
            rate = (p.to_rad - p.from_rad) / (p.end_s - p.start_s)
            return (HAND_STIFFNESS_NM_PER_RAD * (target - theta)
                    + HAND_DAMPING_NMS_PER_RAD * (rate - theta_rate))
    return 0.0


def end_stop_contact(log: dict[str, np.ndarray], settings: Settings) -> dict[str, Any]:
    """Whether the free link touched the twin's end stops (``|theta| > twin.joint_limit_rad``,
    true angle) at any time of the run, and in what fraction of its samples; a locked link
    never does."""
    if settings['twin.link_locked']:
        return {'hit_end_stop': False, 'end_stop_fraction': 0.0}
    contact = np.abs(log['theta_true_rad']) > settings['twin.joint_limit_rad']
    return {'hit_end_stop': bool(contact.any()), 'end_stop_fraction': float(contact.mean())}


def posture_drift(log: dict[str, np.ndarray], scenario: Scenario,
                  release_s: float = 0.5) -> dict[str, Any]:
    """Largest angle change (rad) in each hold window, measured from ``release_s`` after the
    hand lets go (the hand's release transient is not drift)."""
    t, theta = log['time_s'], log['theta_rad']
    holds = []
    for a, b in scenario.hold_windows():
        sel = (t >= a + release_s) & (t < b)
        if sel.sum() < 2:
            continue
        seg = theta[sel]
        holds.append({'start_s': a, 'end_s': b, 'angle_rad': float(seg[0]),
                      'drift_rad': float(np.max(np.abs(seg - seg[0])))})
    return {'posture_holds': holds,
            'posture_drift_rad': max((h['drift_rad'] for h in holds), default=None)}
