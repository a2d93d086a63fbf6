# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Joint torque and stiffness to the two muscle force references, eq. (4)-(20).

Eq. (4) and (16) are linear in the force references once the lengths are known:

    T = r (F_a - F_b)                                                    eq. (4)
    K = r^2 (zeta (U_a + U_b) - Psi_a - Psi_b + W_a (F_a + gamma_a) + W_b (F_b + gamma_b))
                                                                         eq. (16)

so with ``F_b = F_a - T/r`` (eq. 20), K is affine in F_a with slope ``r^2 (W_a + W_b)`` and
eq. (19) is its root.  That makes feasibility exact and cheap: every constraint on a muscle
(``F >= F_min``, ``0 <= P = (F + gamma)/beta <= P_max``) is an interval of F_a, the torque is
feasible iff their intersection is non-empty, and the feasible stiffness interval is K at the
two ends of it.  Torque comes first: an infeasible torque is clipped to the nearest feasible
one, then the stiffness to the feasible interval for that torque.  ``W_a + W_b`` near zero
(stiffness that co-contraction cannot change) falls back to the least co-contraction.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .geometry import Geometry
from .model import MuscleModel, MuscleParams

__all__ = ['Allocation', 'Allocator', 'AllocatorLimits', 'stiffness_estimate']


class Allocation(NamedTuple):
    """Result of one allocation (all SI).

    force_a_n, force_b_n : force references, N (>= force_min, pressures within bounds).
    pressure_a_pa, pressure_b_pa : the model's pressures for them, Pa.
    torque_nm, stiffness_nm_per_rad : what the references realise (after any clipping).
    stiffness_min_nm_per_rad, stiffness_max_nm_per_rad : feasible stiffness interval at this
        torque and angle.
    torque_clipped, stiffness_clipped, degenerate, input_clipped : what was done; input_clipped
        means the angle or rate was outside the model's range and was clamped, or a muscle's
        model was not usable there (beta or V <= 0).
    """

    force_a_n: float
    force_b_n: float
    pressure_a_pa: float
    pressure_b_pa: float
    torque_nm: float
    stiffness_nm_per_rad: float
    stiffness_min_nm_per_rad: float
    stiffness_max_nm_per_rad: float
    torque_clipped: bool
    stiffness_clipped: bool
    degenerate: bool
    input_clipped: bool

    @property
    def saturated(self) -> bool:
        """True if anything was clipped or the solution was degenerate."""
        return (self.torque_clipped or self.stiffness_clipped or self.degenerate
                or self.input_clipped)


class AllocatorLimits(NamedTuple):
    """Limits of the allocator.

    pressure_max_pa > 0, force_min_n >= 0, torque_max_nm > 0,
    stiffness range [stiffness_min, stiffness_max] N m/rad, degenerate_w > 0 (1/m),
    angle_max_rad > 0: |theta - theta0| beyond which the model is not trusted (clamped),
    rate_max_mps > 0: |L'| beyond which the friction model is not trusted (clamped).
    """

    pressure_max_pa: float = 8.0e5
    force_min_n: float = 20.0
    torque_max_nm: float = 70.0
    stiffness_min_nm_per_rad: float = 0.0
    stiffness_max_nm_per_rad: float = 200.0
    degenerate_w: float = 1e-9
    angle_max_rad: float = 1.0
    rate_max_mps: float = 2.0


_new_tuple = tuple.__new__


