# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Physically grounded constants of a Festo MAS-40 muscle, in the form of eq. (1).

The paper gives no coefficient values.  These come from the Chou-Hannaford model of a braided
muscle with thread length ``b`` and ``n`` turns [1]_:

    V(L) = L*(b**2 - L**2) / (4*pi*n**2)          (a cubic, as section III says)
    F    = P*(3*L**2 - b**2) / (4*pi*n**2) = -P*dV/dL

so ``mu0 = -b**2/(4*pi*n**2)``, ``mu1 = 0``, ``mu2 = 3/(4*pi*n**2)``; an elastic term of the
rubber bladder written as a polynomial in the contraction ``d = L_n - L`` and expanded in powers
of ``L`` (plus a small Hildebrandt fractional term [2]_); and a friction that opposes motion
(Coulomb, quadratic and Stribeck terms, [3]_).

References
----------
.. [1] C.-P. Chou and B. Hannaford, "Measurement and modeling of McKibben pneumatic artificial
   muscles", IEEE Trans. Robot. Autom., 12(1), 1996.
.. [2] A. Hildebrandt et al., "Cascaded control concept of a robot with two degrees of freedom
   driven by four artificial pneumatic muscle actuators", ACC 2005.
.. [3] B. Tondu, "Modelling of the McKibben artificial muscle: a review", J. Intell. Mater. Syst.
   Struct., 23(3), 2012.
"""

from __future__ import annotations

import math

from .model import MuscleParams

__all__ = ['mas40_params']


def mas40_params(nominal_length_m: float = 0.30, rest_diameter_m: float = 0.040,
                 rest_braid_angle_deg: float = 25.0, elastic_n_per_m: float = 15000.0,
                 elastic_cubic_n_per_m3: float = 1.5e6, elastic_quartic_n_per_m4: float = 5.0e6,
                 elastic_fractional: float = 50.0, coulomb_n: float = 30.0,
                 even_rate_n_s_per_m: float = 20.0, quadratic_n_s2_per_m2: float = 400.0,
                 stribeck_n: float = 15.0, stribeck_velocity_mps: float = 0.01) -> MuscleParams:
    """Constants of eq. (1) and V(L) for a braided muscle with the given geometry.

    Parameters
    ----------
    nominal_length_m : float > 0
        Length at 0 % contraction, m.
    rest_diameter_m : float > 0
        Inner diameter at 0 % contraction, m (40 mm for MAS-40).
    rest_braid_angle_deg : float in (0, 54.7)
        Braid angle at 0 % contraction, deg.
    elastic_n_per_m, elastic_cubic_n_per_m3, elastic_quartic_n_per_m4 : float
        Bladder elasticity ``k1*d + k3*d**3 + k4*d**4`` in the contraction d = L_n - L, N.
    elastic_fractional : float
        eta5 of eq. (1), N/m^(2/3), applied as ``eta5*(L**(2/3) - L_n**(2/3))``.
    coulomb_n, stribeck_n : float >= 0
        Coulomb and Stribeck friction magnitudes, N.
    even_rate_n_s_per_m, quadratic_n_s2_per_m2 : float >= 0
        Magnitudes of the lambda1 and lambda2 terms.
    stribeck_velocity_mps : float > 0
        lambda4, m/s.

    Returns
    -------
    MuscleParams
        The 14 constants and v0..v3.  The friction constants are negative: with the sign
        convention of eq. (1) (``F = P*beta - gamma``) a friction that dissipates has to add
        pull while the muscle is stretched and remove it while it shortens.
    """
    theta0 = math.radians(rest_braid_angle_deg)
    b = nominal_length_m / math.cos(theta0)
    n = b * math.sin(theta0) / (math.pi * rest_diameter_m)
    c = 1.0 / (4.0 * math.pi * n * n)
    ln = nominal_length_m
    k1, k3, k4 = elastic_n_per_m, elastic_cubic_n_per_m3, elastic_quartic_n_per_m4
    e5 = elastic_fractional
    # k1*d + k3*d^3 + k4*d^4 with d = ln - L, expanded in powers of L.
    eta0 = k1 * ln + k3 * ln ** 3 + k4 * ln ** 4 - e5 * ln ** (2.0 / 3.0)
    eta1 = -k1 - 3.0 * k3 * ln ** 2 - 4.0 * k4 * ln ** 3
    eta2 = 3.0 * k3 * ln + 6.0 * k4 * ln ** 2
    eta3 = -k3 - 4.0 * k4 * ln
    eta4 = k4
    return MuscleParams(
        mu0=-b * b * c, mu1=0.0, mu2=3.0 * c,
        eta0=eta0, eta1=eta1, eta2=eta2, eta3=eta3, eta4=eta4, eta5=e5,
        lambda0=-coulomb_n, lambda1=-even_rate_n_s_per_m, lambda2=-quadratic_n_s2_per_m2,
        lambda3=-stribeck_n, lambda4=stribeck_velocity_mps,
        v0=0.0, v1=b * b * c, v2=0.0, v3=-c,
    )
