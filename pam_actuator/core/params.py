# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""The one parameter spec of pam_actuator: names, defaults, units, ranges, docs.

Every tunable number lives here once.  The spec feeds

* :class:`Settings`, the validated flat mapping from which the core's dataclasses are built,
* the ``ParameterDescriptor`` of every ROS node (description, range, read-only),
* the YAML files in ``config/`` (tests check them against it) and docs/parameters.md.

Parameter names are dotted (``controller.kp``), which is how ROS 2 flattens nested YAML, so the
same file works with ``--ros-args --params-file`` and with the offline tools.  Every reader of
such a file goes through :func:`read_parameter_file`.  The ROS nodes' own parameters (driver,
lockstep, ...) are a spec of the same form beside the nodes,
``pam_actuator.nodes.params.NODE_SPEC``; a caller that takes them passes it as ``extra``.
The hardware interface's safety settings (safe state, ramps, command timeout) are
:data:`SUPERVISOR_SPEC`, here because the ROS-free supervisor is built from them; the nodes'
spec includes them.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

from .mas40 import mas40_params
from .model import (ATMOSPHERE_PA, CHAMBER_LAWS, COEFFICIENT_NAMES, HEAT_CAPACITY_RATIO,
                    VOLUME_NAMES, ZETA_DRY_AIR_PA)

__all__ = ['ParamSpec', 'ParameterError', 'SPEC', 'SUPERVISOR_SPEC', 'Settings',
           'check_cross', 'read_parameter_file', 'read_yaml', 'load_yaml_text',
           'load_parameter_file', 'node_matches', 'parse_override', 'muscle_keys', 'suggest',
           'CONTROLLER_TYPES', 'MAX_YAML_BYTES', 'layered', 'overridden']

INF = math.inf

#: The force controllers of ``controller.type`` (see :mod:`.controllers`).
CONTROLLER_TYPES = ('passivity', 'pid', 'pid_ff', 'leadlag')


class ParameterError(ValueError):
    """A parameter has an unknown name, a wrong type or a value outside its range."""


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, default, unit, allowed range and description.

    ``lo``/``hi`` are inclusive unless ``lo_open``/``hi_open``; ``choices`` restricts strings.
    ``read_only`` parameters cannot change while a node runs (model coefficients, identity, rates).
    """

    name: str
    default: Any
    unit: str
    description: str
    lo: float = -INF
    hi: float = INF
    lo_open: bool = False
    hi_open: bool = False
    read_only: bool = False
    choices: tuple[str, ...] = ()

    @property
    def kind(self) -> type:
        """Python type of the value: bool, int, float or str."""
        return type(self.default)

    def allowed(self) -> str:
        """The allowed values, as a human reads them."""
        if self.kind is bool:
            return 'true or false'
        if self.kind is str:
            if not self.choices:
                return 'a string'
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        left = '(' if self.lo_open else '['
        right = ')' if self.hi_open else ']'
        kind = 'an integer' if self.kind is int else 'a finite number'
        return f'{kind} in {left}{_fmt(self.lo)}, {_fmt(self.hi)}{right}'

    def validate(self, value: Any) -> Any:
        """Return ``value`` converted to this parameter's type, or raise ParameterError."""
        kind = self.kind
        if kind is bool:
            if isinstance(value, bool):
                return value
            if isinstance(value, str) and value.lower() in ('true', 'false'):
                return value.lower() == 'true'
            raise self._error(value)
        if kind is str:
            if not isinstance(value, str) or (self.choices and value not in self.choices):
                raise self._error(value)
            return value
        if isinstance(value, bool):
            raise self._error(value)
        try:
            number = float(value) if kind is float else value
            if kind is int:
                if isinstance(value, float) and value.is_integer():
                    number = int(value)
                elif isinstance(value, str):
                    number = int(value)
                elif not isinstance(value, int):
                    raise TypeError
        except (TypeError, ValueError):
            raise self._error(value) from None
        if not math.isfinite(number):
            raise self._error(value)
        if (number < self.lo or number > self.hi or (self.lo_open and number == self.lo)
                or (self.hi_open and number == self.hi)):
            raise self._error(value)
        return number

    def _error(self, value: Any) -> ParameterError:
        return ParameterError(f'{self.name} = {value!r}: must be {self.allowed()}')


def _fmt(x: float) -> str:
    if x == INF:
        return 'inf'
    if x == -INF:
        return '-inf'
    return f'{x:g}'


def muscle_keys(prefix: str, side: str) -> list[str]:
    """Parameter names of one muscle's constants, e.g. ``model.a.mu0``."""
    return [f'{prefix}.{side}.{n}' for n in COEFFICIENT_NAMES + VOLUME_NAMES]


_COEF_UNITS = {
    'mu0': 'm^2', 'mu1': 'm', 'mu2': '1', 'eta0': 'N', 'eta1': 'N/m', 'eta2': 'N/m^2',
    'eta3': 'N/m^3', 'eta4': 'N/m^4', 'eta5': 'N/m^(2/3)', 'lambda0': 'N', 'lambda1': 'N s/m',
    'lambda2': 'N s^2/m^2', 'lambda3': 'N', 'lambda4': 'm/s', 'v0': 'm^3', 'v1': 'm^2',
    'v2': 'm', 'v3': '1',
}


