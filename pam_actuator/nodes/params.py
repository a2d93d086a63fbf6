# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""ROS parameters of the nodes, declared from the one spec (``core.params.SPEC``).

Every parameter a node declares gets a ``ParameterDescriptor`` built from its
:class:`~pam_actuator.core.params.ParamSpec`: the description with its unit, a
``FloatingPointRange``/``IntegerRange`` from ``lo``/``hi``, the allowed strings in
``additional_constraints`` and ``read_only``.  Values come from ``--ros-args --params-file``
(and ``-p``); they are validated by the core validators (``ParamSpec.validate`` and
``check_cross``) when the node is built, and again by the on-set callback of a runtime
``ros2 param set``, which only validates; the post-set callback applies.

The nodes' own settings (lockstep, watchdogs, executors) are in :data:`NODE_SPEC`, in the same
form as the core spec; it includes the supervisor's (``core.params.SUPERVISOR_SPEC``: safe
state, ramps, command timeout), which the ROS-free supervisor is built from.  This module
imports no ROS until a node is built, so that the offline tools can pass :data:`NODE_SPEC` to
the core's readers and take a params file that sets them.
"""

from __future__ import annotations

import math
import sys
from typing import Any, Callable, Iterable, Sequence

from ..core.params import (SPEC, SUPERVISOR_SPEC, ParameterError, ParamSpec, Settings,
                           check_cross, load_parameter_file, load_yaml_text, suggest)

__all__ = ['NODE_SPEC', 'RCLPY_PARAMETERS', 'spec_of', 'descriptor', 'NodeParameters',
           'prevalidate_args']

_BIG = sys.float_info.max


def _node_spec() -> dict[str, ParamSpec]:
    s = [
        ParamSpec('muscle', '', '', 'force_controller: the muscle this process controls '
                  '(a: agonist, b: antagonist); required', choices=('a', 'b'), read_only=True),
        ParamSpec('robot_file', '', '', 'robot_interface: the robot file (YAML: the joints, '
                  'their namespaces and order; docs/robot.md); required', read_only=True),
        ParamSpec('driver', 'twin', '', 'hardware_interface: the driver; twin (the simulated '
                  'module) or the name of an entry point in the group pam_actuator.drivers',
                  read_only=True),
        ParamSpec('driver_config', '', '', 'hardware_interface: path of a driver-specific '
                  'configuration file, passed to the driver (empty: none)', read_only=True),
        ParamSpec('lockstep', False, '', 'hardware_interface: lockstep mode (simulated driver '
                  'only): publish /clock and step the twin once per answered sample; also '
                  'on with use_sim_time', read_only=True),
        ParamSpec('lockstep_patience_s', 1.0, 's', 'hardware_interface, lockstep: wall time to '
                  'wait for the pressure commands answering a sample before stepping on without '
                  'them (the command watchdog then counts in simulated time)', 0.001, 60.0),
        ParamSpec('auto_enable', False, '', 'hardware_interface: enable by itself once both '
                  'force controllers answer (allowed with the twin driver only; real I/O waits '
                  'for an explicit enable)', read_only=True),
        ParamSpec('autostart', True, '', 'hardware_interface: take the lifecycle transitions '
                  'at start by itself: configure, and with a simulated driver also activate '
                  '(real I/O is activated by a lifecycle manager or ros2 lifecycle set); false: '
                  'wait unconfigured for a lifecycle manager', read_only=True),
        *SUPERVISOR_SPEC.values(),
        ParamSpec('sample_timeout_periods', 10, '', 'force_controller: a sample older than '
                  'this many control periods by the node clock is stale: not answered, '
                  'reported on diagnostics', 1, 100000),
        ParamSpec('stamp_tolerance_s', 1.0, 's', 'force_controller, allocator: a sample or '
                  'reference stamped more than this after or before the node clock is refused '
                  'and counted (faults_stamp); it never becomes the reference time', 0.0,
                  3600.0, lo_open=True),
        ParamSpec('setpoint_rate_max_hz', 2000.0, 'Hz', 'allocator: more setpoint messages '
                  'per s than this on torque_reference or stiffness_reference is a flood: that '
                  'topic is not listened to for 1 s (the last valid setpoint holds), counted '
                  '(faults_setpoint_flood)', 1.0, 1.0e7),
        ParamSpec('setpoint_timeout_s', 0.0, 's', 'allocator: a setpoint older than this '
                  'expires (torque back to 0 N m, stiffness held); 0: setpoints hold forever',
                  0.0, 3600.0),
        ParamSpec('torque_slew_nm_per_s', 500.0, 'N m/s', 'allocator: slew-rate limit of the '
                  'torque reference', 0.0, 1.0e6, lo_open=True),
        ParamSpec('stiffness_slew_nm_per_rad_s', 500.0, 'N m/(rad s)', 'allocator: slew-rate '
                  'limit of the stiffness reference', 0.0, 1.0e6, lo_open=True),
        ParamSpec('diagnostics_rate_hz', 5.0, 'Hz', 'rate of the diagnostics messages',
                  0.1, 100.0, read_only=True),
        ParamSpec('executor', 'events', '', 'the executor that spins the node: events '
                  "(rclpy's EventsExecutor, callbacks dispatched in C++; less CPU per message) "
                  'or single (SingleThreadedExecutor)', choices=('events', 'single'),
                  read_only=True),
        ParamSpec('loop_pacing', 'timer', '', 'hardware_interface, real time: timer (an '
                  'executor timer ticks, on the absolute deadlines of its period) or deadline '
                  '(the spin loop waits for the middleware only until the next deadline, then '
                  'ticks); either way the deadlines that pass without a tick are counted. '
                  'timer measures better (docs/performance.md)', choices=('timer', 'deadline'),
                  read_only=True),
        ParamSpec('realtime_priority', 0, '', 'SCHED_FIFO priority (1-98) of the node process '
                  'in real-time runs (never in lockstep); 0: normal scheduling.  Opt in only '
                  'where the suite fits the CPUs: an overloaded real-time process starves '
                  'everything else.  Needs root, CAP_SYS_NICE or an rtprio limit; without, a '
                  'warning and normal priority', 0, 98, read_only=True),
        # declared by rclpy in every node, not by NodeParameters; here so that a params file
        # may set it and the checks know its type
        ParamSpec('use_sim_time', False, '', 'every node (declared by rclpy): the node clock '
                  'follows /clock; bringup and the launch file set it in lockstep'),
        ParamSpec('start_type_description_service', True, '', 'every node (declared by '
                  'rclpy): serve ~/get_type_description; in every `ros2 param dump`, so a node '
                  'starts from its own dump', read_only=True),
    ]
    return {p.name: p for p in s}


#: The ROS shell's parameters besides the core spec, in its form: the nodes' own (not used
#: offline) and those rclpy declares in every node (:data:`RCLPY_PARAMETERS`).
NODE_SPEC: dict[str, ParamSpec] = _node_spec()
#: Parameters that rclpy declares in every node itself (a file or ``-p`` may set them).
RCLPY_PARAMETERS = ('use_sim_time', 'start_type_description_service')


def spec_of(name: str) -> ParamSpec:
    """The spec of a core or node parameter; ``ParameterError`` for an unknown name."""
    if name in SPEC:
        return SPEC[name]
    if name in NODE_SPEC:
        return NODE_SPEC[name]
    raise ParameterError(f'unknown parameter {name!r}' + suggest(name, {**SPEC, **NODE_SPEC}))


#: Parameters that several nodes of a joint hold and that must agree among them: set at
#: start only (a runtime change is refused with the reason, on every node).
SHARED_PREFIX = 'limits.'


def descriptor(spec: ParamSpec, read_only: bool | None = None):
    """The ``ParameterDescriptor`` of one spec entry (description with unit, range, choices)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    unit = f' [{spec.unit}]' if spec.unit and spec.unit != '1' else ''
    d = ParameterDescriptor(
        name=spec.name, description=spec.description + unit,
        additional_constraints=f'must be {spec.allowed()}' + (
            '; set at start only (every node of the joint holds it)'
            if spec.name.startswith(SHARED_PREFIX) else ''),
        read_only=spec.read_only if read_only is None else read_only)
    if spec.kind is float:
        # ROS ranges are closed: open ends are enforced by the spec's validator.
        lo = -_BIG if spec.lo == -math.inf else float(spec.lo)
        hi = _BIG if spec.hi == math.inf else float(spec.hi)
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    elif spec.kind is int:
        lo = -2 ** 63 if spec.lo == -math.inf else int(spec.lo)
        hi = 2 ** 63 - 1 if spec.hi == math.inf else int(spec.hi)
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    return d


