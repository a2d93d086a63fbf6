# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Tustin-discretised filters of eq. (31) and the PID against scipy.signal."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st
from scipy import signal

from pam_actuator.core.filters import (
    Biquad, Differentiator, FirstOrder, derivative_tf, leadlag_tf, lowpass_tf, pid_tf, tustin)

#: (kp, ti_s, td_s, xi, alpha) of C(s), eq. (31): the defaults and the edges of its constraints.
LEADLAG_GAINS = [
    (0.6, 0.08, 0.004, 5.0, 0.2),      # the spec's defaults
    (1.5, 0.02, 0.0, 1.0, 0.0),        # no lead, Xi = 1 (C = K_P)
    (0.3, 0.5, 0.1, 20.0, 0.05),
    (2.0, 0.01, 0.0099, 1.0, 0.9),
]
PID_GAINS = [(0.5, 0.03, 0.002, 10.0), (1.0, 0.1, 0.0, 1.0), (0.2, 0.01, 0.005, 100.0)]
RATES_HZ = (1000.0, 500.0)


def run(filt: Biquad, x: np.ndarray) -> np.ndarray:
    """Filter a whole signal sample by sample."""
    return np.array([filt.step(float(v)) for v in x])


def scipy_reference(num, den, dt_s, x):
    """Discretise with scipy's own bilinear transform and filter ``x``."""
    b, a, _ = signal.cont2discrete((num, den), dt_s, method='bilinear')
    return signal.lfilter(np.ravel(b), a, x)


#: Impulse, step and a seeded random signal, 400 samples each.
SIGNALS = {
    'impulse': np.r_[1.0, np.zeros(399)],
    'step': np.ones(400),
    'random': np.random.default_rng(7).normal(0.0, 100.0, 400),
}


