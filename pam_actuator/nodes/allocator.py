# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""``allocator``: torque and stiffness setpoints to the two force references (eq. 4-20).

On every ``joint_states`` sample it runs ``core.allocator.Allocator.step`` (the object of the
offline loop) at the measured angle and velocity and publishes ``force_references`` stamped
with that sample's stamp; on every ``muscle_pressures`` sample it publishes
``stiffness_estimate``, eq. (6) from the measured pressures at that sample's angle.

Setpoints (``torque_reference``, ``stiffness_reference``): the newest valid value holds until
replaced (``setpoint_timeout_s`` > 0 makes them expire).  A non-finite value or one outside
``[-limits.torque_max_nm, limits.torque_max_nm]`` / ``[limits.stiffness_min_nm_per_rad,
limits.stiffness_max_nm_per_rad]`` is refused: a throttled warning, a counter and WARN on
``diagnostics``; the last valid value stays.  The references follow the setpoints through a
slew-rate limit per sample.

The hardware state (``hardware_state``) gates the setpoints: while the hardware is not enabled
the references follow the measured torque and eq. (6) stiffness, so that enabling starts from
the measured state; setpoints are discarded when the hardware leaves ``enabled`` or reports a
fault, and setpoints that arrive during a fault are discarded too (nothing from before a fault
acts after it).  Setpoints that arrive while the hardware is disabled act after enable.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from typing import Any

from rclpy.node import Node

from ..core.allocator import Allocator
from ..core.params import SPEC
from .. import topics
from ..topics import NODE_NAMES
from .authority import VerifiedState
from .common import (ClockNs, Throttle, all_finite, end_process, guard_services, heard,
                     qos_diagnostics, qos_latched, qos_sample, qos_setpoint_input,
                     report_callback_fault, run_node, stamp_ns, status)
from .local import LocalTopics
from .params import NodeParameters

__all__ = ['AllocatorNode', 'main', 'PARAMETERS']

PARAMETERS = ([n for n in SPEC if n.startswith(('geometry.', 'model.', 'limits.'))]
              + ['controller.rate_hz', 'setpoint_timeout_s', 'setpoint_rate_max_hz',
                 'stamp_tolerance_s',
                 'torque_slew_nm_per_s',
                 'stiffness_slew_nm_per_rad_s', 'diagnostics_rate_hz', 'executor',
                 'realtime_priority'])

_KEEP = 32          # samples kept for matching joint_states and muscle_pressures by stamp