def _muscle_specs(prefix: str, side: str, who: str) -> list[ParamSpec]:
    nominal = mas40_params().as_dict()
    out = []
    for name in COEFFICIENT_NAMES + VOLUME_NAMES:
        lo, lo_open = (0.0, True) if name == 'lambda4' else (-INF, False)
        what = 'volume polynomial V(L)' if name.startswith('v') else 'eq. (1) constant'
        out.append(ParamSpec(f'{prefix}.{side}.{name}', nominal[name], _COEF_UNITS[name],
                             f'{who} muscle {side}: {what} {name}', lo=lo, lo_open=lo_open,
                             read_only=True))
    return out


def _build_spec() -> dict[str, ParamSpec]:
    s: list[ParamSpec] = [
        # -- geometry, eq. (3)-(6) ------------------------------------------------------------
        ParamSpec('geometry.pulley_radius_m', 0.02, 'm', 'pulley radius r of eq. (3)-(6)',
                  0.0, 0.5, lo_open=True, read_only=True),
        ParamSpec('geometry.length_a_m', 0.27, 'm', 'L0a: length of muscle a at theta0',
                  0.0, 2.0, lo_open=True, read_only=True),
        ParamSpec('geometry.length_b_m', 0.27, 'm', 'L0b: length of muscle b at theta0',
                  0.0, 2.0, lo_open=True, read_only=True),
        ParamSpec('geometry.theta0_rad', 0.0, 'rad', 'theta0 of eq. (3)', -math.pi, math.pi,
                  read_only=True),
        # -- the controller's model ---------------------------------------------------------
        ParamSpec('model.zeta_pa', ZETA_DRY_AIR_PA, 'Pa',
                  'zeta = rho*R_sp*T of eq. (15)/(36), in the unit of P (gauge Pa)',
                  0.0, 1e7, lo_open=True, read_only=True),
        ParamSpec('model.chamber_law', 'isothermal', '',
                  'dP/dL of eq. (15) in the allocator and the stiffness estimate: paper (eq. '
                  '(36), (zeta - P) V\'/V) or the gas law P_abs V^n = const, -n (P + P_atm) '
                  'V\'/V, with n = 1 (isothermal), 1.4 (adiabatic) or model.polytropic_index '
                  '(polytropic); see docs/stiffness.md', choices=CHAMBER_LAWS, read_only=True),
        ParamSpec('model.atmosphere_pa', ATMOSPHERE_PA, 'Pa',
                  'P_atm of the gas chamber laws (absolute = gauge + this)', 0.0, 2e5,
                  lo_open=True, read_only=True),
        ParamSpec('model.polytropic_index', HEAT_CAPACITY_RATIO, '1',
                  'n of the polytropic chamber law (model.chamber_law: polytropic)', 1.0, 1.4,
                  read_only=True),
        ParamSpec('model.pressure_correction_s', 0.0, 's',
                  'load-cell correction of eq. (16): time constant of the low-pass of each '
                  'muscle\'s measured pressure minus the model\'s pressure at its measured '
                  'force, which the allocator adds to the model\'s pressures (0: off); '
                  'docs/stiffness.md', 0.0, 100.0),
        ParamSpec('model.friction_smoothing_mps', 0.005, 'm/s',
                  'v_s of sgn(L\') ~ tanh(L\'/v_s) in the controller\'s model', 0.0, 1.0,
                  lo_open=True, read_only=True),
        *_muscle_specs('model', 'a', 'controller model,'),
        *_muscle_specs('model', 'b', 'controller model,'),
        # -- limits --------------------------------------------------------------------------
        ParamSpec('limits.pressure_max_pa', 8.0e5, 'Pa',
                  'highest pressure command (valve range or muscle rating, the lower)',
                  0.0, 1.0e6, lo_open=True),
        ParamSpec('limits.force_min_n', 20.0, 'N',
                  'lowest force reference per muscle (keeps the cables taut)', 0.0, 2000.0),
        ParamSpec('limits.torque_max_nm', 70.0, 'N m', 'largest |torque reference|',
                  0.0, 500.0, lo_open=True),
        ParamSpec('limits.stiffness_min_nm_per_rad', 0.0, 'N m/rad',
                  'lowest stiffness reference accepted', 0.0, 1000.0),
        ParamSpec('limits.stiffness_max_nm_per_rad', 200.0, 'N m/rad',
                  'highest stiffness reference accepted', 0.0, 5000.0, lo_open=True),
        ParamSpec('limits.degenerate_w', 1e-9, '1/m',
                  '|W_a + W_b| below which eq. (19) is treated as singular', 0.0, 1.0,
                  lo_open=True),
        ParamSpec('limits.angle_max_rad', 1.0, 'rad',
                  '|theta - theta0| beyond which the allocator\'s model is not trusted (the '
                  'angle is clamped to it and the allocation reported as clipped)', 0.0,
                  math.pi, lo_open=True),
        ParamSpec('limits.rate_max_mps', 2.0, 'm/s',
                  '|L\'| beyond which the allocator\'s friction model is not trusted (clamped, '
                  'reported as clipped)', 0.0, 100.0, lo_open=True),
        # -- force controller ----------------------------------------------------------------
        # Gains of C(s) and of the PID baselines: Ziegler-Nichols-like (section IV-B).  On the
        # twin the force loop with C = K_P (Xi = 1, T_D = 0) oscillates at K_u = 11.5 with
        # T_u = 21 ms; T_I = T_u/2, T_D = T_u/8 as in the ZN PID rule, K_P = 2.5 = 0.22 K_u
        # (ZN's 0.6 K_u detuned so that the loop stays stable with 6 ms more latency, as in a
        # real-time node suite at 500 Hz), Xi = 10, alpha = 0.3 (lead gain K_P/alpha = 8 at high
        # frequency, against load-cell noise).  docs/experiments.md "Gains" has the measurement.
        ParamSpec('controller.type', 'passivity', '',
                  'force controller: passivity (eq. 28 + C(s) of eq. 31) or a baseline',
                  choices=CONTROLLER_TYPES),
        ParamSpec('controller.rate_hz', 1000.0, 'Hz', 'control rate', 10.0, 10000.0,
                  read_only=True),
        ParamSpec('controller.valve_time_constant_s', 0.04, 's',
                  'epsilon of eq. (21) in the controller\'s valve model', 0.0, 1.0),
        ParamSpec('controller.valve_delay_s', 0.0, 's',
                  'passivity: the valve\'s dead time, fed forward as delay_s * dF_r/dt (F_r '
                  'taken that far ahead); 0: eq. (28) as printed', 0.0, 0.1),
        ParamSpec('controller.kp', 2.5, '1', 'K_P of C(s), eq. (31)', 0.0, 1000.0),
        ParamSpec('controller.ti_s', 0.0105, 's', 'T_I of C(s), eq. (31)', 0.0, 100.0,
                  lo_open=True),
        ParamSpec('controller.td_s', 0.0026, 's', 'T_D of C(s), eq. (31); 0 <= T_D < T_I',
                  0.0, 100.0),
        ParamSpec('controller.xi', 10.0, '1', 'Xi of C(s), eq. (31): limits the integral action',
                  1.0, 1e6),
        ParamSpec('controller.alpha', 0.3, '1',
                  'alpha of C(s), eq. (31): derivative low-pass; > 0 when T_D > 0', 0.0, 1.0,
                  hi_open=True),
        ParamSpec('controller.force_reference_filter_s', 0.002, 's',
                  'time constant of the low-pass on dF_r/dt (0: plain difference)', 0.0, 1.0),
        ParamSpec('controller.rate_filter_s', 0.005, 's',
                  'time constant of the filtered differentiators of L\' and L\'\'', 0.0, 1.0),
        ParamSpec('controller.accel_limit_mps2', 5.0, 'm/s^2',
                  'bound on |L\'\'| used in d(gamma)/dt, against encoder noise', 0.0, 1000.0),
        ParamSpec('controller.probe_notch_hz', 0.0, 'Hz',
                  'stiffness probe: notch the force controller\'s inputs (force, pressure, '
                  'length, rate) at this frequency so that it does not fight the probe, and the '
                  'joint presents its own stiffness there (0: off); docs/stiffness.md',
                  0.0, 1000.0),
        ParamSpec('controller.probe_notch_q', 2.0, '1',
                  'stiffness probe: quality factor of that notch (centre over width)',
                  0.5, 50.0),
        ParamSpec('controller.pid_kp', 2.5, '1', 'PID proportional gain (force to force)',
                  0.0, 1000.0),
        ParamSpec('controller.pid_ti_s', 0.0105, 's', 'PID integral time', 0.0, 100.0,
                  lo_open=True),
        ParamSpec('controller.pid_td_s', 0.0026, 's', 'PID derivative time', 0.0, 100.0),
        ParamSpec('controller.pid_derivative_n', 10.0, '1',
                  'PID derivative filter: T_D*s/(1 + T_D/N*s)', 1.0, 1000.0),
        # -- sensor-fault detection (supervisor.detector), injection (sim.faults) -----------------
        ParamSpec('faults.force_min_n', -200.0, 'N',
                  'lowest plausible load-cell reading; below it the reading is out of range',
                  -1e5, 1e5),
        ParamSpec('faults.force_max_n', 8000.0, 'N',
                  'highest plausible load-cell reading; above it the reading is out of range',
                  -1e5, 1e5),
        ParamSpec('faults.pressure_min_pa', -20000.0, 'Pa',
                  'lowest plausible pressure reading (gauge); below it out of range', -1e6, 1e6),
        ParamSpec('faults.pressure_max_pa', 850000.0, 'Pa',
                  'highest plausible pressure reading (gauge); above it out of range', -1e6, 1e7),
        ParamSpec('faults.angle_max_rad', 1.2, 'rad',
                  'largest plausible |theta - theta0|; beyond it the encoder is out of range',
                  0.0, 2 * math.pi, lo_open=True),
        ParamSpec('faults.joint_rate_max_rad_s', 50.0, 'rad/s',
                  'fastest physical joint rate: a larger angle step between two samples is an '
                  'encoder jump', 0.0, 1e4, lo_open=True),
        ParamSpec('faults.frozen_samples', 50, 'samples',
                  'a force or pressure reading that does not change for this many samples is '
                  'frozen (0: check off)', 0, 1000000),
        ParamSpec('faults.frozen_force_tolerance_n', 0.01, 'N',
                  'load-cell change that still counts as no change (below the noise)', 0.0, 1e4),
        ParamSpec('faults.frozen_pressure_tolerance_pa', 1.0, 'Pa',
                  'pressure change that still counts as no change (below the noise)', 0.0, 1e6),
        ParamSpec('faults.model_window_samples', 50, 'samples',
                  'window of the mean load-cell-minus-model (eq. 1) force residual '
                  '(0: check off)', 0, 1000000),
        ParamSpec('faults.model_tolerance_n', 150.0, 'N',
                  'absolute part of the allowed mean force residual', 0.0, 1e5),
        ParamSpec('faults.model_tolerance_rel', 0.1, '1',
                  'part of the allowed mean force residual relative to the mean model force',
                  0.0, 10.0),
        ParamSpec('faults.pressure_deficit_pa', 1.0e5, 'Pa',
                  'shortfall of the measured pressure below the valve model (eq. 21) that '
                  'counts toward a supply fault', 0.0, 1e6, lo_open=True),
        ParamSpec('faults.pressure_deficit_samples', 20, 'samples',
                  'consecutive samples of pressure shortfall that make a supply fault '
                  '(0: check off)', 0, 1000000),
        ParamSpec('faults.valve_slew_pa_per_s', 4.0e6, 'Pa/s',
                  'rated pressure slew of the valves: bounds the rate of the valve model',
                  0.0, 1e9, lo_open=True),
        ParamSpec('faults.valve_watchdog_s', 0.02, 's',
                  'twin only: the valve firmware vents if no fresh command for this long '
                  '(0: no watchdog)', 0.0, 10.0, read_only=True),
        ParamSpec('faults.twin_write_log', '', '',
                  'twin only: file to which every valve write is appended as time_s,P_a,P_b,'
                  'wall_s (tests read it); empty: none', read_only=True),
        ParamSpec('faults.inject', '', '',
                  'twin only: faults to inject, KIND[:CHANNEL][=VALUE]@[+]START[..END]; ... '
                  '(twin time, s; + counts from the first pressurised write; see sim.faults)',
                  read_only=True),
        # -- the stiffness probe's outer loop (offline loop) ----------------------------------
        ParamSpec('probe.stiffness_loop_s', 0.0, 's',
                  'time constant of the slow outer loop that adds to the stiffness reference '
                  'what the stiffness probe measures missing (0: off; needs the probe on); '
                  'docs/stiffness.md', 0.0, 100.0),
        ParamSpec('probe.stiffness_loop_limit_nm_per_rad', 20.0, 'N m/rad',
                  'largest correction of that loop', 0.0, 200.0, lo_open=True),
        # -- the simulated twin --------------------------------------------------------------
        ParamSpec('twin.seed', 1, '', 'seed of the twin\'s truth draw and sensor noise', 0,
                  2 ** 31 - 1),
        ParamSpec('twin.truth_spread', 0.03, '1',
                  'relative spread of the twin\'s true muscle terms around twin.a/b', 0.0, 0.5),
        ParamSpec('twin.substeps', 2, '', 'physics steps per control period', 1, 100),
        ParamSpec('twin.valve_time_constant_s', 0.04, 's',
                  'true valve lag epsilon, eq. (21)', 0.0, 1.0, lo_open=True),
        ParamSpec('twin.valve_delay_s', 0.005, 's', 'valve transport delay', 0.0, 0.5),
        ParamSpec('twin.valve_second_lag_s', 0.0, 's',
                  'an unmodelled first-order lag of the valve (pilot, spool), on the command '
                  'it follows; 0: none', 0.0, 0.2),
        ParamSpec('twin.valve_slew_pa_per_s', 4.0e6, 'Pa/s', 'valve pressure slew limit',
                  0.0, 1e9, lo_open=True),
        ParamSpec('twin.valve_pressure_max_pa', 8.0e5, 'Pa', 'valve output range (0-8 bar)',
                  0.0, 1.0e6, lo_open=True),
        ParamSpec('twin.supply_pressure_pa', 8.0e5, 'Pa',
                  'supply pressure P_h; the valve cannot exceed it', 0.0, 1.0e6),
        ParamSpec('twin.atmosphere_pa', 101325.0, 'Pa', 'ambient pressure (gas law)',
                  0.0, 2e5, lo_open=True),
        ParamSpec('twin.valve_model', 'first_order', '',
                  'servo valve of the twin: first_order (delay, eq. (21) lag, slew) or flow '
                  '(regulator, ISO 6358 orifices, polytropic chamber, supply droop)',
                  choices=('first_order', 'flow'), read_only=True),
        ParamSpec('twin.valve_flow_nl_per_min', 1000.0, 'Nl/min',
                  'flow valve: rated flow of the supply orifice, 6 to 5 bar gauge',
                  0.0, 1e5, lo_open=True),
        ParamSpec('twin.valve_exhaust_flow_nl_per_min', 1000.0, 'Nl/min',
                  'flow valve: rated flow of the exhaust orifice, 6 to 5 bar gauge',
                  0.0, 1e5, lo_open=True),
        ParamSpec('twin.valve_critical_ratio', 0.4, '1',
                  'flow valve: ISO 6358 critical pressure ratio b of every orifice', 0.0, 0.95),
        ParamSpec('twin.valve_band_pa', 5.0e4, 'Pa',
                  'flow valve: pressure error that opens the regulator\'s poppet fully',
                  0.0, 1e6, lo_open=True),
        ParamSpec('twin.valve_poppet_time_constant_s', 0.005, 's',
                  'flow valve: lag of the poppet (solenoid and armature)', 0.0, 1.0,
                  lo_open=True),
        ParamSpec('twin.hose_length_m', 1.0, 'm',
                  'flow valve: hose from valve to muscle (volume and transport delay)',
                  0.0, 20.0),
        ParamSpec('twin.hose_inner_diameter_m', 0.0057, 'm', 'flow valve: hose bore',
                  0.0, 0.05),
        ParamSpec('twin.air_temperature_k', 278.15, 'K',
                  'flow valve: temperature of the supply air (orifice flow, speed of sound)',
                  200.0, 400.0),
        ParamSpec('twin.supply_flow_nl_per_min', 2000.0, 'Nl/min',
                  'flow valve: rated flow of the supply line both valves share (its droop)',
                  0.0, 1e5, lo_open=True),
        ParamSpec('twin.polytropic_index', 1.0, '1',
                  'n of P_abs*V^n = const for the air in a muscle (1: isothermal)', 1.0, 1.4),
        ParamSpec('twin.friction_smoothing_mps', 0.0005, 'm/s',
                  'v_s regularising sgn(L\') in the twin\'s truth', 0.0, 1.0, lo_open=True),
        ParamSpec('twin.link_locked', True, '', 'link locked (torque tests) or free'),
        ParamSpec('twin.lock_angle_rad', 0.0, 'rad', 'joint angle of the locked link',
                  -1.5, 1.5),
        ParamSpec('twin.stiffness_probe_amplitude_rad', 0.0, 'rad',
                  'stiffness probe: amplitude of the sine a motor imposes on the locked link\'s '
                  'angle (0: off); see docs/stiffness.md', 0.0, 0.1),
        ParamSpec('twin.stiffness_probe_frequency_hz', 100.0, 'Hz',
                  'stiffness probe: frequency of that sine, above the force loop\'s bandwidth',
                  1.0, 200.0),
        ParamSpec('twin.initial_angle_rad', 0.0, 'rad', 'initial joint angle of the free link',
                  -1.5, 1.5),
        ParamSpec('twin.link_mass_kg', 0.9, 'kg', 'link mass (uniform rod)', 0.0, 100.0),
        ParamSpec('twin.link_length_m', 0.35, 'm', 'link length (pivot to tip)', 0.0, 5.0,
                  lo_open=True),
        ParamSpec('twin.tip_mass_kg', 0.0, 'kg', 'tip mass (7.5 kg in the gravity test)',
                  0.0, 100.0),
        ParamSpec('twin.joint_inertia_kgm2', 0.002, 'kg m^2',
                  'inertia of pulley and joint about the axis, besides link and tip', 0.0, 10.0),
        ParamSpec('twin.joint_damping_nms_per_rad', 0.3, 'N m s/rad', 'joint viscous damping',
                  0.0, 100.0),
        ParamSpec('twin.joint_coulomb_nm', 0.5, 'N m', 'joint Coulomb friction (bearings, cable)',
                  0.0, 100.0),
        ParamSpec('twin.joint_limit_rad', 0.9, 'rad', 'mechanical end stops at +-this angle',
                  0.0, 1.5, lo_open=True),
        ParamSpec('twin.horizontal_angle_rad', 0.0, 'rad',
                  'joint angle at which the link is horizontal (gravity torque largest)',
                  -math.pi, math.pi),
        ParamSpec('twin.gravity_mps2', 9.81, 'm/s^2', 'gravity', 0.0, 20.0),
        ParamSpec('twin.encoder_counts_per_rev', 16384, '', 'encoder resolution', 16, 2 ** 30),
        ParamSpec('twin.force_noise_n', 2.0, 'N', 'load-cell noise (standard deviation)',
                  0.0, 1000.0),
        ParamSpec('twin.force_bias_n', 3.0, 'N', 'load-cell bias, drawn in [-this, this]',
                  0.0, 1000.0),
        ParamSpec('twin.pressure_noise_pa', 500.0, 'Pa', 'pressure sensor noise (std)',
                  0.0, 1e5),
        *_muscle_specs('twin', 'a', 'twin nominal truth,'),
        *_muscle_specs('twin', 'b', 'twin nominal truth,'),
    ]
    return {p.name: p for p in s}