def _validated(values: dict[str, Any]) -> None:
    """Cross-checks of the core on a node's values merged over the defaults."""
    merged = {n: p.default for n, p in SPEC.items()}
    merged.update({k: v for k, v in values.items() if k in SPEC})
    check_cross(merged)


class NodeParameters:
    """Declare, validate and apply one node's parameters.

    Parameters
    ----------
    node : rclpy.node.Node
    names : iterable of str
        Core (``SPEC``) and node (``NODE_SPEC``) parameter names the node uses.
    apply : callable, optional
        Called by the post-set callback with ``{name: value}`` of the parameters just set
        (already validated); it rebuilds the node's core objects.
    read_only : iterable of str
        Names that this node declares read-only although the spec allows runtime changes
        (e.g. the twin's truth, built once).

    Raises
    ------
    ParameterError
        A value from the params file or ``-p`` is outside its range (names key, value and the
        allowed range), or the values break a cross-check.
    """

    def __init__(self, node, names: Iterable[str],
                 apply: Callable[[dict[str, Any]], None] | None = None,
                 read_only: Iterable[str] = ()) -> None:
        self.node = node
        self.names = list(dict.fromkeys(names))
        self._apply = apply
        forced_ro = set(read_only)
        overrides = getattr(node, '_parameter_overrides', {})
        self.values: dict[str, Any] = {}
        for name in self.names:
            spec = spec_of(name)
            value = spec.default
            if name in overrides:
                value = spec.validate(overrides[name].value)
                self._coerce_override(overrides, name, value)
            ro = True if name in forced_ro else None
            node.declare_parameter(name, value, descriptor(spec, ro))
            self.values[name] = spec.validate(node.get_parameter(name).value)
        _validated(self.values)
        self.settings = Settings({k: v for k, v in self.values.items() if k in SPEC})
        node.add_on_set_parameters_callback(self._on_set)
        if hasattr(node, 'add_post_set_parameters_callback'):
            node.add_post_set_parameters_callback(self._post_set)

    @staticmethod
    def _coerce_override(overrides, name: str, value: Any) -> None:
        """YAML ``rate_hz: 500`` is an integer; the declared type is float (rclpy refuses)."""
        from rclpy.parameter import Parameter

        if isinstance(value, float) and not isinstance(overrides[name].value, float):
            overrides[name] = Parameter(name, Parameter.Type.DOUBLE, value)

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def _on_set(self, params: Sequence):
        """Validate a runtime change with the core validators only (nothing is applied)."""
        from rcl_interfaces.msg import SetParametersResult

        try:
            merged = dict(self.values)
            for p in params:
                if p.name not in self.values:
                    if p.name in RCLPY_PARAMETERS:
                        continue
                    raise ParameterError(f'{p.name}: not a parameter of this node')
                merged[p.name] = spec_of(p.name).validate(p.value)
            _validated(merged)
            for name in merged:
                if name.startswith(SHARED_PREFIX) and merged[name] != self.values[name]:
                    raise ParameterError(
                        f'{name}: a limit that every node of the joint holds (hardware '
                        'interface, allocator, force controllers); a change on one node would '
                        'leave the joint with two sets of limits. Set it in a parameter file '
                        f'(or bringup --set {name}=VALUE) and restart the suite')
        except ParameterError as e:
            return SetParametersResult(successful=False, reason=str(e))
        return SetParametersResult(successful=True)

    def _post_set(self, params: Sequence) -> None:
        """Apply a validated change: store the values, rebuild the settings, tell the node."""
        changed = {}
        for p in params:
            if p.name in self.values:
                changed[p.name] = spec_of(p.name).validate(p.value)
        if not changed:
            return
        self.values.update(changed)
        self.settings = Settings({k: v for k, v in self.values.items() if k in SPEC})
        if self._apply is not None:
            try:
                self._apply(changed)
            except Exception as e:  # a running node never lets a callback raise
                self.node.get_logger().error(f'applying {sorted(changed)} failed: {e}')


