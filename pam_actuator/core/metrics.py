# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Tracking metrics (docs/experiments.md): RMSE, NRMSE, lag, stability; bandwidth analysis.

* RMSE is in the signal's unit.
* NRMSE = RMSE / (half the reference's peak-to-peak range); ``None`` for a constant reference.
* A ``None`` metric has a ``<key>_reason`` beside it: undefined (a constant reference, no
  samples) or non-finite (a NaN or infinite signal).
* Lag = the shift of the measurement (ms, positive = measurement behind) that maximises its
  cross-correlation with the reference, searched within +-250 ms and within half a period of
  the reference's dominant frequency; ``None`` for a constant reference.
All over the samples after the scenario's settling time.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ['tracking', 'lag_ms', 'dominant_frequency_hz', 'sine_response', 'bandwidth_analysis',
           'scenario_metrics', 'find_steps', 'step_response', 'step_metrics', 'saturation',
           'phase_response', 'frequency_response', 'stepped_windows', 'first_crossing',
           'rmse_nrmse', 'TRACKED_NRMSE']


def dominant_frequency_hz(reference: np.ndarray, dt_s: float) -> float:
    """Frequency (Hz) of the largest line of ``reference``'s spectrum, DC excluded; the
    lowest non-zero bin, 1/(n dt), for a reference without one (a step)."""
    ref = np.asarray(reference, float)
    spectrum = np.abs(np.fft.rfft(ref - ref.mean()))
    if spectrum.size < 2:
        return 0.0
    return float(np.fft.rfftfreq(ref.size, dt_s)[1 + int(np.argmax(spectrum[1:]))])