#: All parameters by dotted name.
SPEC: dict[str, ParamSpec] = _build_spec()


def _supervisor_spec() -> dict[str, ParamSpec]:
    # with limits.pressure_max_pa and controller.rate_hz of SPEC: the supervisor's settings
    s = [
        ParamSpec('safe_state', 'vent', '', 'hardware_interface: what the valves do when not '
                  'enabled: vent (ramp to 0 Pa), hold (keep the pressures measured on entry) or '
                  'cocontract (ramp to safe_cocontract_pa)',
                  choices=('vent', 'hold', 'cocontract')),
        ParamSpec('safe_ramp_s', 0.2, 's', 'hardware_interface: duration of the ramp into the '
                  'vent or cocontract safe state (0: at once)', 0.0, 10.0),
        ParamSpec('safe_cocontract_pa', 1.0e5, 'Pa', 'hardware_interface: pressure of both '
                  'muscles in the cocontract safe state', 0.0, 1.0e6),
        ParamSpec('enable_ramp_s', 0.2, 's', 'hardware_interface: after enable, the commands '
                  'are blended in from the measured pressures over this time (0: at once)',
                  0.0, 10.0),
        ParamSpec('command_timeout_s', 0.025, 's', 'hardware_interface: safe state (fault) '
                  'when no fresh pressure command has come for this long: the newest command '
                  'answers a sample (its stamp) more than this before the newest sample; until '
                  'then the last good command is held', 0.0, 10.0, lo_open=True),
        ParamSpec('monitor_torque_margin_nm', 15.0, 'N m', 'hardware_interface: the '
                  'independent monitor latches a fault when the torque from the measured forces '
                  'exceeds limits.torque_max_nm by more than this for monitor_periods samples '
                  'in a row, whoever commanded it', 0.0, 1.0e4),
        ParamSpec('monitor_pressure_margin_pa', 0.5e5, 'Pa', 'hardware_interface: the same for '
                  'a measured pressure above limits.pressure_max_pa by more than this',
                  0.0, 1.0e7),
        ParamSpec('monitor_periods', 5, '', 'hardware_interface: samples in a row beyond a '
                  'monitor limit before the fault (0: the monitor is off)', 0, 10000),
        ParamSpec('setpoint_watchdog_s', 0.0, 's', 'hardware_interface, remote use: while '
                  'enabled, no message on torque_reference or stiffness_reference for this long '
                  'latches a fault (the commander or its link is gone); enable starts the clock '
                  'afresh; any publisher keeps it alive (liveness, not authority); 0: off',
                  0.0, 3600.0),
    ]
    return {p.name: p for p in s}