def _ros_args(argv: Sequence[str]) -> list[list[str]]:
    """The argument lists after each ``--ros-args`` (up to ``--`` or the next one)."""
    out, current = [], None
    for arg in argv:
        if arg == '--ros-args':
            current = []
            out.append(current)
        elif arg == '--' and current is not None:
            current = None
        elif current is not None:
            current.append(arg)
    return out


def prevalidate_args(argv: Sequence[str]) -> dict[str, Any]:
    """Check the params files and ``-p`` values of a command line before ROS starts.

    rclpy's own parsing of a bad file ends in a long traceback; this names the key, the value
    and the allowed range instead.  Files are read by
    :func:`~pam_actuator.core.params.load_parameter_file` (every section: one process may
    hold several nodes) against the core spec and :data:`NODE_SPEC`, ``-p`` values by their
    spec, and the merged set by ``check_cross``.

    Returns
    -------
    dict
        The validated values by name (files in order, then ``-p``).

    Raises
    ------
    ParameterError
    """
    import yaml

    values: dict[str, Any] = {}
    for group in _ros_args(argv):
        i = 0
        while i < len(group):
            arg = group[i]
            if arg == '--params-file' and i + 1 < len(group):
                values.update(load_parameter_file(group[i + 1], NODE_SPEC))
                i += 2
                continue
            if arg in ('-p', '--param') and i + 1 < len(group):
                text = group[i + 1]
                if ':=' not in text:
                    raise ParameterError(f'-p {text!r}: expected NAME:=VALUE')
                name, raw = text.split(':=', 1)
                try:                             # an unknown name is refused, as in a file
                    spec = spec_of(name)
                except ParameterError as e:
                    raise ParameterError(f'-p {text!r}: {e}') from None
                try:
                    value = raw if spec.kind is str else load_yaml_text(raw)
                except yaml.YAMLError:
                    value = raw                  # the spec names what it wants
                values[name] = spec.validate(value)
                i += 2
                continue
            i += 1
    _validated(values)
    return values