class Allocator:
    """Force references from torque and stiffness references, eq. (16)-(20), with saturation.

    Parameters
    ----------
    geometry : Geometry
    model_a, model_b : MuscleModel
        The controller's models of the two muscles (smoothed friction sign).
    limits : AllocatorLimits
    """

    def __init__(self, geometry: Geometry, model_a: MuscleModel, model_b: MuscleModel,
                 limits: AllocatorLimits = AllocatorLimits()) -> None:
        self._geometry = geometry
        self.model_a = model_a
        self.model_b = model_b
        self._limits = limits
        # The geometry's and the limits' constants of step(), as plain floats in one tuple: the
        # step runs every control period, and an attribute read there costs as much as a
        # multiply.
        self._constants = (
            geometry.pulley_radius_m, geometry.theta0_rad, geometry.length_a_m,
            geometry.length_b_m, limits.angle_max_rad, limits.rate_max_mps, limits.force_min_n,
            limits.pressure_max_pa, limits.torque_max_nm, limits.stiffness_min_nm_per_rad,
            limits.stiffness_max_nm_per_rad, limits.degenerate_w)
        self._safe = self._fallback()

    @property
    def geometry(self) -> Geometry:
        """The joint's geometry (read-only: build a new allocator to change it)."""
        return self._geometry

    @property
    def limits(self) -> AllocatorLimits:
        """The allocator's limits (read-only: build a new allocator to change them)."""
        return self._limits

    @classmethod
    def from_settings(cls, settings) -> 'Allocator':
        """Build from :class:`~pam_actuator.core.params.Settings`."""
        vs, zeta = settings['model.friction_smoothing_mps'], settings['model.zeta_pa']
        ma = MuscleModel(MuscleParams.from_mapping(settings.section('model.a')), vs, zeta)
        mb = MuscleModel(MuscleParams.from_mapping(settings.section('model.b')), vs, zeta)
        lim = settings.section('limits')
        return cls(Geometry.from_settings(settings), ma, mb, AllocatorLimits(
            lim['pressure_max_pa'], lim['force_min_n'], lim['torque_max_nm'],
            lim['stiffness_min_nm_per_rad'], lim['stiffness_max_nm_per_rad'],
            lim['degenerate_w']))

    def _fallback(self) -> Allocation:
        f = self.limits.force_min_n
        return Allocation(f, f, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, True, True, True, True)

    def step(self, torque_nm: float, stiffness_nm_per_rad: float, theta_rad: float,
             theta_rate_rad_s: float = 0.0) -> Allocation:
        """Allocate one torque and stiffness reference at the measured joint state.

        Parameters
        ----------
        torque_nm : float
            T_r, N m.
        stiffness_nm_per_rad : float
            K_r, N m/rad.
        theta_rad, theta_rate_rad_s : float
            Measured joint angle (rad) and velocity (rad/s): the lengths and rates of eq. (3).

        Returns
        -------
        Allocation
            Never NaN.  Non-finite inputs raise ``ValueError`` naming the input.
        """
        isfinite = math.isfinite
        if not (isfinite(torque_nm) and isfinite(stiffness_nm_per_rad) and isfinite(theta_rad)
                and isfinite(theta_rate_rad_s)):
            for name, value in (('torque_nm', torque_nm),
                                ('stiffness_nm_per_rad', stiffness_nm_per_rad),
                                ('theta_rad', theta_rad), ('theta_rate_rad_s', theta_rate_rad_s)):
                if not isfinite(value):
                    raise ValueError(f'allocator input {name} = {value!r}: must be finite')
        (r, theta0, length_a0, length_b0, angle_max, rate_max, force_min, pmax, torque_max,
         k_min, k_max, degenerate_w) = self._constants
        ma, mb = self.model_a, self.model_b
        input_clipped = False
        dtheta = theta_rad - theta0
        if dtheta > angle_max or dtheta < -angle_max:
            dtheta = angle_max if dtheta > 0.0 else -angle_max
            input_clipped = True
        # the sign convention lives in Geometry alone (twin and allocator share it); these
        # are Geometry.rates() and Geometry.lengths() written out
        rate_b = r * theta_rate_rad_s
        if rate_b > rate_max or rate_b < -rate_max:
            rate_b = r * math.copysign(rate_max / r, theta_rate_rad_s)
            input_clipped = True
        rate_a = -rate_b
        d = r * dtheta
        la, lb = length_a0 - d, length_b0 + d
        # Length terms of both muscles, eq. (9)-(18).
        # A length <= 0 has no model (L**(2/3), L**(-1/3)); beta or V <= 0 neither.
        if not (la > 0.0 and lb > 0.0):
            return self._safe
        ba, phia, ga, psia, va, dva, _ = ma.terms(la, rate_a)
        bb, phib, gb, psib, vb, dvb, _ = mb.terms(lb, rate_b)
        if not (ba > 0.0 and bb > 0.0 and va > 0.0 and vb > 0.0):
            return self._safe
        ua, ub = ba * dva / va, bb * dvb / vb                                 # eq. (17)
        wa, wb = (phia - ua) / ba, (phib - ub) / bb                           # eq. (18)
        zeta = ma.zeta_pa
        # Each muscle's force interval: F >= F_min and 0 <= (F + gamma)/beta <= P_max.
        lo_a = force_min if force_min >= -ga else -ga
        lo_b = force_min if force_min >= -gb else -gb
        hi_a, hi_b = pmax * ba - ga, pmax * bb - gb
        if hi_a < lo_a or hi_b < lo_b:
            input_clipped = True
            if hi_a < lo_a:
                hi_a = lo_a
            if hi_b < lo_b:
                hi_b = lo_b
        # Torque first: T/r must lie in [lo_a - hi_b, hi_a - lo_b].
        t_ref = torque_nm
        torque_clipped = False
        if t_ref > torque_max or t_ref < -torque_max:
            t_ref = torque_max if t_ref > 0.0 else -torque_max
            torque_clipped = True
        d = t_ref / r
        if d > hi_a - lo_b:
            d, torque_clipped = hi_a - lo_b, True
        elif d < lo_a - hi_b:
            d, torque_clipped = lo_a - hi_b, True
        fa_lo, fa_hi = lo_b + d, hi_b + d
        if lo_a > fa_lo:
            fa_lo = lo_a
        if hi_a < fa_hi:
            fa_hi = hi_a
        if fa_hi < fa_lo:  # only by rounding after the torque clip
            fa_hi = fa_lo
        # K(F_a) = k0 + slope*F_a, eq. (16) with eq. (20).
        r2 = r * r
        slope = r2 * (wa + wb)
        k0 = r2 * (zeta * (ua + ub) - (psia + psib) + wa * ga + wb * (gb - d))
        k_ref = stiffness_nm_per_rad
        stiffness_clipped = False
        if k_ref < k_min:
            k_ref, stiffness_clipped = k_min, True
        elif k_ref > k_max:
            k_ref, stiffness_clipped = k_max, True
        k_at_lo, k_at_hi = k0 + slope * fa_lo, k0 + slope * fa_hi
        degenerate = -degenerate_w < wa + wb < degenerate_w
        if degenerate:
            fa = fa_lo
        else:
            fa = (k_ref - k0) / slope                                         # eq. (19)
            if fa < fa_lo:
                fa, stiffness_clipped = fa_lo, True
            elif fa > fa_hi:
                fa, stiffness_clipped = fa_hi, True
        fb = fa - d                                                           # eq. (20)
        pa = (fa + ga) / ba
        pa = 0.0 if not pa > 0.0 else pmax if pa > pmax else pa
        pb = (fb + gb) / bb
        pb = 0.0 if not pb > 0.0 else pmax if pb > pmax else pb
        # tuple.__new__ skips the NamedTuple's Python-level __new__ (a third of its cost)
        if k_at_lo > k_at_hi:
            k_at_lo, k_at_hi = k_at_hi, k_at_lo
        return _new_tuple(Allocation, (fa, fb, pa, pb, r * d, k0 + slope * fa, k_at_lo, k_at_hi,
                                       torque_clipped, stiffness_clipped, degenerate,
                                       input_clipped))

    def stiffness_interval(self, torque_nm: float, theta_rad: float,
                           theta_rate_rad_s: float = 0.0) -> tuple[float, float]:
        """Feasible stiffness interval (N m/rad) for a torque at a joint angle."""
        a = self.step(torque_nm, 0.5 * (self.limits.stiffness_min_nm_per_rad
                                        + self.limits.stiffness_max_nm_per_rad),
                      theta_rad, theta_rate_rad_s)
        return a.stiffness_min_nm_per_rad, a.stiffness_max_nm_per_rad

    def stiffness_estimate(self, pressure_a_pa: float | np.ndarray,
                           pressure_b_pa: float | np.ndarray,
                           theta_rad: float | np.ndarray) -> float | np.ndarray:
        """Eq. (6) from measured pressures (Pa) and the angle (rad), N m/rad (floats or arrays
        of samples)."""
        return stiffness_estimate(self.geometry, self.model_a, self.model_b, pressure_a_pa,
                                  pressure_b_pa, theta_rad)


def stiffness_estimate(geometry: Geometry, model_a: MuscleModel, model_b: MuscleModel,
                       pressure_a_pa: float | np.ndarray, pressure_b_pa: float | np.ndarray,
                       theta_rad: float | np.ndarray) -> float | np.ndarray:
    """Joint stiffness of eq. (6) with dF/dL of eq. (10) at measured pressures, N m/rad.

    This is what the paper plots as "estimated stiffness".  Pressures (Pa) and the angle (rad)
    are floats, or numpy arrays of samples (the offline loop computes it over its log).
    """
    la, lb = geometry.lengths(theta_rad)
    return geometry.stiffness(model_a.dforce_dlength(pressure_a_pa, la),
                              model_b.dforce_dlength(pressure_b_pa, lb))