#: The hardware interface's safety settings, from which ``supervisor.SupervisorConfig`` is
#: built.  They are node parameters (``nodes.params.NODE_SPEC`` includes them), not offline
#: settings: :class:`Settings` does not hold them.
SUPERVISOR_SPEC: dict[str, ParamSpec] = _supervisor_spec()


class Settings:
    """A validated, flat set of parameter values, every name in :data:`SPEC`.

    Parameters
    ----------
    values : mapping, optional
        Values overriding the defaults; each is validated against the spec.
    """

    def __init__(self, values: Mapping[str, Any] | None = None) -> None:
        self._values = {name: p.default for name, p in SPEC.items()}
        if values:
            self._values.update(self._checked(values))
        check_cross(self._values)

    @staticmethod
    def _checked(values: Mapping[str, Any]) -> dict[str, Any]:
        out = {}
        for key, value in values.items():
            if key not in SPEC:
                raise ParameterError(f'unknown parameter {key!r}' + suggest(key))
            out[key] = SPEC[key].validate(value)
        return out

    def __getitem__(self, name: str) -> Any:
        return self._values[name]

    def as_dict(self) -> dict[str, Any]:
        """All values by dotted name."""
        return dict(self._values)

    def section(self, prefix: str) -> dict[str, Any]:
        """Values under ``prefix.``, with the prefix removed."""
        n = len(prefix) + 1
        return {k[n:]: v for k, v in self._values.items() if k.startswith(prefix + '.')}

    def replace(self, values: Mapping[str, Any]) -> 'Settings':
        """A copy with ``values`` applied (validated)."""
        merged = dict(self._values)
        merged.update(self._checked(values))
        return Settings(merged)

    @classmethod
    def from_files(cls, paths: Iterable[str | Path] = (),
                   overrides: Mapping[str, Any] | None = None,
                   extra: Mapping[str, ParamSpec] | None = None) -> 'Settings':
        """Defaults, then each parameter file in order (every section), then ``overrides``.

        Names of ``extra`` (a caller's own spec, e.g. the nodes') are validated and left out:
        a file written for the node suite serves the offline tools too.
        """
        values: dict[str, Any] = {}
        for path in paths:
            values.update({k: v for k, v in load_parameter_file(path, extra).items()
                           if k in SPEC})
        if overrides:
            values.update(overrides)
        return cls(values)