class AllocatorNode(LocalTopics, Node):
    """The allocator node (see the module docs).

    Parameters
    ----------
    node_name : str
    **node_kwargs
        Passed to ``rclpy.node.Node``.
    """

    def __init__(self, node_name: str = 'allocator', **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        self._clock_ns = ClockNs(self.get_clock())
        self.params = NodeParameters(self, PARAMETERS, apply=self._apply)
        self.allocator = Allocator.from_settings(self.params.settings)
        self.dt_s = 1.0 / self.params['controller.rate_hz']

        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64, String

        self._JointState, self._Float64 = JointState, Float64
        self._DiagnosticArray = DiagnosticArray
        self.pub_forces = self.create_publisher(JointState, topics.FORCE_REFERENCES, qos_latched())
        self.pub_k_est = self.create_publisher(Float64, topics.STIFFNESS_ESTIMATE, qos_sample())
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                              qos_diagnostics())
        #: the setpoint subscriptions (None while a flood is shut out), and the flood windows
        self._setpoint_subs: dict[str, Any] = {}
        self._flood: dict[str, list] = {}
        for which in ('torque', 'stiffness'):
            self._subscribe_setpoint(which)
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_joint, qos_sample())
        self.create_subscription(JointState, topics.MUSCLE_PRESSURES, self._on_pressures,
                                 qos_sample())
        self._state = VerifiedState(self, self.create_subscription(
            String, topics.HARDWARE_STATE, self._on_state, qos_latched(10)),
            NODE_NAMES['hardware_interface'])

        self.hardware_state = 'unknown'
        #: Setpoints in force: {'torque': (value, receipt ns) or None, 'stiffness': ...}.
        self.setpoints: dict[str, tuple[float, int] | None] = {'torque': None, 'stiffness': None}
        self.torque_ref_nm: float | None = None
        self.stiffness_ref_nm_per_rad: float | None = None
        self.allocation = None
        self._angles: OrderedDict[int, float] = OrderedDict()
        # pressures whose joint_states sample has not come yet (topics are not ordered)
        self._pending_pressures: OrderedDict[int, tuple[float, float]] = OrderedDict()
        self._k_est: float | None = None
        self._measured_torque = 0.0
        self.refused = {'torque': 0, 'stiffness': 0}
        self.faults = {'torque_reference': 0, 'stiffness_reference': 0, 'joint_states': 0,
                       'muscle_pressures': 0, 'hardware_state': 0, 'hardware_state_foreign': 0,
                       'stamp': 0, 'setpoint_flood': 0, 'callback': 0}
        self._warn_until_ns = 0
        self._expired = False
        self._sat = {'torque_clipped': 0, 'stiffness_clipped': 0, 'degenerate': 0,
                     'input_clipped': 0}
        self._samples = 0
        self._throttle = Throttle(1.0)
        from rclpy.clock import Clock, ClockType

        self.create_timer(1.0 / self.params['diagnostics_rate_hz'], self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        guard_services(self, self._throttle)
        p = self.params
        self.get_logger().info(
            f'limits: torque +-{p["limits.torque_max_nm"]:g} N m at <= '
            f'{p["torque_slew_nm_per_s"]:g} N m/s, stiffness '
            f'[{p["limits.stiffness_min_nm_per_rad"]:g}, {p["limits.stiffness_max_nm_per_rad"]:g}]'
            f' N m/rad at <= {p["stiffness_slew_nm_per_rad_s"]:g} N m/(rad s), force >= '
            f'{p["limits.force_min_n"]:g} N, pressure <= {p["limits.pressure_max_pa"]:g} Pa, '
            f'setpoint timeout {p["setpoint_timeout_s"]:g} s (0: off)')
        self._warn_offline_only()

    def _warn_offline_only(self) -> None:
        """Say so when a parameter that only the offline loop feeds is set."""
        if self.params['model.pressure_correction_s'] > 0.0:
            self.get_logger().warning(
                'model.pressure_correction_s > 0: the load-cell correction runs in the offline '
                'loop only; this node does not take the muscle forces and ignores it')

    def _apply(self, changed: dict[str, Any]) -> None:
        """Rebuild the allocator from the new settings (limits, model)."""
        self.allocator = Allocator.from_settings(self.params.settings)
        self.get_logger().info(f'parameters set: {changed}')
        self._warn_offline_only()

    # -- inputs ---------------------------------------------------------------------------
    def _limits(self, which: str) -> tuple[float, float]:
        p = self.params
        if which == 'torque':
            t = p['limits.torque_max_nm']
            return -t, t
        return p['limits.stiffness_min_nm_per_rad'], p['limits.stiffness_max_nm_per_rad']

    def _subscribe_setpoint(self, which: str) -> None:
        topic = topics.TORQUE_REFERENCE if which == 'torque' else topics.STIFFNESS_REFERENCE
        self._setpoint_subs[which] = self.create_subscription(
            self._Float64, topic, lambda m: self._on_setpoint(m, which), qos_setpoint_input())
        self._flood[which] = [0.0, 0]                  # window start (node clock, s), messages

    #: The window over which a setpoint topic's message rate is counted, s.
    FLOOD_WINDOW_S = 0.2
    #: How long a flooded setpoint topic is not listened to, s.
    FLOOD_BACKOFF_S = 1.0

    def _flooded(self, which: str) -> bool:
        """More than ``setpoint_rate_max_hz`` messages per s on this setpoint topic: stop
        listening to it for FLOOD_BACKOFF_S (the last valid setpoint holds), so that taking
        the flood does not starve the samples; counted (``faults_setpoint_flood``).  The rate
        is per second of the node clock: in lockstep the loop's own time, in which a suite
        that runs faster than real time gets its setpoints at the control rate."""
        now = self._now_ns() * 1e-9
        window = self._flood[which]
        if now - window[0] > self.FLOOD_WINDOW_S:
            window[0], window[1] = now, 0
        window[1] += 1
        if window[1] <= self.params['setpoint_rate_max_hz'] * self.FLOOD_WINDOW_S:
            return False
        self.faults['setpoint_flood'] += 1
        sub = self._setpoint_subs.pop(which, None)
        if sub is not None:
            self.destroy_subscription(sub)
            timer = []

            def again() -> None:
                self.destroy_timer(timer[0])
                self._subscribe_setpoint(which)

            from rclpy.clock import Clock, ClockType

            timer.append(self.create_timer(self.FLOOD_BACKOFF_S, again,
                                           clock=Clock(clock_type=ClockType.STEADY_TIME)))
            self.get_logger().warning(
                f'{which}_reference: more than {self.params["setpoint_rate_max_hz"]:g} '
                f'messages per s (a flood): not listened to for {self.FLOOD_BACKOFF_S:g} s, '
                f'keeping {self._setpoint_text(which)}')
        return True

    def _on_setpoint(self, msg, which: str) -> None:
        """torque_reference (N m) / stiffness_reference (N m/rad): validate, hold."""
        try:
            if which not in self._setpoint_subs or self._flooded(which):
                return
            value = msg.data
            lo, hi = self._limits(which)
            unit = 'N m' if which == 'torque' else 'N m/rad'
            if not (isinstance(value, float) and math.isfinite(value) and lo <= value <= hi):
                self.refused[which] += 1
                self.faults[f'{which}_reference'] += 1
                self._warn_until_ns = self._now_ns() + 1_000_000_000
                if self._throttle(which):
                    self.get_logger().warning(
                        f'{which}_reference = {value!r} {unit} refused: must be finite within '
                        f'[{lo:g}, {hi:g}]; keeping {self._setpoint_text(which)}')
                return
            if self.hardware_state == 'fault':
                if self._throttle(which + 'fault'):
                    self.get_logger().warning(f'{which}_reference = {value:g} {unit} discarded: '
                                              'the hardware is in fault; reset and enable first')
                return
            self.setpoints[which] = (value, self._now_ns())
            if which == 'torque':
                self._expired = False
        except Exception as e:
            self._callback_fault(f'{which}_reference', e)

    def _setpoint_text(self, which: str) -> str:
        sp = self.setpoints[which]
        return 'none' if sp is None else f'{sp[0]:g}'

    def _on_state(self, msg) -> None:
        """hardware_state, from the hardware interface only (see
        :class:`~pam_actuator.nodes.authority.VerifiedState`)."""
        try:
            if msg.data not in ('disabled', 'enabled', 'fault'):
                self.faults['hardware_state'] += 1
                return
            refused = self._state.refused
            new = self._state.offer(msg.data)
            if self._state.refused > refused:
                self.faults['hardware_state_foreign'] += 1
                if self._throttle('hardware_state_foreign'):
                    self.get_logger().warning(f'hardware_state {msg.data!r} refused: '
                                              f'{self._state.why}')
            if new is not None:
                self._set_state(new)
        except Exception as e:
            self._callback_fault('hardware_state', e)

    def _set_state(self, new: str) -> None:
        """The hardware's verified state: discard setpoints on leaving enabled or on a fault."""
        old = self.hardware_state
        self.hardware_state = new
        if new == 'fault' or (old == 'enabled' and new == 'disabled'):
            if any(v is not None for v in self.setpoints.values()):
                self.get_logger().info(f'hardware {old} -> {new}: setpoints discarded')
            self.setpoints = {'torque': None, 'stiffness': None}

    def _plausible(self, ns: int, topic: str) -> bool:
        """A stamp within ``stamp_tolerance_s`` of the node clock (unchecked before a
        simulated clock has started); else refused and counted (``faults_stamp``)."""
        now = self._now_ns()
        tolerance_ns = self.params['stamp_tolerance_s'] * 1e9
        if now == 0 or abs(ns - now) <= tolerance_ns:
            return True
        self.faults['stamp'] += 1
        self._warn_until_ns = now + 1_000_000_000
        if self._throttle('stamp'):
            self.get_logger().warning(
                f'{topic} stamped {ns * 1e-9:.9g} s refused: {(ns - now) * 1e-9:+.3g} s from the '
                f'node clock (allowed +-{tolerance_ns * 1e-9:g} s)')
        return False

    def _now_ns(self) -> int:
        return self._clock_ns()

    def _callback_fault(self, where: str, e: Exception) -> None:
        if report_callback_fault(self, where, e, self._throttle):
            self.faults['callback'] += 1

    # -- per sample -----------------------------------------------------------------------
    def _target(self, which: str, measured: float) -> float:
        """The value the reference moves toward: the setpoint when enabled, else measured."""
        lo, hi = self._limits(which)
        measured = min(max(measured, lo), hi)
        if self.hardware_state != 'enabled':
            return measured
        sp = self.setpoints[which]
        timeout = self.params['setpoint_timeout_s']
        if sp is not None and timeout > 0.0 and self._now_ns() - sp[1] > timeout * 1e9:
            self.setpoints[which] = sp = None
            self._expired = True
            self.get_logger().warning(f'{which}_reference expired (older than {timeout:g} s)')
            if which == 'torque':
                return 0.0
        if sp is None:
            current = self.torque_ref_nm if which == 'torque' else self.stiffness_ref_nm_per_rad
            if which == 'torque' and self._expired:
                return 0.0
            return measured if current is None else current
        return sp[0]

    def _slew(self, current: float | None, target: float, rate: float) -> float:
        if current is None:
            return target
        step = rate * self.dt_s
        return current + min(max(target - current, -step), step)

    def _on_joint(self, msg) -> None:
        """joint_states sample: allocate and publish the force references with its stamp."""
        try:
            if not (len(msg.position) >= 1 and len(msg.velocity) >= 1 and len(msg.effort) >= 1
                    and all_finite((msg.position[0], msg.velocity[0], msg.effort[0]))):
                self.faults['joint_states'] += 1
                if self._throttle('joint_states'):
                    self.get_logger().warning('joint_states sample refused: not finite or empty')
                return
            waiting = self._state.take()                # a state whose publisher is paired now
            if waiting is not None:
                self._set_state(waiting)
            theta, rate, torque = msg.position[0], msg.velocity[0], msg.effort[0]
            ns = stamp_ns(msg.header.stamp)
            if not self._plausible(ns, 'joint_states'):
                return
            self._angles[ns] = theta
            while len(self._angles) > _KEEP:
                self._angles.popitem(last=False)
            waiting = self._pending_pressures.pop(ns, None)
            if waiting is not None:
                self._estimate(waiting, theta)
            self._measured_torque = torque
            k_meas = self._k_est if self._k_est is not None else self._limits('stiffness')[0]
            p = self.params
            self.torque_ref_nm = self._slew(
                self.torque_ref_nm if self.hardware_state == 'enabled' else None,
                self._target('torque', torque), p['torque_slew_nm_per_s'])
            self.stiffness_ref_nm_per_rad = self._slew(
                self.stiffness_ref_nm_per_rad if self.hardware_state == 'enabled' else None,
                self._target('stiffness', k_meas), p['stiffness_slew_nm_per_rad_s'])
            a = self.allocator.step(self.torque_ref_nm, self.stiffness_ref_nm_per_rad, theta, rate)
            self.allocation = a
            for key in self._sat:
                self._sat[key] += bool(getattr(a, key))
            self._samples += 1
            out = self._JointState()
            out.header.stamp = msg.header.stamp
            out.name = list(topics.MUSCLE_NAMES)
            out.effort = [a.force_a_n, a.force_b_n]
            self.pub_forces.publish(out)
        except Exception as e:
            self._callback_fault('joint_states', e)

    def _on_pressures(self, msg) -> None:
        """muscle_pressures sample: eq. (6) at the angle of the same sample."""
        try:
            if not (len(msg.effort) >= 2 and all_finite(msg.effort[:2])):
                self.faults['muscle_pressures'] += 1
                if self._throttle('muscle_pressures'):
                    self.get_logger().warning('muscle_pressures sample refused: not finite')
                return
            ns = stamp_ns(msg.header.stamp)
            if not self._plausible(ns, 'muscle_pressures'):
                return
            pressures = (msg.effort[0], msg.effort[1])
            theta = self._angles.get(ns)
            if theta is None:                            # its joint_states not seen yet
                self._pending_pressures[ns] = pressures
                while len(self._pending_pressures) > _KEEP:
                    self._pending_pressures.popitem(last=False)
                return
            self._estimate(pressures, theta)
        except Exception as e:
            self._callback_fault('muscle_pressures', e)

    def _estimate(self, pressures: tuple[float, float], theta: float) -> None:
        """Publish eq. (6) at the measured pressures (Pa) and angle (rad) of one sample."""
        k = self.allocator.stiffness_estimate(pressures[0], pressures[1], theta)
        if math.isfinite(k):
            self._k_est = k
            if heard(self.pub_k_est):
                self.pub_k_est.publish(self._Float64(data=k))

    # -- diagnostics ----------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        """Saturation, feasible stiffness interval, setpoints, refusals, faults, limits."""
        try:
            a = self.allocation
            warn = (self._now_ns() < self._warn_until_ns or self._expired
                    or any(self._sat.values()))
            p = self.params
            values = {
                'hardware_state': self.hardware_state,
                'torque_setpoint_nm': self._setpoint_text('torque'),
                'stiffness_setpoint_nm_per_rad': self._setpoint_text('stiffness'),
                'torque_reference_nm': _or_none(self.torque_ref_nm),
                'stiffness_reference_nm_per_rad': _or_none(self.stiffness_ref_nm_per_rad),
                'stiffness_estimate_nm_per_rad': _or_none(self._k_est),
                'feasible_stiffness_min_nm_per_rad': a.stiffness_min_nm_per_rad if a else 'none',
                'feasible_stiffness_max_nm_per_rad': a.stiffness_max_nm_per_rad if a else 'none',
                'force_reference_a_n': a.force_a_n if a else 'none',
                'force_reference_b_n': a.force_b_n if a else 'none',
                'samples': self._samples,
                **{f'{k}_samples': v for k, v in self._sat.items()},
                'setpoint_expired': self._expired,
                'refused_torque': self.refused['torque'],
                'refused_stiffness': self.refused['stiffness'],
                **{f'faults_{k}': v for k, v in self.faults.items()},
                'limit_torque_max_nm': p['limits.torque_max_nm'],
                'limit_stiffness_min_nm_per_rad': p['limits.stiffness_min_nm_per_rad'],
                'limit_stiffness_max_nm_per_rad': p['limits.stiffness_max_nm_per_rad'],
                'limit_force_min_n': p['limits.force_min_n'],
                'limit_pressure_max_pa': p['limits.pressure_max_pa'],
                'limit_torque_slew_nm_per_s': p['torque_slew_nm_per_s'],
                'limit_stiffness_slew_nm_per_rad_s': p['stiffness_slew_nm_per_rad_s'],
            }
            sat = [k for k, v in self._sat.items() if v]
            message = ('refused setpoint' if self._now_ns() < self._warn_until_ns
                       else 'saturated: ' + ', '.join(sat) if sat
                       else 'setpoint expired' if self._expired else 'ok')
            self._sat = {k: 0 for k in self._sat}
            self._samples = 0
            msg = self._DiagnosticArray()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.status = [status(f'{self.get_name()}: allocator', self.get_namespace(),
                                 1 if warn else 0, message, values)]
            self.pub_diag.publish(msg)
        except Exception as e:
            self._callback_fault('diagnostics', e)


def _or_none(value: float | None) -> Any:
    return 'none' if value is None else value


def main(argv: list[str] | None = None) -> int:
    """Console script ``allocator``."""
    return end_process(run_node('allocator', lambda args: AllocatorNode(), argv))


if __name__ == '__main__':
    import sys

    sys.exit(main())