@pytest.mark.parametrize('gains', LEADLAG_GAINS)
@pytest.mark.parametrize('rate_hz', RATES_HZ)
@pytest.mark.parametrize('kind', SIGNALS)
def test_leadlag_equals_scipy_bilinear(gains, rate_hz, kind):
    dt = 1.0 / rate_hz
    num, den = leadlag_tf(*gains)
    x = SIGNALS[kind]
    np.testing.assert_allclose(run(Biquad.from_tf(num, den, dt), x),
                               scipy_reference(num, den, dt, x), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize('gains', PID_GAINS)
@pytest.mark.parametrize('rate_hz', RATES_HZ)
@pytest.mark.parametrize('kind', SIGNALS)
def test_pid_equals_scipy_bilinear(gains, rate_hz, kind):
    dt = 1.0 / rate_hz
    num, den = pid_tf(*gains)
    x = SIGNALS[kind]
    np.testing.assert_allclose(run(Biquad.from_tf(num, den, dt), x),
                               scipy_reference(num, den, dt, x), rtol=1e-9, atol=1e-7)


def leadlag_jw(w, kp, ti, td, xi, alpha):
    """C(jw) of eq. (31), written out."""
    s = 1j * w
    return kp * xi * (1 + ti * s) / (1 + xi * ti * s) * (1 + td * s) / (1 + alpha * td * s)


def pid_jw(w, kp, ti, td, n):
    """K_P (1 + 1/(T_I s) + T_D s / (1 + T_D s / N)) at s = jw."""
    s = 1j * w
    return kp * (1 + 1 / (ti * s) + td * s / (1 + td / n * s))


def discrete_response(filt: Biquad, w, dt):
    """H(e^{jw dt}) from the filter's coefficients."""
    _, h = signal.freqz([filt.b0, filt.b1, filt.b2], [1.0, filt.a1, filt.a2], worN=w * dt)
    return h


@pytest.mark.parametrize('gains', LEADLAG_GAINS)
def test_leadlag_frequency_response_matches_c_of_jw_at_low_frequency(gains):
    dt = 1e-3
    w = 2 * np.pi * np.array([0.1, 0.5, 1.0, 2.2, 5.0, 10.0, 20.0])
    h = discrete_response(Biquad.from_tf(*leadlag_tf(*gains), dt), w, dt)
    # Tustin maps w to (2/dt) tan(w dt/2): at 20 Hz and 1 kHz that is 0.13 % off.
    np.testing.assert_allclose(h, leadlag_jw(w, *gains), rtol=5e-3)
    # and it is exact at the pre-warped frequency
    wd = 2 * np.pi * 150.0
    assert discrete_response(Biquad.from_tf(*leadlag_tf(*gains), dt), np.array([wd]), dt)[0] == \
        pytest.approx(leadlag_jw(2 / dt * np.tan(wd * dt / 2), *gains), rel=1e-9)


@pytest.mark.parametrize('gains', PID_GAINS)
def test_pid_frequency_response_matches_at_low_frequency(gains):
    dt = 1e-3
    w = 2 * np.pi * np.array([0.1, 1.0, 4.0, 10.0])
    h = discrete_response(Biquad.from_tf(*pid_tf(*gains), dt), w, dt)
    np.testing.assert_allclose(h, pid_jw(w, *gains), rtol=5e-3)


def test_leadlag_gain_limits():
    # DC gain K_P Xi (the integral action is limited by Xi), high-frequency gain K_P/alpha.
    kp, ti, td, xi, alpha = LEADLAG_GAINS[0]
    assert abs(leadlag_jw(1e-9, *LEADLAG_GAINS[0])) == pytest.approx(kp * xi)
    f = Biquad.from_tf(*leadlag_tf(*LEADLAG_GAINS[0]), 1e-3)
    y = run(f, np.ones(5000))                # 12 time constants of the slow pole Xi T_I
    assert y[-1] == pytest.approx(kp * xi, rel=1e-4)
    assert (f.b0 + f.b1 + f.b2) / (1 + f.a1 + f.a2) == pytest.approx(kp * xi)
    # Tustin maps s = inf to z = -1 (Nyquist)
    assert (f.b0 - f.b1 + f.b2) / (1 - f.a1 + f.a2) == pytest.approx(kp / alpha)


@pytest.mark.parametrize('bad, match', [
    ((0.6, 0.08, 0.08, 5.0, 0.2), 'T_D = 0.08: must be in \\[0, T_I\\)'),
    ((0.6, 0.08, 0.1, 5.0, 0.2), 'T_D = 0.1'),
    ((0.6, 0.08, 0.004, 0.99, 0.2), 'Xi = 0.99: must be >= 1'),
    ((0.6, 0.08, 0.004, 5.0, 1.0), 'alpha = 1.0: must be within \\[0, 1\\)'),
    ((0.6, 0.08, 0.004, 5.0, 0.0), 'alpha = 0.0.*> 0 when T_D > 0'),
    ((-0.1, 0.08, 0.004, 5.0, 0.2), 'K_P = -0.1'),
    ((0.6, 0.0, 0.0, 5.0, 0.2), 'T_I = 0.0'),
])
def test_leadlag_refuses_gains_outside_eq31(bad, match):
    with pytest.raises(ValueError, match=match):
        leadlag_tf(*bad)


def test_pid_refuses_bad_gains():
    with pytest.raises(ValueError, match='ti_s=0.0'):
        pid_tf(0.5, 0.0, 0.0, 10.0)
    with pytest.raises(ValueError, match='n=0.5'):
        pid_tf(0.5, 0.1, 0.0, 0.5)


def test_tustin_refuses_bad_step():
    with pytest.raises(ValueError, match='dt_s = 0.0'):
        tustin([1.0], [1.0, 1.0], 0.0)


def test_lowpass_equals_scipy_and_has_unit_dc_gain():
    dt, tau = 1e-3, 0.005
    x = SIGNALS['random']
    np.testing.assert_allclose(run(Biquad.from_tf(*lowpass_tf(tau), dt), x),
                               scipy_reference(*lowpass_tf(tau), dt, x), rtol=1e-9, atol=1e-9)
    assert run(Biquad.from_tf(*lowpass_tf(tau), dt), np.ones(2000))[-1] == pytest.approx(1.0)


def test_reset_to_steady_state_gives_a_constant_output():
    f = Biquad.from_tf(*leadlag_tf(*LEADLAG_GAINS[0]), 1e-3)
    f.reset(250.0)
    y = run(f, np.full(50, 250.0))
    np.testing.assert_allclose(y, 250.0 * 0.6 * 5.0, rtol=1e-9)


def test_state_save_and_restore_repeats_a_step():
    f = Biquad.from_tf(*pid_tf(*PID_GAINS[0]), 1e-3)
    run(f, SIGNALS['random'][:50])
    saved = f.state
    y1 = f.step(3.0)
    f.state = saved
    assert f.step(3.0) == y1


@pytest.mark.parametrize('tf', [lowpass_tf(0.005), derivative_tf(0.002),
                                leadlag_tf(1.5, 0.02, 0.0, 1.0, 0.0)], ids=['lowpass', 'ds', 'C'])
def test_a_first_order_filter_is_a_first_order_biquad_to_the_last_bit(tf):
    fast = Biquad.from_tf(*tf, 1e-3)
    assert type(fast) is FirstOrder              # from_tf picks it for order <= 1
    full = Biquad(*tustin(*tf, 1e-3))
    for f in (fast, full):
        f.reset(0.3)
    x = SIGNALS['random'] * 1e3
    assert run(fast, x).tolist() == run(full, x).tolist()
    assert type(Biquad.from_tf(*pid_tf(*PID_GAINS[0]), 1e-3)) is Biquad


def test_first_order_refuses_a_second_order_filter():
    with pytest.raises(ValueError, match='len\\(a\\) <= 2'):
        FirstOrder([1.0, 0.2, 0.1], [1.0, 0.1])


def test_biquad_refuses_higher_order():
    with pytest.raises(ValueError, match='len\\(a\\) <= 3'):
        Biquad([1.0], [1.0, 0.1, 0.1, 0.1])


@pytest.mark.parametrize('tau_s', (0.0, 0.002, 0.005))
def test_differentiator(tau_s):
    dt = 1e-3
    t = np.arange(3000) * dt
    x = 0.27 + 0.01 * np.sin(2 * np.pi * 1.0 * t)
    d = Differentiator(tau_s, dt)
    y = np.array([d.step(float(v)) for v in x])
    assert y[0] == 0.0                       # the first sample is taken as constant so far
    if tau_s == 0.0:
        np.testing.assert_allclose(y[1:], np.diff(x) / dt, rtol=1e-12)
    else:
        num, den = derivative_tf(tau_s)
        b, a, _ = signal.cont2discrete((num, den), dt, method='bilinear')
        b = np.ravel(b)
        zi = signal.lfilter_zi(b, a) * x[0]
        np.testing.assert_allclose(y, signal.lfilter(b, a, x, zi=zi)[0], rtol=1e-9, atol=1e-9)
    # after the transient: the derivative of the sine, lagging by about tau
    w = 2 * np.pi
    expected = 0.01 * w * np.cos(w * (t - tau_s - 0.5 * dt))
    np.testing.assert_allclose(y[500:], expected[500:], atol=0.01 * w * 0.01)


def test_differentiator_of_a_ramp_is_its_slope():
    d = Differentiator(0.005, 1e-3)
    y = [d.step(0.1 + 0.3 * k * 1e-3) for k in range(400)]
    assert y[-1] == pytest.approx(0.3, rel=1e-6)
    d.reset(2.0)
    assert d.step(2.0) == pytest.approx(0.0, abs=1e-12)


_coefficient = st.floats(-1e3, 1e3).filter(lambda x: abs(x) >= 1e-3)


@settings(max_examples=300)
@given(st.lists(_coefficient, min_size=1, max_size=5),
       st.lists(_coefficient, min_size=1, max_size=5), st.floats(1e-4, 0.1))
def test_tustin_equals_scipy_bilinear_on_any_polynomials(num, den, dt_s):
    b, a = tustin(num, den, dt_s)
    b_ref, a_ref = signal.bilinear(num, den, fs=1.0 / dt_s)
    b_ref, a_ref = np.atleast_1d(b_ref), np.atleast_1d(a_ref)
    assume(abs(a_ref[0]) > 1e-9 * np.abs(a_ref).max())
    b_ref, a_ref = b_ref / a_ref[0], a_ref / a_ref[0]
    # scipy strips leading numerator terms below 1e-14 (its normalize()); here they are kept
    b_ref = np.concatenate([np.zeros(len(b) - len(b_ref)), b_ref])
    np.testing.assert_allclose(b, b_ref, rtol=1e-9,
                               atol=max(1e-14, 1e-12 * np.abs(b_ref).max()))
    np.testing.assert_allclose(a, a_ref, rtol=1e-9, atol=1e-12 * np.abs(a_ref).max())