def layered(base: Settings, own: Mapping[str, Any],
            overrides: Mapping[str, Any] | None = None) -> Settings:
    """The one parameter precedence rule, lowest first: the spec's defaults, the parameter
    files (both already in ``base``), ``own`` (a scenario's ``set:``, or the fixed set-up of a
    command such as ``tune``'s locked link), then ``overrides`` (the command line: ``--set``,
    ``--controller``).

    The layers are merged before validation, so only the final combination must pass
    :func:`check_cross`.
    """
    return base.replace({**own, **(overrides or {})})


def overridden(own: Mapping[str, Any],
               overrides: Mapping[str, Any]) -> list[tuple[str, Any, Any]]:
    """``(key, own value, winning value)`` for each key of ``own`` that ``overrides`` changes."""
    return [(key, own[key], value) for key, value in overrides.items()
            if key in own and value != own[key]]


def check_cross(values: Mapping[str, Any]) -> None:
    """Constraints between parameters (eq. 31 and the limits); raise :class:`ParameterError`."""
    ti, td = values['controller.ti_s'], values['controller.td_s']
    alpha = values['controller.alpha']
    if not td < ti:
        raise ParameterError(f'controller.td_s = {td!r}: must be < controller.ti_s = {ti!r} '
                             '(eq. 31: 0 <= T_D < T_I)')
    if td > 0.0 and alpha <= 0.0:
        raise ParameterError(f'controller.alpha = {alpha!r}: must be in (0, 1) when '
                             'controller.td_s > 0 (a lead with alpha = 0 is improper and its '
                             'Tustin form has a pole at z = -1)')
    lo, hi = values['limits.stiffness_min_nm_per_rad'], values['limits.stiffness_max_nm_per_rad']
    if not lo < hi:
        raise ParameterError(f'limits.stiffness_min_nm_per_rad = {lo!r}: must be < '
                             f'limits.stiffness_max_nm_per_rad = {hi!r}')
    for what, unit in (('force', 'n'), ('pressure', 'pa')):
        lo, hi = values[f'faults.{what}_min_{unit}'], values[f'faults.{what}_max_{unit}']
        if not lo < hi:
            raise ParameterError(f'faults.{what}_min_{unit} = {lo!r}: must be < '
                                 f'faults.{what}_max_{unit} = {hi!r}')
    if values['limits.pressure_max_pa'] > values['twin.valve_pressure_max_pa'] + 1e-9:
        raise ParameterError(f'limits.pressure_max_pa = {values["limits.pressure_max_pa"]!r}: '
                             f'must be <= twin.valve_pressure_max_pa = '
                             f'{values["twin.valve_pressure_max_pa"]!r}')


