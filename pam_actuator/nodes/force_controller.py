# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""``force_controller``: one muscle's force loop (``muscle:=a`` or ``b``, one process each).

Per sample it runs ``core.controllers.ForceController.step`` (the object of the offline loop;
``controller.type`` picks passivity, eq. 28 and 31, or a baseline) and publishes
``muscle_<m>/pressure_command`` stamped with the sample's stamp.

Matching: a sample is answered once its parts with the same stamp are in: ``muscle_states``
(length m, rate m/s, load cell N) and ``muscle_pressures`` (Pa), from the hardware, with
the force reference (N, ``force_references``, published by the allocator with the stamp of
the ``joint_states`` sample it answers).

* Lockstep (``use_sim_time:=true``, deterministic, no "latest value" races): the reference
  with the same stamp is the third part, so the node loop is the offline loop's.
* Real time: the newest reference received, if it answers the last sample this controller
  answered or a newer one (the allocator answers a sample after the hardware has published
  it, so that is the usual case: a period of reference lag instead of an unanswered sample,
  which the hardware would hold).  A reference used once is not used again: an allocator
  that lags k samples gets every k-th sample answered, which the hardware holds
  in between, and a dead one leaves the samples unanswered after one more, so that the
  hardware's ``command_timeout_s`` acts as for a dead controller.