def lag_ms(reference: np.ndarray, measured: np.ndarray, dt_s: float,
           max_lag_s: float = 0.25) -> float | None:
    """Shift (ms) that best aligns ``measured`` with ``reference`` by cross-correlation.

    The shift is searched within ``max_lag_s`` and within half a period of the reference's
    dominant frequency: a window of several periods holds a correlation peak per period, and
    the largest of them can be whole periods away from the true delay.  A delay of more than
    half a period cannot be told from one less by one period.
    """
    ref = np.asarray(reference, float) - np.mean(reference)
    mea = np.asarray(measured, float) - np.mean(measured)
    if np.ptp(ref) == 0.0 or ref.size < 3:
        return None
    n = ref.size
    half_period_s = 0.5 / max(dominant_frequency_hz(ref, dt_s), 1e-12)
    max_k = int(min(max_lag_s / dt_s, half_period_s / dt_s, n // 2))
    # FFT correlation: O(n log n); np.correlate is O(n^2) and cost as much as the run itself.
    # scipy.signal is imported here: it takes a second to load, which every command (and
    # --help) would pay for at start
    from scipy import signal

    corr = signal.correlate(mea, ref, mode='full', method='fft')[n - 1 - max_k:n + max_k]
    # correlation coefficient of each overlap: the raw sum shrinks with |k| (biasing the peak
    # toward 0) and its edges ripple; normalising by the overlap's energies removes both
    k = np.arange(-max_k, max_k + 1)
    cr = np.concatenate(([0.0], np.cumsum(ref * ref)))
    cm = np.concatenate(([0.0], np.cumsum(mea * mea)))
    e_ref = np.where(k >= 0, cr[n - np.maximum(k, 0)], cr[n] - cr[np.maximum(-k, 0)])
    e_mea = np.where(k >= 0, cm[n] - cm[np.maximum(k, 0)], cm[n - np.maximum(-k, 0)])
    corr = corr / np.sqrt(np.maximum(e_ref * e_mea, 1e-300))
    k = int(np.argmax(corr)) - max_k
    # parabolic refinement around the peak for sub-sample resolution
    frac = 0.0
    if 0 < k + max_k < corr.size - 1:
        y0, y1, y2 = corr[k + max_k - 1:k + max_k + 2]
        denom = y0 - 2 * y1 + y2
        if denom != 0.0:
            frac = 0.5 * (y0 - y2) / denom
    return float((k + frac) * dt_s * 1000.0)


#: Why a metric is ``None`` (written as ``<key>_reason`` beside it, docs/experiments.md).
CONSTANT_REFERENCE = 'undefined: the reference is constant'
NON_FINITE = 'non-finite: a logged signal is NaN or infinite'
NO_SAMPLES = 'undefined: no samples after the settling time'


def rmse_nrmse(reference: np.ndarray, measured: np.ndarray) -> tuple[float, float | None]:
    """RMSE of ``measured`` against ``reference`` (their unit), and the NRMSE: the RMSE over
    the reference's half peak-to-peak range (None for a constant reference)."""
    rmse = float(np.sqrt(np.mean((measured - reference) ** 2)))
    half_range = 0.5 * float(np.ptp(reference))
    return rmse, (rmse / half_range if half_range > 1e-12 else None)


def tracking(reference: np.ndarray, measured: np.ndarray, dt_s: float) -> dict[str, Any]:
    """rmse, nrmse and lag_ms of ``measured`` against ``reference``; ``reasons`` holds why
    each ``None`` one is (:data:`CONSTANT_REFERENCE`, :data:`NON_FINITE`, :data:`NO_SAMPLES`).
    """
    ref = np.asarray(reference, float)
    mea = np.asarray(measured, float)
    if ref.size == 0 or not (np.all(np.isfinite(ref)) and np.all(np.isfinite(mea))):
        why = NO_SAMPLES if ref.size == 0 else NON_FINITE
        return {'rmse': None, 'nrmse': None, 'lag_ms': None,
                'reasons': dict.fromkeys(('rmse', 'nrmse', 'lag_ms'), why)}
    rmse, nrmse = rmse_nrmse(ref, mea)
    out = {'rmse': rmse, 'nrmse': nrmse, 'lag_ms': lag_ms(ref, mea, dt_s)}
    out['reasons'] = {k: CONSTANT_REFERENCE for k in ('nrmse', 'lag_ms') if out[k] is None}
    return out


def _reasons(out: dict[str, Any], prefix: str, result: dict[str, Any]) -> None:
    """``<prefix>_<key>_reason`` in ``out`` for each ``None`` metric of a :func:`tracking`."""
    for key, why in result['reasons'].items():
        out[f'{prefix}_{key}_reason'] = why


def sine_response(t: np.ndarray, reference: np.ndarray, measured: np.ndarray,
                  frequency_hz: float) -> tuple[float, float]:
    """Gain and phase (deg) of ``measured`` relative to ``reference`` at one frequency.

    Least-squares fit of ``a sin + b cos + c`` to each signal.
    """
    w = 2.0 * np.pi * frequency_hz
    return phase_response(reference, measured, w * t)


def phase_response(reference: np.ndarray, measured: np.ndarray,
                   phase_rad: np.ndarray) -> tuple[float, float]:
    """Gain and phase (deg) of ``measured`` relative to ``reference``, both fitted by
    ``a sin(phase) + b cos(phase) + c`` (least squares): a sine's ``2 pi f t``, or a chirp's
    own phase, whose frequency changes slowly within the window."""
    x = np.column_stack([np.sin(phase_rad), np.cos(phase_rad), np.ones_like(phase_rad)])
    cr, *_ = np.linalg.lstsq(x, reference, rcond=None)
    cm, *_ = np.linalg.lstsq(x, measured, rcond=None)
    zr, zm = complex(cr[0], cr[1]), complex(cm[0], cm[1])
    h = zm / zr
    return abs(h), math.degrees(math.atan2(h.imag, h.real))


#: NRMSE above which a frequency is not tracked any more (the frequency response table).
TRACKED_NRMSE = 0.10


def frequency_response(t: np.ndarray, reference: np.ndarray, measured: np.ndarray,
                       windows: Sequence[tuple[float, float, float]],
                       phase: Any = None) -> dict[str, Any]:
    """Gain (dB), phase (deg) and NRMSE per window of a sweep, and its summary.

    ``windows``: ``(start_s, end_s, frequency_hz)``, one per dwell of a stepped sine or per
    stretch of a chirp; ``phase(t, frequency_hz)`` gives the reference's phase (rad), by
    default ``2 pi f t``.  The summary: ``minus3db_hz``, the first -3 dB crossing
    (interpolated in log frequency; the lowest frequency if it starts below; ``None`` if the
    gain never falls below -3 dB), ``peak_db`` and ``peak_hz``, the largest gain, and
    ``nrmse_0p1_hz``, where the NRMSE first exceeds :data:`TRACKED_NRMSE` (the same way);
    a ``None`` crossing has a ``<key>_reason`` beside it.
    """
    rows = []
    for a, b, f in windows:
        sel = (t >= a) & (t < b)
        ref, mea = reference[sel], measured[sel]
        gain, deg = (sine_response(t[sel], ref, mea, f) if phase is None
                     else phase_response(ref, mea, phase(t[sel], f)))
        rows.append({'frequency_hz': float(f), 'gain_db': 20 * math.log10(max(gain, 1e-12)),
                     'phase_deg': deg, 'nrmse': rmse_nrmse(ref, mea)[1]})
    peak = max(rows, key=lambda r: r['gain_db']) if rows else None
    out = {'response': rows,
           'minus3db_hz': first_crossing(rows, 'gain_db', -3.0, falling=True),
           'peak_db': peak['gain_db'] if peak else None,
           'peak_hz': peak['frequency_hz'] if peak else None,
           'nrmse_0p1_hz': first_crossing(rows, 'nrmse', TRACKED_NRMSE, falling=False)}
    for key, column, stays in (('minus3db_hz', 'gain_db', 'the gain stays above -3 dB'),
                               ('nrmse_0p1_hz', 'nrmse',
                                f'the NRMSE stays at or below {TRACKED_NRMSE:g}')):
        if out[key] is None:
            out[f'{key}_reason'] = _crossing_reason(rows, column, stays)
    return out


def _crossing_reason(rows: Sequence[Mapping[str, Any]], column: str, stays: str) -> str:
    """Why :func:`first_crossing` of ``column`` found none (docs/experiments.md)."""
    if not rows:
        return 'undefined: no window'
    if not all(r[column] is not None and math.isfinite(r[column]) for r in rows):
        return f'non-finite: a window\'s {column} is NaN or infinite'
    return f'undefined: {stays} up to {rows[-1]["frequency_hz"]:g} Hz'


def first_crossing(rows: Sequence[Mapping[str, Any]], key: str, level: float,
                   falling: bool) -> float | None:
    """The frequency at which ``rows[key]`` first passes ``level`` (downwards if ``falling``),
    interpolated in log frequency; the first row's if it is past already; ``None`` if never."""
    def past(value: float | None) -> bool:
        return value is not None and (value < level if falling else value > level)

    if rows and past(rows[0][key]):
        return rows[0]['frequency_hz']
    for prev, row in zip(rows, rows[1:]):
        if not past(prev[key]) and past(row[key]) and prev[key] is not None:
            x0, x1 = math.log(prev['frequency_hz']), math.log(row['frequency_hz'])
            y0, y1 = prev[key], row[key]
            return math.exp(x0 + (level - y0) * (x1 - x0) / (y1 - y0))
    return None


def stepped_windows(frequencies_hz: Sequence[float], dwell_s: float,
                    discard_s: float) -> list[tuple[float, float, float]]:
    """The windows of a stepped sine: each dwell but its first ``discard_s`` (the transient)."""
    return [(i * dwell_s + discard_s, (i + 1) * dwell_s, float(f))
            for i, f in enumerate(frequencies_hz)]


def bandwidth_analysis(t: np.ndarray, reference: np.ndarray, measured: np.ndarray,
                       frequencies_hz: Sequence[float], dwell_s: float,
                       discard_s: float) -> dict[str, Any]:
    """:func:`frequency_response` of a stepped sine (``dwell_s`` per frequency, the first
    ``discard_s`` of each left out)."""
    return frequency_response(t, reference, measured,
                              stepped_windows(frequencies_hz, dwell_s, discard_s))


#: A step: a one-sample jump of at least this fraction of the reference's range ...
STEP_MIN_FRACTION = 0.05
#: ... and this many times the 90th percentile of its sample-to-sample changes (a fast sine
#: moves by a few % of its range per sample, but evenly).
STEP_MIN_RATIO = 10.0
#: Settling band: within this fraction of the step's size.
SETTLING_BAND = 0.02
#: Steady-state error: the mean error over this last fraction of the step's window.
STEADY_FRACTION = 0.2


def find_steps(reference: np.ndarray) -> np.ndarray:
    """Indices at which ``reference`` steps (:data:`STEP_MIN_FRACTION`, :data:`STEP_MIN_RATIO`)."""
    ref = np.asarray(reference, float)
    if ref.size < 3 or not np.all(np.isfinite(ref)) or np.ptp(ref) == 0.0:
        return np.zeros(0, int)
    jump = np.abs(np.diff(ref))
    threshold = max(STEP_MIN_FRACTION * float(np.ptp(ref)),
                    STEP_MIN_RATIO * float(np.percentile(jump, 90)))
    return np.flatnonzero(jump >= threshold) + 1


def step_response(t: np.ndarray, reference: np.ndarray, measured: np.ndarray,
                  k: int, end: int) -> dict[str, Any]:
    """Metrics of the step at sample ``k``, over its window ``[k, end)``.

    The response is ``x = 1 + (measured - reference)/size`` (0 before the step, 1 on the
    reference; for a step onto a constant it is the usual normalised response).
    ``rise_ms``: from 10 % to 90 %; ``overshoot_pct``: how far x goes beyond 1, in % of the
    size; ``settling_ms``: from the step until x stays within +-2 %; ``steady_state_error``:
    the mean of measured - reference over the window's last 20 %, in the signal's unit.
    ``None`` (with a ``<key>_reason``) where the window ends first.
    """
    size = float(reference[k] - reference[k - 1])
    x = 1.0 + (measured[k:end] - reference[k:end]) / size
    dt = float(t[1] - t[0])
    out = {'time_s': float(t[k]), 'from': float(reference[k - 1]), 'to': float(reference[k]),
           'rise_ms': None, 'overshoot_pct': max(0.0, 100.0 * (float(x.max()) - 1.0)),
           'settling_ms': None}
    above10, above90 = np.flatnonzero(x >= 0.1), np.flatnonzero(x >= 0.9)
    if above90.size:
        out['rise_ms'] = round(1000.0 * dt * float(above90[0] - above10[0]), 6)
    else:
        out['rise_ms_reason'] = 'undefined: never reaches 90 % within the window'
    outside = np.flatnonzero(np.abs(x - 1.0) > SETTLING_BAND)
    if not outside.size or outside[-1] < x.size - 1:
        out['settling_ms'] = round(1000.0 * dt * float(outside[-1] + 1 if outside.size else 0), 6)
    else:
        out['settling_ms_reason'] = 'undefined: not within 2 % at the end of the window'
    tail = slice(k + int((1.0 - STEADY_FRACTION) * (end - k)), end)
    out['steady_state_error'] = float(np.mean(measured[tail] - reference[tail]))
    return out


def step_metrics(t: np.ndarray, reference: np.ndarray, measured: np.ndarray,
                 prefix: str) -> dict[str, Any]:
    """Every step of a profile (:func:`step_response`, each up to the next step or the end),
    as ``<prefix>_steps``, and the worst of them as ``<prefix>_rise_ms``,
    ``<prefix>_overshoot_pct``, ``<prefix>_settling_ms``, ``<prefix>_steady_state_error``
    (the largest in magnitude); nothing for a profile without steps."""
    ref, mea = np.asarray(reference, float), np.asarray(measured, float)
    ks = find_steps(ref)
    if not ks.size or not np.all(np.isfinite(mea)):
        return {}
    ends = list(ks[1:]) + [ref.size]
    steps = [step_response(t, ref, mea, int(k), int(e)) for k, e in zip(ks, ends) if e - k > 2]
    out: dict[str, Any] = {f'{prefix}_steps': steps}
    for key in ('rise_ms', 'overshoot_pct', 'settling_ms', 'steady_state_error'):
        values = [s[key] for s in steps]
        if any(v is None for v in values) or not values:
            out[f'{prefix}_{key}'] = None
            out[f'{prefix}_{key}_reason'] = next(
                (s[f'{key}_reason'] for s in steps if s[key] is None), 'undefined: no step')
        else:
            out[f'{prefix}_{key}'] = max(values, key=abs)
    return out


def scenario_metrics(log: dict[str, np.ndarray], settle_s: float, dt_s: float,
                     driven_hz: Sequence[float] = ()) -> dict[str, Any]:
    """The public metrics of one run from its log (see `pam_actuator.sim.experiment`);
    ``driven_hz``: the stiffness probe's frequency, which the stability check leaves out."""
    t = log['time_s']
    sel = t >= settle_s
    tq = tracking(log['torque_ref_nm'][sel], log['torque_nm'][sel], dt_s)
    st = tracking(log['stiffness_ref_nm_per_rad'][sel], log['stiffness_est_nm_per_rad'][sel], dt_s)
    fa = tracking(log['force_ref_a_n'][sel], log['force_a_n'][sel], dt_s)
    out = {
        'torque_rmse': tq['rmse'], 'torque_nrmse': tq['nrmse'], 'torque_lag_ms': tq['lag_ms'],
        'stiffness_rmse': st['rmse'], 'stiffness_nrmse': st['nrmse'],
        'stiffness_lag_ms': st['lag_ms'],
        'force_a_rmse': fa['rmse'], 'force_a_nrmse': fa['nrmse'],
        'stable': is_stable(log, sel, dt_s, driven_hz),
    }
    for prefix, result in (('torque', tq), ('stiffness', st), ('force_a', fa)):
        _reasons(out, prefix, result)
    out.update(step_metrics(t[sel], log['torque_ref_nm'][sel], log['torque_nm'][sel], 'torque'))
    out.update(step_metrics(t[sel], log['stiffness_ref_nm_per_rad'][sel],
                            log['stiffness_est_nm_per_rad'][sel], 'stiffness'))
    if 'stiffness_true_nm_per_rad' in log:
        true = tracking(log['stiffness_ref_nm_per_rad'][sel],
                        log['stiffness_true_nm_per_rad'][sel], dt_s)
        out['stiffness_true_rmse'] = true['rmse']
        out['stiffness_true_nrmse'] = true['nrmse']
        true['reasons'].pop('lag_ms', None)
        _reasons(out, 'stiffness_true', true)
    measured = log.get('stiffness_measured_nm_per_rad')
    if measured is not None and np.isfinite(measured[sel]).any():
        # the probe's windows cover all but half a window at either end of the run
        ok = sel & np.isfinite(measured)
        probe = tracking(log['stiffness_ref_nm_per_rad'][ok], measured[ok], dt_s)
        out['stiffness_measured_rmse'] = probe['rmse']
        out['stiffness_measured_nrmse'] = probe['nrmse']
        probe['reasons'].pop('lag_ms', None)
        _reasons(out, 'stiffness_measured', probe)
        out.update(step_metrics(t[ok], log['stiffness_ref_nm_per_rad'][ok], measured[ok],
                                'stiffness_measured'))
    if 'saturated' in log:
        out['saturation_fraction'] = float(np.mean(log['saturated'][sel])) if sel.any() else 0.0
    return out


def saturation(log: dict[str, np.ndarray], sel: np.ndarray, pressure_max_pa: float,
               angle_max_rad: float, theta0_rad: float = 0.0) -> dict[str, dict[str, Any]]:
    """Per limit, the fraction of the samples ``sel`` at which it clipped and the worst excess.

    ===========  ====================================================================  =======
    torque       the allocator clipped the torque (limits.torque_max_nm, or not          N m
                 feasible at the angle): reference - realised
    stiffness    the allocator clipped the stiffness (limits.stiffness_*, or outside     N m/rad
                 the feasible interval): reference - realised
    pressure     a controller's pressure command was clamped to [0, P_max]: how far     Pa
                 beyond
    angle        the angle was outside the allocator's model range                      rad
                 (limits.angle_max_rad): how far beyond
    ===========  ====================================================================  =======

    The log's columns are those of :data:`pam_actuator.sim.experiment.SATURATION_KEYS`.
    """
    def report(clipped: np.ndarray, excess: np.ndarray, unit: str) -> dict[str, Any]:
        clipped, excess = clipped[sel], excess[sel]
        return {'fraction': float(np.mean(clipped)) if clipped.size else 0.0,
                'worst_excess': float(np.max(excess[clipped])) if clipped.any() else 0.0,
                'unit': unit}

    def beyond(command: np.ndarray) -> np.ndarray:
        return np.maximum(command - pressure_max_pa, -command)

    off = np.abs(np.asarray(log['theta_rad']) - theta0_rad) - angle_max_rad
    return {
        'torque': report(log['torque_clipped'],
                         np.abs(log['torque_ref_nm'] - log['torque_realised_nm']), 'N m'),
        'stiffness': report(log['stiffness_clipped'],
                            np.abs(log['stiffness_ref_nm_per_rad']
                                   - log['stiffness_realised_nm_per_rad']), 'N m/rad'),
        'pressure': report(log['pressure_clipped_a'] | log['pressure_clipped_b'],
                           np.maximum(np.where(log['pressure_clipped_a'],
                                               beyond(log['pressure_cmd_unclamped_a_pa']), 0.0),
                                      np.where(log['pressure_clipped_b'],
                                               beyond(log['pressure_cmd_unclamped_b_pa']), 0.0)),
                           'Pa'),
        'angle': report(off > 0.0, off, 'rad'),
    }


def is_stable(log: dict[str, np.ndarray], sel: np.ndarray, dt_s: float = 0.001,
              driven_hz: Sequence[float] = ()) -> bool:
    """True if the run shows neither divergence nor a sustained oscillation.

    * every logged signal is finite (but the probe's measured stiffness, which is NaN within
      half a window of either end);
    * the torque error does not grow: its RMS over the last quarter of the settled run is at
      most twice that over the first quarter plus 1 N m (noise floor), and below 50 N m;
    * no limit cycle: the torque error has no spectral line, at frequencies the reference does
      not contain (above 1.5x and 2 Hz beyond its highest component), whose amplitude exceeds
      5 % of the reference's half range or 0.5 N m, harmonics of the reference excepted.  A
      saturating loop can oscillate without growing; this catches it.  The lines of
      ``driven_hz`` (the stiffness probe, Hz) and their multiples are not a limit cycle.
    """
    for key, values in log.items():
        if key == 'stiffness_measured_nm_per_rad':
            continue
        if np.asarray(values).dtype.kind == 'f' and not np.all(np.isfinite(values)):
            return False
    ref = np.asarray(log['torque_ref_nm'])[sel]
    err = (np.asarray(log['torque_nm']) - np.asarray(log['torque_ref_nm']))[sel]
    if err.size < 8:
        return True
    q = err.size // 4
    first = float(np.sqrt(np.mean(err[:q] ** 2)))
    last = float(np.sqrt(np.mean(err[-q:] ** 2)))
    if not (last <= 2.0 * first + 1.0 and last < 50.0):
        return False
    limit = max(0.05 * 0.5 * float(np.ptp(ref)), 0.5)
    return oscillation_amplitude(ref, err, dt_s, driven_hz) <= limit


def oscillation_amplitude(reference: np.ndarray, error: np.ndarray, dt_s: float,
                          driven_hz: Sequence[float] = ()) -> float:
    """Largest sine amplitude in ``error`` at frequencies absent from ``reference`` (unit of
    the signals); 0 if there is no such band below the Nyquist frequency.  Frequencies in
    ``driven_hz`` (Hz; the stiffness probe's) and their multiples are driven from outside, not
    a limit cycle, and are left out as the reference's own harmonics are."""
    n = reference.size
    window = np.hanning(n)
    scale = 2.0 / window.sum()
    freqs = np.fft.rfftfreq(n, dt_s)
    r = np.abs(np.fft.rfft((reference - reference.mean()) * window)) * scale
    e = np.abs(np.fft.rfft((error - error.mean()) * window)) * scale
    significant = r > 0.01 * r.max() if r.max() > 0 else np.zeros_like(r, bool)
    f_ref = float(freqs[significant].max()) if significant.any() else 0.0
    band = freqs > max(1.5 * f_ref, f_ref + 2.0)
    # harmonics of the reference (distortion by slew limits or saturation) are not a limit
    # cycle: k times each of its spectral peaks, within the Hann window's main lobe (+-2 bins).
    # The peaks only, not every bin of a peak's lobe: k times a lobe's edge bin would excuse
    # a band k times as wide, where a limit cycle near a harmonic hides.
    peak = significant & (r >= np.roll(r, 1)) & (r >= np.roll(r, -1))
    lines = freqs[peak]
    width = 2.5 / (n * dt_s)
    for f in lines[lines > 0.0]:
        k = np.round(freqs / f)
        band &= ~((k >= 2) & (k <= 10) & (np.abs(freqs - k * f) < width))
    for f in driven_hz:
        k = np.round(freqs / f)
        band &= ~((k >= 1) & (np.abs(freqs - k * f) < width))
    return float(e[band].max()) if band.any() else 0.0