def suggest(key: str, spec: Mapping[str, ParamSpec] | None = None) -> str:
    """`` (did you mean 'NAME'?)`` for the closest name in ``spec`` (default: the core
    spec), or ''."""
    import difflib

    close = difflib.get_close_matches(key, (SPEC if spec is None else spec).keys(), n=1)
    return f' (did you mean {close[0]!r}?)' if close else ''


def _flatten(tree: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, Mapping):
            out.update(_flatten(value, name))
        else:
            out[name] = value
    return out


def node_matches(pattern: str, node: str) -> bool:
    """Tell whether the node pattern of a parameter-file section applies to a node.

    Parameters
    ----------
    pattern : str
        The section's node name as written, namespaces joined by ``/`` (``/**``,
        ``/knee/allocator``, ``allocator``, ``/**/allocator``, ``/*/allocator``).
    node : str
        The node's fully qualified name, e.g. ``/knee/allocator`` (a leading ``/`` may be
        left out).

    Notes
    -----
    As rclpy matches them: ``/**`` stands for any number of namespace levels (none too),
    ``/*`` for exactly one, and a name without a leading ``/`` is absolute.
    """
    parts = re.split(r'(/\*\*|/\*)', '/' + pattern.lstrip('/'))
    regex = ''.join(_WILDCARDS.get(p, re.escape(p)) for p in parts)
    return re.fullmatch(regex, '/' + node.lstrip('/'), re.ASCII) is not None