Each stamp is answered at most once and in order; parts of older stamps are dropped.  A
sample whose stamp is more than ``sample_timeout_periods`` control periods older than the node
clock is stale: not answered (the hardware's command watchdog then acts) and reported as ERROR
on ``diagnostics``.  In lockstep the node clock is the simulated one.

While ``hardware_state`` is not ``enabled`` the controller still answers (so that the hardware
can see it is alive) but resets its filters after each step: nothing winds up while the valves
are in the safe state, and enabling starts from rest.

A managed (lifecycle) node: *configure* builds the controller from the validated parameters
(FAILURE on a refused set), only ACTIVE answers samples, *deactivate* stops answering and
resets the filters, *cleanup* drops the controller.  The hardware's ``enable`` is refused while
either controller does not answer, so an inactive controller keeps the joint from moving.
``autostart`` (default true) configures and activates at start: a controller moves nothing by
itself (the hardware interface must be active and enabled), so no driver rule applies here.
"""

from __future__ import annotations

import math
import sys
from typing import Any

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from ..core.controllers import ForceController
from ..core.params import SPEC, ParameterError, muscle_keys
from .. import topics
from ..topics import NODE_NAMES
from .authority import VerifiedState
from .common import (ClockNs, StampMatcher, Throttle, all_finite, end_process,
                     guard_services, qos_command, qos_diagnostics, qos_latched, qos_sample,
                     report_callback_fault, run_node, stamp_ns, status)
from .local import LocalTopics
from .params import NODE_SPEC, NodeParameters

__all__ = ['ForceControllerNode', 'main', 'parameters_for']

_KEEP = 32          # stamps kept while their parts arrive


def parameters_for(muscle: str) -> list[str]:
    """Parameters of the controller of one muscle."""
    return (['muscle'] + [n for n in SPEC if n.startswith('controller.')]
            + ['model.zeta_pa', 'model.friction_smoothing_mps', *muscle_keys('model', muscle),
               'limits.pressure_max_pa', 'sample_timeout_periods', 'stamp_tolerance_s',
               'diagnostics_rate_hz',
               'autostart', 'executor', 'realtime_priority'])


class ForceControllerNode(LocalTopics, LifecycleNode):
    """The force controller node of one muscle (see the module docs).

    Parameters
    ----------
    node_name : str, optional
        Default ``force_controller_<muscle>``, resolved by :func:`main`; the class default is
        ``force_controller``.
    **node_kwargs
        Passed to ``rclpy.node.Node``.

    Raises
    ------
    ParameterError
        ``muscle`` missing or not a/b, or any value out of range.
    """

    def __init__(self, node_name: str = 'force_controller', **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        #: The node clock's time, ns (``get_clock().now().nanoseconds``, cheaper).
        self._now_ns = ClockNs(self.get_clock())
        overrides = getattr(self, '_parameter_overrides', {})
        raw = overrides['muscle'].value if 'muscle' in overrides else ''
        self.muscle = NODE_SPEC['muscle'].validate(raw)
        self.index = 'ab'.index(self.muscle)
        self.params = NodeParameters(self, parameters_for(self.muscle), apply=self._apply)
        #: Built by configure; None while unconfigured.
        self.controller: ForceController | None = None
        #: ACTIVE: samples are answered.
        self.active = False
        self.dt_s = 1.0 / self.params['controller.rate_hz']

        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import FluidPressure, JointState
        from std_msgs.msg import String

        self._FluidPressure, self._DiagnosticArray = FluidPressure, DiagnosticArray
        self.pub_cmd = self.create_publisher(FluidPressure, topics.pressure_command(self.muscle),
                                             qos_command())
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                              qos_diagnostics())
        self.create_subscription(JointState, topics.MUSCLE_STATES,
                                 lambda m: self._on_part(m, 'states'), qos_sample())
        self.create_subscription(JointState, topics.MUSCLE_PRESSURES,
                                 lambda m: self._on_part(m, 'pressure'), qos_sample())
        self.create_subscription(JointState, topics.FORCE_REFERENCES,
                                 lambda m: self._on_part(m, 'reference'), qos_latched(10))
        self._state = VerifiedState(self, self.create_subscription(
            String, topics.HARDWARE_STATE, self._on_state, qos_latched(10)),
            NODE_NAMES['hardware_interface'])

        self.hardware_state = 'unknown'
        self._configure_error = ''
        #: lockstep: the reference is matched by stamp; real time: the newest one is used
        self.lockstep = bool(self.get_parameter('use_sim_time').value)
        self._matcher = StampMatcher(3 if self.lockstep else 2, _KEEP)
        #: real time: the newest valid force reference, (stamp ns, (value N,)), and the stamp
        #: of the last sample answered (a reference older than that is not used)
        self._reference: tuple[int, tuple[float]] | None = None
        self._answered_at_ns = -1
        self._last_sample_ns: int | None = None
        self.last_output = None
        self.answered = 0
        self.stale = 0
        self._stale_now = False
        self._stamp_refused_now = False
        self._saturated = 0
        self.faults = {'muscle_states': 0, 'muscle_pressures': 0, 'force_references': 0,
                       'hardware_state_foreign': 0, 'stamp': 0, 'callback': 0}
        self._throttle = Throttle(1.0)
        from rclpy.clock import Clock, ClockType

        self.create_timer(1.0 / self.params['diagnostics_rate_hz'], self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        guard_services(self, self._throttle)
        if self.params['autostart']:
            self.trigger_configure()
            if self.controller is None:
                raise ParameterError(self._configure_error or 'configure failed')
            self.trigger_activate()

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Build the controller from the validated parameters."""
        try:
            self.controller = ForceController.from_settings(self.params.settings, self.muscle)
        except ParameterError as e:
            self._configure_error = str(e)
            self.get_logger().error(f'configure refused: {e}')
            return TransitionCallbackReturn.FAILURE
        self.dt_s = self.controller.dt_s
        self.get_logger().info(f'muscle {self.muscle}, {self.params["controller.type"]} '
                               f'controller at {self.params["controller.rate_hz"]:g} Hz')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start answering, from rest."""
        if self.controller is None:
            return TransitionCallbackReturn.FAILURE
        self._stop()
        self.active = True
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop answering; the filters reset."""
        self._stop()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Drop the controller."""
        self._stop()
        self.controller = None
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop answering."""
        self._stop()
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop answering and drop the controller; back to unconfigured."""
        self._stop()
        self.controller = None
        return TransitionCallbackReturn.SUCCESS

    def _stop(self) -> None:
        self.active = False
        self._matcher.clear()
        self._reference = None
        self._answered_at_ns = -1
        if self.controller is not None:
            self.controller.reset()

    def _apply(self, changed: dict[str, Any]) -> None:
        """Rebuild the controller with the new gains (its filters start from rest)."""
        if self.controller is not None:
            self.controller = ForceController.from_settings(self.params.settings, self.muscle)
        self.get_logger().info(f'parameters set: {changed}; controller rebuilt')

    def _on_state(self, msg) -> None:
        """hardware_state (disabled, enabled or fault), from the hardware interface only."""
        try:
            if msg.data in ('disabled', 'enabled', 'fault'):
                new = self._state.offer(msg.data)
                if new is not None:
                    self.hardware_state = new
                self.faults['hardware_state_foreign'] = self._state.refused
        except Exception as e:
            self._callback_fault('hardware_state', e)

    def _callback_fault(self, where: str, e: Exception) -> None:
        if report_callback_fault(self, where, e, self._throttle):
            self.faults['callback'] += 1

    def _extract(self, msg, part: str):
        """This muscle's values from one message, or None (refused and counted)."""
        i = self.index
        if part == 'states':
            vals = ((msg.position[i], msg.velocity[i], msg.effort[i])
                    if len(msg.position) > i and len(msg.velocity) > i and len(msg.effort) > i
                    else None)
            key = 'muscle_states'
        elif part == 'pressure':
            vals = (msg.effort[i],) if len(msg.effort) > i else None
            key = 'muscle_pressures'
        else:
            vals = (msg.effort[i],) if len(msg.effort) > i else None
            key = 'force_references'
        if vals is None or not all_finite(vals):
            self.faults[key] += 1
            if self._throttle(key):
                self.get_logger().warning(f'{key} refused: {vals!r} is not finite or missing')
            return None
        return vals

    def _on_part(self, msg, part: str) -> None:
        """One part of a sample; answer the stamp when its three parts are in."""
        try:
            waiting = self._state.take()              # a state whose publisher is paired now
            if waiting is not None:
                self.hardware_state = waiting
            ns = stamp_ns(msg.header.stamp)
            if not self.active:
                return
            if not self._plausible(ns, part):
                return
            if part == 'reference' and not self.lockstep:
                if self._reference is None or ns > self._reference[0]:
                    vals = self._extract(msg, part)
                    if vals is not None:
                        self._reference = (ns, vals)
                return
            if self._matcher.is_old(ns):
                return
            vals = self._extract(msg, part)
            if vals is None:
                return
            entry = self._matcher.add(ns, part, vals)
            if entry is not None and not self.lockstep:
                if self._reference is None or self._reference[0] < self._answered_at_ns:
                    return                        # none yet, or none since the last answer
                entry['reference'] = self._reference[1]
            if entry is not None:
                self._answer(ns, entry)
        except Exception as e:
            self._callback_fault(part, e)

    def _plausible(self, ns: int, part: str) -> bool:
        """A stamp within ``stamp_tolerance_s`` of the node clock (unchecked before a
        simulated clock has started); else refused and counted: a stamp far in the future
        would otherwise become the newest sample or reference for good."""
        now = self._now_ns()
        if now == 0:
            return True
        tolerance_ns = self.params['stamp_tolerance_s'] * 1e9
        if abs(ns - now) <= tolerance_ns:
            return True
        self.faults['stamp'] += 1
        self._stamp_refused_now = True
        if self._throttle('stamp'):
            self.get_logger().warning(
                f'{part} stamped {ns * 1e-9:.9g} s refused: {(ns - now) * 1e-9:+.3g} s from the '
                f'node clock (allowed +-{tolerance_ns * 1e-9:g} s)')
        return False

    @property
    def _answered_ns(self) -> int:
        """Stamp (ns) of the last sample answered."""
        return self._matcher.answered_ns

    def _answer(self, ns: int, entry: dict) -> None:
        self._last_sample_ns = ns
        age_s = (self._now_ns() - ns) * 1e-9
        limit_s = self.params['sample_timeout_periods'] * self.dt_s
        if age_s > limit_s:
            self.stale += 1
            self._stale_now = True
            if self._throttle('stale'):
                self.get_logger().error(
                    f'sample {age_s * 1e3:.4g} ms old by the node clock (limit {limit_s * 1e3:.4g}'
                    ' ms): not answered'
                    + ('; in lockstep run with use_sim_time:=true' if age_s > 3600 else ''))
            return
        self._stale_now = False
        length, rate, force = entry['states']
        out = self.controller.step(entry['reference'][0], force, entry['pressure'][0], length,
                                   rate)
        if self.hardware_state != 'enabled':
            self.controller.reset()
        cmd = out.pressure_cmd_pa
        if not (math.isfinite(cmd) and 0.0 <= cmd <= self.params['limits.pressure_max_pa']):
            self.controller.reset()                       # cannot happen; never send it
            return
        self.last_output = out
        self._saturated += bool(out.saturated)
        msg = self._FluidPressure()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        msg.fluid_pressure = cmd
        msg.variance = 0.0
        self.pub_cmd.publish(msg)
        self.answered += 1
        self._answered_at_ns = ns

    def _publish_diagnostics(self) -> None:
        """Commands, saturation, staleness, fault counters."""
        try:
            now = self._now_ns()
            limit_s = self.params['sample_timeout_periods'] * self.dt_s
            age = None if self._last_sample_ns is None else (now - self._last_sample_ns) * 1e-9
            stale = self._stale_now or (age is not None and age > limit_s
                                        and self.hardware_state == 'enabled')
            o = self.last_output
            values = {'muscle': self.muscle, 'type': self.params['controller.type'],
                      'lifecycle': self._state_machine.current_state[1],
                      'hardware_state': self.hardware_state, 'answered': self.answered,
                      'stale_samples': self.stale,
                      'sample_age_ms': 'none' if age is None else age * 1e3,
                      'sample_timeout_ms': limit_s * 1e3,
                      'pressure_command_pa': o.pressure_cmd_pa if o else 'none',
                      'force_error_n': o.force_error_n if o else 'none',
                      'saturated_samples': self._saturated,
                      **{f'faults_{k}': v for k, v in self.faults.items()}}
            # a sample newer than the clock by more than the tolerance cannot have been taken
            odd_age = age is not None and -age > self.params['stamp_tolerance_s']
            level = (2 if stale or odd_age else 1 if self._saturated or self._stamp_refused_now
                     else 0)
            message = ('samples stale' if stale else
                       f'sample age {age * 1e3:.4g} ms is not plausible' if odd_age else
                       'stamps refused' if self._stamp_refused_now else
                       'saturated' if self._saturated else 'ok')
            self._saturated = 0
            self._stamp_refused_now = False
            msg = self._DiagnosticArray()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.status = [status(f'{self.get_name()}: force controller {self.muscle}',
                                 self.get_namespace(), level, message, values)]
            self.pub_diag.publish(msg)
        except Exception as e:
            self._callback_fault('diagnostics', e)


def _node_name(args: list[str]) -> str:
    """``force_controller_<m>`` from ``-p muscle:=<m>``, unless ``__node`` is remapped."""
    muscle = None
    for i, arg in enumerate(args):
        if '__node:=' in arg or '__name:=' in arg:
            return 'force_controller'
        if arg in ('-p', '--param') and i + 1 < len(args) and args[i + 1].startswith('muscle:='):
            muscle = args[i + 1].split(':=', 1)[1].strip()
    return f'force_controller_{muscle}' if muscle in ('a', 'b') else 'force_controller'


def main(argv: list[str] | None = None) -> int:
    """Console script ``force_controller``."""
    return end_process(run_node('force_controller',
                                lambda args: ForceControllerNode(_node_name(args)), argv))


if __name__ == '__main__':
    sys.exit(main())