_WILDCARDS = {'/**': r'(/\w+)*', '/*': r'(/\w+)'}


def _has_section(tree: Any) -> bool:
    """True if a ``ros__parameters`` key is somewhere in the mapping ``tree``."""
    return isinstance(tree, Mapping) and (
        'ros__parameters' in tree or any(_has_section(v) for v in tree.values()))


def _sections(path: Path, tree: Mapping[str, Any]) -> list[tuple[str, Mapping[str, Any]]]:
    """The (node pattern, ros__parameters) pairs of a ROS 2 parameter file, in file order.

    A section is ``NODE: {ros__parameters: {...}}``; ``NODE`` may be nested in namespace
    keys (``knee: {allocator: {ros__parameters: ...}}`` is ``knee/allocator``).
    """
    out: list[tuple[str, Mapping[str, Any]]] = []

    def walk(name: str, value: Any) -> None:
        if not _has_section(value):
            raise ParameterError(f'{path}: section {name!r} has no ros__parameters')
        if 'ros__parameters' not in value:
            for key, child in value.items():
                walk(f'{name.rstrip("/")}/{str(key).strip("/")}', child)
            return
        others = sorted(str(k) for k in value if k != 'ros__parameters')
        if others:
            raise ParameterError(f'{path}: section {name!r}: {others[0]!r} beside '
                                 'ros__parameters (only ros__parameters may be there)')
        params = value['ros__parameters'] or {}
        if not isinstance(params, Mapping):
            raise ParameterError(f'{path}: section {name!r}: ros__parameters must be a '
                                 f'mapping of names to values, not {params!r}')
        out.append((name, params))

    for key, value in tree.items():
        walk(str(key), value)
    return out


#: The largest YAML file (parameters, scenarios) read, bytes: far above any real one, so that a
#: wrong file is refused at once instead of parsed for minutes.
MAX_YAML_BYTES = 1 << 20

#: A number in exponent form without a dot (``1e308``, ``-2E-5``), which YAML 1.1 reads as a
#: string and YAML 1.2 and ROS 2's own parameter parser read as a number.
_EXPONENT_FLOAT = re.compile(r'^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$')
_LOADER = None


def yaml_loader():
    """The YAML loader of every file and value this package reads: the safe loader, in C
    (libyaml) where PyYAML has it, with ``1e308`` a number as ROS 2 reads it."""
    global _LOADER
    if _LOADER is None:
        import yaml

        base = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
        _LOADER = type('Loader', (base,), {})
        _LOADER.add_implicit_resolver('tag:yaml.org,2002:float', _EXPONENT_FLOAT,
                                      list('-+0123456789'))
    return _LOADER


def load_yaml_text(text: str) -> Any:
    """Parse one YAML document with :func:`yaml_loader` (``yaml.YAMLError`` if it is not)."""
    import yaml

    return yaml.load(text, Loader=yaml_loader())


def read_yaml(path: str | Path, what: str, error: type[Exception]) -> Any:
    """Read one YAML file; a file that cannot be read, is larger than :data:`MAX_YAML_BYTES`,
    is not UTF-8 or is not YAML raises ``error``.

    Parameters
    ----------
    path : str or Path
        The file.
    what : str
        What the file is, for the message (``'parameter file'``, ``'scenario file'``).
    error : exception class
        Raised with one line that names the file and what was wrong.

    Returns
    -------
    Any
        The document (None for an empty file).
    """
    import yaml

    try:
        with open(path, 'rb') as f:
            data = f.read(MAX_YAML_BYTES + 1)
    except OSError as e:
        raise error(f'{path}: cannot read {what} ({e.strerror})') from e
    if len(data) > MAX_YAML_BYTES:
        raise error(f'{path}: larger than {MAX_YAML_BYTES >> 20} MiB, the limit for a {what}')
    try:
        text = data.decode('utf-8')
    except UnicodeDecodeError as e:
        raise error(f'{path}: not UTF-8 text (byte 0x{data[e.start]:02x} at offset {e.start}); '
                    f'a {what} is UTF-8 YAML') from e
    try:
        return load_yaml_text(text)
    except yaml.YAMLError as e:
        raise error(f'{path}: not valid YAML ({" ".join(str(e).split())})') from e


def read_parameter_file(path: str | Path, node: str | None = None) -> dict[str, Any]:
    """Read a parameter file's values for one node, by dotted name, as written.

    The one reader of parameter files: the offline tools, the nodes' command-line check and
    ``bringup`` all read through it.  Nothing is validated here (see
    :func:`load_parameter_file`).

    Parameters
    ----------
    path : str or Path
        A file in the ROS 2 parameter-file format (``NODE: {ros__parameters: {...}}``, with
        ``/**`` and ``/*`` wildcards and namespaced node names, flat or nested), or plain
        nested YAML, which holds the values of every node.
    node : str, optional
        Fully qualified node name (``/knee/hardware_interface``): the values of the sections
        that match it (:func:`node_matches`) in file order, a later section winning, as rclpy
        applies one file.  None: every section, ``/**`` first, then file order (what the
        offline tools read: one process plays every node).

    Returns
    -------
    dict
        Values by dotted name (``controller.kp``), nested mappings flattened.

    Raises
    ------
    ParameterError
        The file cannot be read, is not YAML, is not a mapping, or has a section without
        ``ros__parameters``; the message names the file.

    Notes
    -----
    Across several files rcl orders the sections by the first appearance of each node
    pattern, so a later file's ``/**`` does not beat an earlier file's section for the node
    itself; the package's files use ``/**`` only.
    """
    path = Path(path)
    tree = read_yaml(path, 'parameter file', ParameterError)
    if tree is None:
        return {}
    if not isinstance(tree, Mapping):
        raise ParameterError(f'{path}: expected a mapping at the top level')
    if not _has_section(tree):
        return _flatten(tree)
    sections = _sections(path, tree)
    if node is None:
        sections.sort(key=lambda section: section[0] != '/**')
    else:
        sections = [s for s in sections if node_matches(s[0], node)]
    flat: dict[str, Any] = {}
    for _, params in sections:
        flat.update(_flatten(params))
    return flat


def load_parameter_file(path: str | Path, extra: Mapping[str, ParamSpec] | None = None,
                        node: str | None = None) -> dict[str, Any]:
    """Read a parameter file (:func:`read_parameter_file`) and validate each value.

    Parameters
    ----------
    path : str or Path
    extra : mapping of str to ParamSpec, optional
        A caller's own parameters besides :data:`SPEC`, validated against their spec and
        returned with the core's (the nodes pass
        :data:`pam_actuator.nodes.params.NODE_SPEC`; the offline tools pass it too, so that
        they take a file written for the node suite).
    node : str, optional
        Fully qualified node name whose sections to read; None: every section.

    Returns
    -------
    dict
        Validated values by dotted name (not yet checked against each other:
        :func:`check_cross`).

    Raises
    ------
    ParameterError
        Names the file, then the key: an unknown name (with a suggestion), or a value outside
        its range.
    """
    spec = {**extra, **SPEC} if extra else SPEC
    out = {}
    for key, value in read_parameter_file(path, node).items():
        if key not in spec:
            raise ParameterError(f'{path}: unknown parameter {key!r}' + suggest(key, spec))
        try:
            out[key] = spec[key].validate(value)
        except ParameterError as e:
            raise ParameterError(f'{path}: {e}') from None
    return out


def parse_override(text: str, spec: Mapping[str, ParamSpec] | None = None) -> tuple[str, Any]:
    """Parse one ``KEY=VALUE`` (``--set``) into a validated pair.

    ``spec`` defaults to :data:`SPEC`; tools that start nodes pass the nodes' own spec on
    top of it.
    """
    import yaml

    spec = SPEC if spec is None else spec
    if '=' not in text:
        raise ParameterError(f'--set {text!r}: expected KEY=VALUE')
    key, raw = text.split('=', 1)
    key = key.strip()
    if key not in spec:
        raise ParameterError(f'--set: unknown parameter {key!r}' + suggest(key, spec))
    try:
        value = load_yaml_text(raw)
    except yaml.YAMLError:
        value = raw
    if spec[key].kind is str:
        value = raw.strip()
    return key, spec[key].validate(value)
