# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""``hardware_interface``: the loop's clock, the driver's owner and the valves' last guard.

Each control period (one *tick*) it writes the valve commands through the driver, reads the
sensors and publishes the sample (``joint_states``, ``muscle_states``, ``muscle_pressures``,
twin only ``twin/truth`` and ``twin/stiffness_true``), stamped with the sample's time.  The
force controllers answer each sample with a pressure command stamped with that sample's
stamp; the next tick writes the newest answers.

* Real time (default): the loop ticks on absolute deadlines at ``controller.rate_hz`` on the
  monotonic clock (:class:`pam_actuator.supervisor.pacing.Pacer`): with ``loop_pacing: timer``
  (the default) an executor timer ticks; with ``loop_pacing: deadline`` the spin loop waits for
  the middleware's events only until the next deadline and ticks when it is due. Either way a
  deadline that passes without a tick is counted (``missed_deadlines`` on diagnostics), never
  made up with a burst of ticks.  A late answer means the previous command is written once
  more.  With a driver that streams (``driver.streaming``, the I/O board) its samples clock the
  loop instead: a poll at four times the rate ticks on each new one (``driver.samples`` counts
  them; the EventsExecutor has no guard conditions to be woken by the driver's thread), and
  when no sample came for two periods the timer asks the driver whether its link failed, so
  that a quiet link reaches the supervisor (no stale sample is published). The command
  answering a sample is written as soon as both answers are in (once per period), not at the
  next sample; the next sample's tick writes only if they did not come.
* Lockstep (``lockstep:=true`` or ``use_sim_time:=true``; simulated driver only): the stamp is
  the twin's time, published on ``/clock`` before each sample, and the next tick happens as
  soon as both answers to the present sample are in (or after ``lockstep_patience_s`` of wall
  time, when the command watchdog then counts the missing answers).  While not enabled the
  ticks are paced at no more than the real-time rate, still behind the answers, so that the
  answers are fresh when ``enable`` is asked.

A managed (lifecycle) node: ``~/change_state`` and ``~/get_state`` answer, so that
``ros2 lifecycle set /hardware_interface configure`` works.

* unconfigured: no driver, no loop.  *configure* validates the parameters and opens the
  driver (FAILURE, back to unconfigured, on a refused value); the loop starts ticking.
* inactive: the loop reads and publishes the sensors, and writes only the safe command.
* *activate* arms: ACTIVE is the one state in which ``enable`` (or ``auto_enable``, twin
  only) may start the motion; activation alone moves nothing.
* *deactivate* disarms: the safe state at the next tick (a latched fault stays latched).
* *cleanup*, *shutdown* and error processing write the safe ramp through the driver at once,
  the final safe command last, and close the driver.
* ``autostart`` (default true): configure at start, and with a simulated driver activate too;
  real I/O waits for an explicit activate.

Inside ACTIVE the state machine of :class:`pam_actuator.supervisor.supervisor.Supervisor`
(published on ``hardware_state``): ``disabled`` -> ``enabled`` by the ``enable`` service
(refused unless active and both force controllers answer) or ``auto_enable`` (twin only) ->
``fault`` on ``emergency_stop`` (Trigger service or Bool topic), a command timeout, a
non-finite reading or command, a sensor fault or a driver error; ``fault`` latches until
``reset`` or ``enable false``, in every lifecycle state.  The supervisor decides every valve
command (the safe state outside ``enabled``, the single choke point: finite, within
``[0, limits.pressure_max_pa]``) and the shutdown ramp; this node is its shell: clock and
timers, driver I/O, messages, services, parameters and lifecycle.  With
``setpoint_watchdog_s`` > 0 (remote use) it also listens to ``torque_reference`` and
``stiffness_reference``, only to tell the supervisor when a message arrived: enabled, none for
that long is a fault.  SIGINT/SIGTERM end with the
safe command written last, exit code 0.
"""

from __future__ import annotations

import math
import time
from collections import deque
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from ..core.filters import Differentiator
from ..core.geometry import Geometry
from ..core.params import SPEC, ParameterError
from ..supervisor.detector import FaultDetector
from ..supervisor.pacing import Pacer
from ..supervisor.supervisor import (DISABLED, ENABLED, FAULT, MUSCLES, Supervisor,
                                     SupervisorConfig, Verdict)
from .. import topics
from .common import (ClockNs, Throttle, end_process, guard_services, heard, qos_command,
                     qos_diagnostics, qos_latched, qos_sample, qos_setpoint_input,
                     report_callback_fault, run_node, stamp_ns, status, to_time_msg)
from ..drivers.base import LinkFault, load_driver
from .authority import SoleSource
from .local import LocalTopics
from .params import NodeParameters

__all__ = ['HardwareInterface', 'main', 'PARAMETERS', 'DISABLED', 'ENABLED', 'FAULT']

#: Parameters of this node (the twin's are read-only here: the twin is built once).
_PREFIXES = ('geometry.', 'limits.', 'twin.', 'faults.', 'model.')
PARAMETERS = ([n for n in SPEC if n.startswith(_PREFIXES)]
              + ['controller.rate_hz', 'controller.rate_filter_s',
                 'controller.valve_time_constant_s', 'driver', 'driver_config',
                 'lockstep', 'lockstep_patience_s', 'auto_enable', 'autostart', 'safe_state',
                 'safe_ramp_s', 'safe_cocontract_pa', 'enable_ramp_s', 'command_timeout_s',
                 'monitor_torque_margin_nm', 'monitor_pressure_margin_pa', 'monitor_periods',
                 'diagnostics_rate_hz', 'executor', 'realtime_priority', 'loop_pacing',
                 'setpoint_watchdog_s'])
# the sensor-fault detector (faults.*, with the controllers' model.* and valve epsilon) is
# built once
_READ_ONLY = ([n for n in SPEC if n.startswith(('twin.', 'faults.'))]
              + ['controller.rate_filter_s', 'controller.valve_time_constant_s'])
_LIMITS = ('limits.pressure_max_pa', 'limits.torque_max_nm', 'limits.stiffness_min_nm_per_rad',
           'limits.stiffness_max_nm_per_rad', 'limits.force_min_n')


def _limits_text(p) -> str:
    """The limits in force, for the log."""
    return (f'pressure [0, {p["limits.pressure_max_pa"]:g}] Pa, torque +-'
            f'{p["limits.torque_max_nm"]:g} N m, stiffness '
            f'[{p["limits.stiffness_min_nm_per_rad"]:g}, '
            f'{p["limits.stiffness_max_nm_per_rad"]:g}] N m/rad, force >= '
            f'{p["limits.force_min_n"]:g} N, command timeout {p["command_timeout_s"] * 1e3:g} '
            f'ms, safe state {p["safe_state"]}' + (
                f', setpoint watchdog {p["setpoint_watchdog_s"]:g} s'
                if p['setpoint_watchdog_s'] > 0.0 else ''))


def _lateness_values(lateness) -> dict[str, Any]:
    """The enabled periods' late / held / missing counts, for diagnostics."""
    out = {'enabled_periods': lateness.periods, 'late_periods': lateness.late_periods,
           'held_periods': lateness.held_periods, 'late_fraction': lateness.late_fraction,
           'held_fraction': lateness.held_fraction, 'longest_gap_ms': lateness.longest_gap_ms}
    for kind in ('late', 'held', 'missing'):
        for m, n in zip(MUSCLES, getattr(lateness, kind)):
            out[f'{kind}_{m}'] = n
    return out


class SampleTopics:
    """The topics of one sample: ``joint_states``, ``muscle_states``, ``muscle_pressures``,
    with a simulated driver ``twin/truth`` and ``twin/stiffness_true``, in lockstep ``/clock``.

    Plain publishers, not lifecycle ones: inactive, the node still reads the sensors and
    publishes them (as a ros2_control hardware component does), so that the force controllers
    answer and ``enable`` can check them as soon as the node is active.
    """

    def __init__(self, node, lockstep: bool) -> None:
        from rosgraph_msgs.msg import Clock as ClockMsg
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64

        self._node = node
        self._JointState, self._Float64, self._ClockMsg = JointState, Float64, ClockMsg
        self.joint = node.create_publisher(JointState, topics.JOINT_STATES, qos_sample())
        self.muscles = node.create_publisher(JointState, topics.MUSCLE_STATES, qos_sample())
        self.pressures = node.create_publisher(JointState, topics.MUSCLE_PRESSURES,
                                               qos_sample())
        self.clock = (node.create_publisher(ClockMsg, '/clock', qos_sample())
                      if lockstep else None)
        self.applied = node.create_publisher(JointState, topics.VALVE_COMMANDS, qos_sample())
        self.truth = self.k_true = None
        self._with_truth = False

    def configure(self, settings, rate_filter_s: float, dt_s: float, truth: bool) -> None:
        """The geometry and the velocity filter of a configured period; ``truth``: publish
        the twin's ground truth too."""
        self.geometry = Geometry.from_settings(settings)
        self.velocity = Differentiator(rate_filter_s, dt_s)
        self._rate = 0.0
        self._with_truth = truth
        if truth and self.truth is None:
            self.truth = self._node.create_publisher(self._JointState, topics.TWIN_TRUTH,
                                                     qos_sample())
            self.k_true = self._node.create_publisher(self._Float64,
                                                      topics.TWIN_STIFFNESS_TRUE, qos_sample())

    def ready(self, commands) -> bool:
        """Lockstep start: the suite's nodes see the samples and answer on ``commands``."""
        return (self.joint.get_subscription_count() >= 1
                and self.muscles.get_subscription_count() >= 2
                and self.pressures.get_subscription_count() >= 1
                and all(self._node.count_publishers(s.topic_name) >= 1 for s in commands))

    def publish(self, m, ns: int, driver) -> None:
        """Sample ``m`` stamped ``ns``; /clock first, then joint_states (the allocator
        computes eq. (6) on muscle_pressures at the angle of the joint_states with the same
        stamp, and pressures that come first are dropped)."""
        theta = m.theta_rad
        if math.isfinite(theta):
            self._rate = self.velocity.step(theta)
        rate, g = self._rate, self.geometry
        stamp = to_time_msg(ns)
        if self.clock is not None:
            self.clock.publish(self._ClockMsg(clock=stamp))
        names = list(topics.MUSCLE_NAMES)
        self.joint.publish(self._joint_state(stamp, [topics.JOINT_NAME], [theta], [rate],
                                             [g.torque(m.force_a_n, m.force_b_n)]))
        self.muscles.publish(self._joint_state(stamp, names, list(g.lengths(theta)),
                                               list(g.rates(rate)), [m.force_a_n, m.force_b_n]))
        self.pressures.publish(self._joint_state(stamp, names, [], [],
                                                 [m.pressure_a_pa, m.pressure_b_pa]))
        if self._with_truth and (heard(self.truth) or heard(self.k_true)):
            t = driver.truth()
            self.truth.publish(self._joint_state(
                stamp, [topics.JOINT_NAME, *names], [t.theta_rad, *g.lengths(t.theta_rad)],
                [t.theta_rate_rad_s, *g.rates(t.theta_rate_rad_s)],
                [t.torque_nm, t.force_a_n, t.force_b_n]))
            self.k_true.publish(self._Float64(data=t.stiffness_nm_per_rad))

    def publish_applied(self, ns: int, pa: float, pb: float) -> None:
        """What was just written to the valves (Pa), stamped with the newest sample: what a
        user echoes is what the valves got, whatever the controllers asked for."""
        if heard(self.applied):
            self.applied.publish(self._joint_state(to_time_msg(ns), list(topics.MUSCLE_NAMES),
                                                   [], [], [pa, pb]))

    def _joint_state(self, stamp, names, position, velocity, effort):
        msg = self._JointState()
        msg.header.stamp = stamp
        msg.name, msg.position, msg.velocity, msg.effort = names, position, velocity, effort
        return msg


class HardwareInterface(LocalTopics, LifecycleNode):
    """The hardware interface node (see the module docs).

    Parameters
    ----------
    node_name : str
    **node_kwargs
        Passed to ``rclpy.node.Node`` (``context``, ``namespace``, ``cli_args``, ...).

    Attributes
    ----------
    supervisor : Supervisor
        The rules: state, enable / disable / emergency_stop / reset, status.
    written : deque
        Every driver write: (sample stamp ns, P_a Pa, P_b Pa, state or shutdown reason).
    faults : dict
        Refusal and fault counters by cause (the supervisor's, and callbacks that raised).
    driver, driver_open
        The driver, open from configure to cleanup.
    sources : list of SoleSource
        Per muscle, the pressure command's paired publisher (pairs while not enabled; any
        other publisher is a foreign source: :meth:`Supervisor.command_source`).

    Raises
    ------
    ParameterError
        A parameter is out of range, or the driver cannot start, or lockstep/auto_enable is
        asked of a real driver.
    """

    def __init__(self, node_name: str = 'hardware_interface', **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        #: The node clock's time, ns (``get_clock().now().nanoseconds``, cheaper).
        self._now_ns = ClockNs(self.get_clock())
        self.params = NodeParameters(self, PARAMETERS, apply=self._apply, read_only=_READ_ONLY)
        self.lockstep = bool(self.params['lockstep']
                             or self.get_parameter('use_sim_time').value)

        from sensor_msgs.msg import FluidPressure
        from std_msgs.msg import Bool, String
        from std_srvs.srv import SetBool, Trigger
        from diagnostic_msgs.msg import DiagnosticArray

        self._String, self._DiagnosticArray = String, DiagnosticArray
        self.samples = SampleTopics(self, self.lockstep)
        self.pub_state = self.create_publisher(String, topics.HARDWARE_STATE, qos_latched())
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                              qos_diagnostics())
        self.sub_cmd = [
            self.create_subscription(FluidPressure, topics.pressure_command(m),
                                     lambda msg, i=i: self._on_command(msg, i), qos_command())
            for i, m in enumerate(MUSCLES)]
        #: One authority per muscle: the force controller paired while not enabled.
        self.sources = [SoleSource(self, s) for s in self.sub_cmd]
        self.create_subscription(Bool, topics.EMERGENCY_STOP, self._service(
            'emergency_stop topic', lambda msg: msg.data and self.supervisor.emergency_stop(
                'topic')), 10)
        self.create_service(SetBool, 'enable', self._service('enable', self._enable))
        self.create_service(Trigger, 'emergency_stop', self._service(
            'emergency_stop', lambda request: self.supervisor.emergency_stop('service')))
        self.create_service(Trigger, 'reset', self._service(
            'reset', lambda request: self.supervisor.reset()))

        #: The rules: what reaches the valves (rebuilt at each configure; a latched fault
        #: carries over).  Before the first configure it refuses ``enable`` (not armed).
        self.supervisor = Supervisor(SupervisorConfig.from_values(self.params.values),
                                     on_transition=self._on_transition)
        #: The driver; opened by configure, closed (and kept for inspection) by cleanup.
        self.driver = None
        self.driver_open = False
        self._configure_error = ''
        self._timers: list = []
        #: Every driver write: (sample stamp ns, P_a Pa, P_b Pa, state); tests and diagnostics.
        self.written: deque = deque(maxlen=200_000)
        self._callback_faults = 0
        #: per muscle, the last foreign-source verdict ('' : the paired source only)
        self._foreign = ['', '']
        self._throttle = Throttle(1.0)
        #: setpoint_watchdog_s > 0: the setpoint topics, listened to for their arrivals only
        self._setpoint_subs: list = []
        self._watch_setpoints()
        self.dt_s = 1.0 / self.params['controller.rate_hz']
        self._paced = False
        self._reset_loop()
        self._publish_state()
        guard_services(self, self._throttle)
        if self.params['autostart']:
            # configure; with a simulated driver activate too (real I/O waits)
            self.trigger_configure()
            if not self.driver_open:
                raise ParameterError(self._configure_error or 'configure failed')
            if getattr(self.driver, 'simulated', False):
                self.trigger_activate()

    def _reset_loop(self) -> None:
        """The shell's loop state of one configured period (pacing, deadline figures)."""
        # lockstep: the wall time since the last tick, and whether the patience ran out
        self._waiting_since = time.monotonic()
        self._patience_out = False
        self._patience_index = 0
        self._started = False
        self._configured_wall = time.monotonic()
        #: The real-time loop's deadlines (lockstep: unused); started at the first tick.
        self.pacer = Pacer(self.dt_s)
        self._compute_s = 0.0
        self._streaming = False
        # a streaming driver's command of this period was written on the answers
        self._written = False

    @property
    def faults(self) -> dict[str, int]:
        """Fault and refusal counters: the supervisor's, and callbacks that raised."""
        return {**self.supervisor.status().counts, 'callback': self._callback_faults}

    # -- lifecycle ------------------------------------------------------------------------
    def lifecycle_state(self) -> str:
        """The lifecycle state's label: unconfigured, inactive, active, finalized, ..."""
        return self._state_machine.current_state[1]

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Validate the parameters and open the driver; the loop ticks with the safe command."""
        p = self.params
        try:
            settings = p.settings
            driver = load_driver(p['driver'], settings, p['driver_config'])
        except ParameterError as e:
            self._configure_error = str(e)
            self.get_logger().error(f'configure refused: {e}')
            return TransitionCallbackReturn.FAILURE
        simulated = bool(getattr(driver, 'simulated', False))
        refused = ''
        if self.lockstep and not simulated:
            refused = (f'lockstep = true: needs a simulated driver (driver = {p["driver"]!r} is '
                       'real I/O)')
        elif p['auto_enable'] and not simulated:
            refused = (f'auto_enable = true: allowed with a simulated driver only (driver = '
                       f'{p["driver"]!r}); enable real I/O explicitly')
        if refused:
            self._configure_error = refused
            self.get_logger().error(f'configure refused: {refused}')
            try:
                driver.safe_write(0.0, 0.0)
                driver.close()
            except Exception as e:
                self.get_logger().error(f'driver close failed: {e}')
            return TransitionCallbackReturn.FAILURE
        self.driver, self.driver_open = driver, True
        self.dt_s = 1.0 / p['controller.rate_hz']
        self.samples.configure(settings, p['controller.rate_filter_s'], self.dt_s,
                               truth=simulated and hasattr(driver, 'truth'))
        old = self.supervisor                  # never carry motion over; a fault stays latched
        self.supervisor = Supervisor(
            SupervisorConfig.from_values(p.values), FaultDetector.from_settings(settings),
            fault_reason=(old.fault_reason or FAULT) if old.state == FAULT else '',
            on_transition=self._on_transition,
            torque_nm=lambda m, g=self.samples.geometry: g.torque(m.force_a_n, m.force_b_n))
        self._reset_loop()
        # a driver that streams clocks the loop by its samples (see the module's docstring)
        self._streaming = bool(getattr(driver, 'streaming', False)) and not self.lockstep
        self._paced = (not self.lockstep and not self._streaming
                       and p['loop_pacing'] == 'deadline')
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timers = [self.create_timer(1.0 / p['diagnostics_rate_hz'],
                                          self._publish_diagnostics, clock=steady)]
        if not self._paced:
            self._timers.append(self.create_timer(self.dt_s, self._on_timer, clock=steady))
        if self._streaming:
            self._samples_seen = driver.samples
            self._timers.append(self.create_timer(self.dt_s / 4.0, self._on_poll, clock=steady))
        self._publish_state()
        self.get_logger().info(
            f'configured: driver {p["driver"]}, '
            f'{"lockstep" if self.lockstep else "real time, " + self._pacing_text()} '
            f'at {p["controller.rate_hz"]:g} Hz, {self.supervisor.state}; limits: '
            f'{_limits_text(p)}')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Arm: ``enable`` (or ``auto_enable``, twin only) may now start the motion."""
        if not self.driver_open:
            return TransitionCallbackReturn.FAILURE
        sup = self.supervisor
        sup.arm(auto_enable=self.params['auto_enable'])
        self.get_logger().info('active: armed; ' + (
            'enables once both force controllers answer' if sup.enable_pending
            else f'{sup.state}, waiting for enable'))
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Disarm: the safe state at the next tick (a latched fault stays latched)."""
        self.supervisor.disarm()
        self.get_logger().info(f'inactive: {self.supervisor.state}, safe state '
                               f'{self.params["safe_state"]}')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Ramp into the safe state through the driver, close it and stop the loop."""
        self._release('cleanup')
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """As cleanup: the safe state written last, the driver closed."""
        self._release('shutdown')
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """A transition raised: the safe state written last, the driver closed; unconfigured."""
        try:
            self._release('error')
        except Exception as e:
            self.get_logger().error(f'error processing: {type(e).__name__}: {e}')
            return TransitionCallbackReturn.FAILURE            # -> finalized
        return TransitionCallbackReturn.SUCCESS

    def _release(self, why: str) -> None:
        """Stop the loop's timers, then the safe ramp and close (see :meth:`close`)."""
        for timer in self._timers:
            self.destroy_timer(timer)
        self._timers = []
        self._paced = False
        self._streaming = False
        self.close(why)

    # -- the deadline-paced loop (run_nodes' spin loop asks these) ---------------------
    def loop_timeout_s(self, longest_s: float) -> float | None:
        """How long the spin loop may wait for the middleware before this node's next
        deadline, s; ``None`` when the loop is not deadline-paced (lockstep, ``loop_pacing:
        timer``, not configured)."""
        if not self._paced:
            return None
        if not self.pacer.started:
            return 0.0
        return self.pacer.timeout_s(longest_s=longest_s)

    def run_due(self) -> None:
        """Tick if the next deadline has come (``loop_pacing: deadline``)."""
        if self._paced and (not self.pacer.started or self.pacer.due()):
            try:
                self.tick()
            except Exception as e:
                self._callback_fault('tick', e)

    # -- parameters, state, services ------------------------------------------------------
    def _apply(self, changed: dict[str, Any]) -> None:
        """Runtime changes: the safe-state mode and the limits take effect at the next tick."""
        self.supervisor.config = SupervisorConfig.from_values(self.params.values)
        self._watch_setpoints()
        self.get_logger().info(f'parameters set: {changed}; limits: {_limits_text(self.params)}')

    def _publish_state(self) -> None:
        """``hardware_state``; skipped after ROS has shut down (the shutdown path)."""
        try:
            if self.context.ok():
                self.pub_state.publish(self._String(data=self.supervisor.state))
        except Exception as e:
            self._callback_fault('hardware_state', e)

    def _on_transition(self, was: str, state: str, reason: str) -> None:
        """The supervisor changed state: publish and log it."""
        if state == ENABLED:
            # lockstep: a patience that ran out while disabled must not make the enabled loop
            # tick on without answers (a few such ticks are a command timeout)
            self._patience_out = False
            self._waiting_since = time.monotonic()
        self._publish_state()
        text = f'{was} -> {state}' + (f': {reason}' if reason else '')
        # rclpy fixes a call site's severity at its first call: one site per severity
        if state == FAULT and reason != 'shutdown':
            self.get_logger().error(text)
        else:
            self.get_logger().info(text)

    def _enable(self, request) -> tuple[bool, str]:
        """``enable`` true enables (see :meth:`Supervisor.enable`), false disables."""
        sup = self.supervisor
        if not request.data:
            return sup.disable()
        ok, message = sup.enable()
        if not ok and not sup.status().armed and sup.state != FAULT:
            message = (f'not armed: lifecycle state {self.lifecycle_state()}; activate first '
                       f'(ros2 lifecycle set {self.get_fully_qualified_name()} activate)')
        return ok, message

    def _service(self, where: str, action):
        """A service (or topic) callback around ``action(request) -> (success, message)``
        that never lets an exception escape."""
        def callback(request, response=None):
            try:
                result = action(request)
                if response is not None:
                    response.success, response.message = result
            except Exception as e:
                self._callback_fault(where, e)
                if response is not None:
                    response.success, response.message = False, f'error: {e}'
            return response
        return callback

    def _callback_fault(self, where: str, e: Exception) -> None:
        if report_callback_fault(self, where, e, self._throttle):
            self._callback_faults += 1

    # -- the setpoint watchdog's arrivals -------------------------------------------------
    def _watch_setpoints(self) -> None:
        """Listen to the setpoint topics while ``setpoint_watchdog_s`` > 0 (raw: the content
        is the allocator's business; only the arrival counts)."""
        from std_msgs.msg import Float64

        on = self.params['setpoint_watchdog_s'] > 0.0
        if on and not self._setpoint_subs:
            self._setpoint_subs = [
                self.create_subscription(Float64, t, self._on_setpoint, qos_setpoint_input(),
                                         raw=True)
                for t in (topics.TORQUE_REFERENCE, topics.STIFFNESS_REFERENCE)]
        elif not on and self._setpoint_subs:
            for sub in self._setpoint_subs:
                self.destroy_subscription(sub)
            self._setpoint_subs = []

    def _on_setpoint(self, _raw: bytes) -> None:
        """A message on torque_reference or stiffness_reference: its arrival, in the samples'
        time base (lockstep: the newest sample's stamp; real time: the node clock)."""
        try:
            sup = self.supervisor
            if self.lockstep:
                sample = sup.sample
                if sample is not None:
                    sup.on_setpoint(sample.stamp_ns)
            else:
                sup.on_setpoint(self._now_ns())
        except Exception as e:
            self._callback_fault('setpoint arrival', e)

    # -- commands and the loop ------------------------------------------------------------
    def _on_command(self, msg, i: int) -> None:
        """A force controller's pressure command (Pa), stamped with the sample it answers."""
        try:
            sup = self.supervisor
            key = f'command_{MUSCLES[i]}'
            self._check_source(i)
            verdict = sup.on_command(MUSCLES[i], stamp_ns(msg.header.stamp), msg.fluid_pressure)
            if verdict is Verdict.FOREIGN and self._throttle(key + 'foreign'):
                self.get_logger().warning(f'{key} refused: {self._foreign[i]}')
            elif verdict is Verdict.OUT_OF_RANGE and self._throttle(key):
                self.get_logger().warning(
                    f'{key} = {msg.fluid_pressure!r} Pa refused: must be finite within '
                    f'[0, {sup.config.pressure_max_pa:g}] Pa')
            elif verdict is Verdict.UNKNOWN_SAMPLE and self._throttle(key + 'stamp'):
                self.get_logger().warning(f'{key} stamped {stamp_ns(msg.header.stamp)} ns '
                                          'refused: answers no recent sample of this node')
            if verdict is not Verdict.ACCEPTED:
                return
            if self._patience_out and all(
                    c is not None and c.sample_index >= self._patience_index
                    for c in sup.status().commands):
                # Both controllers answer again (late): wait for answers once more instead of
                # stepping on at the timer's pace, which they could then never catch up with.
                self._patience_out = False
            if self.lockstep and sup.answered() and (sup.state == ENABLED
                                                     or sup.enable_pending):
                self._patience_out = False
                self.tick()                  # (a pending auto_enable enables in the tick)
            elif self._streaming and not self._written and sup.answered():
                # the board's sample is answered: the command goes out now, not at the next
                # sample (a period sooner); that sample's tick then only reads
                self._written = True
                self._write_command()
        except Exception as e:
            self._callback_fault('pressure command', e)

    def _check_source(self, i: int) -> None:
        """Tell the supervisor who publishes muscle i's commands (pairing while not
        enabled); see :mod:`pam_actuator.nodes.authority`."""
        sup = self.supervisor
        foreign = self.sources[i].poll(may_pair=sup.state != ENABLED)
        if foreign != self._foreign[i]:
            self._foreign[i] = foreign
            if foreign:
                self.get_logger().warning(f'muscle {MUSCLES[i]}: {foreign}; its commands are '
                                          'refused' + (' and the fault latched'
                                                       if sup.state == ENABLED else ''))
            else:
                self.get_logger().info(f'muscle {MUSCLES[i]}: commands from '
                                       f'{self.sources[i].paired_name or "none"} only again')
        sup.command_source(MUSCLES[i], foreign)

    def _check_link(self) -> None:
        """A streaming driver sent no sample for two periods: its read says whether the
        link failed (a sensor fault; nothing stale is published), and in fault the safe
        command goes out every period meanwhile."""
        sup = self.supervisor
        try:
            self.driver.read()
        except LinkFault as e:
            sup.sensor_fault(str(e), self._loop_now_ns())
        if sup.state == FAULT:
            self._write_command()

    def _on_poll(self) -> None:
        """A streaming driver: tick on each new sample."""
        try:
            n = self.driver.samples
            if n != self._samples_seen:
                self._samples_seen = n
                self.tick()
        except Exception as e:
            self._callback_fault('driver poll', e)

    def _on_timer(self) -> None:
        """Real time: every tick.  Lockstep: paced ticks when not enabled, and patience."""
        try:
            if self._streaming:
                last = self.pacer.last_tick_s
                if last is None or time.monotonic() - last > 2.0 * self.dt_s:
                    self._check_link()
                return
            if not self.lockstep:
                self.tick()
                return
            patience = self.params['lockstep_patience_s']
            if not self._started:
                if (self.samples.ready(self.sub_cmd)
                        or time.monotonic() - self._configured_wall > patience):
                    self._started = True
                    self.tick()
                return
            sup = self.supervisor
            if sup.answered():
                # Enabled, both answered before enable: the answer saw the loop disabled and
                # did not tick, and no other answer comes for this sample; tick now.  Not
                # enabled: paced at the real-time rate, but behind the answers (so that they
                # are fresh when enable is asked).  A pending auto_enable ticks on the answer.
                if not sup.enable_pending:
                    self._patience_out = False
                    self.tick()
                return
            if self._patience_out or time.monotonic() - self._waiting_since > patience:
                # step on without the answers, at the timer's pace, until both answer again
                if not self._patience_out:
                    self._patience_out = True
                    sample = sup.sample
                    self._patience_index = sample.index if sample is not None else 0
                self.tick()
        except Exception as e:
            self._callback_fault('timer', e)

    def tick(self) -> None:
        """One control period: the supervisor's command to the valves, then the next sample
        read, checked and published.  The timer (or, in lockstep, the answers) call it."""
        t0 = time.monotonic()
        if not self.lockstep:
            self.pacer.tick(t0)
        sup = self.supervisor
        try:
            if not self._written:
                self._write_command()
            self._written = False
            self._read_sample()
        except Exception as e:
            self._callback_fault('tick', e)
            sup.fault(f'internal error: {e}')
        self._waiting_since = time.monotonic()
        self._compute_s = max(self._compute_s, self._waiting_since - t0)

    def _write_command(self) -> None:
        """The supervisor's command of this period to the valves (once per period)."""
        sup = self.supervisor
        for i in range(len(MUSCLES)):
            self._check_source(i)
        pa, pb = sup.tick()
        sample = sup.sample
        stamp = sample.stamp_ns if sample is not None else None
        try:
            self.driver.write(pa, pb)
            self.written.append((stamp, pa, pb, sup.state))
        except Exception as e:
            self._safe_write(*sup.fault(f'driver write failed: {e}', driver=True),
                             sup.state, stamp)
        else:
            if stamp is not None:
                self.samples.publish_applied(stamp, pa, pb)

    def _read_sample(self) -> None:
        """The driver's newest sample, checked and published (a LinkFault is a sensor
        fault)."""
        sup = self.supervisor
        try:
            m = self.driver.read()
        except LinkFault as e:              # the driver's link to the sensors failed
            sup.sensor_fault(str(e), self._loop_now_ns())
            return
        ns = (int(round(m.time_s * 1e9)) if self.lockstep
              else self._now_ns())
        self.samples.publish(m, sup.on_sample(m, ns), self.driver)

    def _loop_now_ns(self) -> int | None:
        """The loop's time for a period without a sample (the safe ramp's clock): the node
        clock in real time, as the samples' stamps; None in lockstep (twin time)."""
        return None if self.lockstep else self._now_ns()

    def _safe_write(self, pa: float, pb: float, why: str, stamp: int | None) -> None:
        """A write on the safe path (shutdown, or after a refused write); never raises."""
        try:
            self.driver.safe_write(pa, pb)
            self.written.append((stamp, pa, pb, why))
        except Exception as e:
            self.supervisor.fault(f'driver safe_write failed: {e}', driver=True)
            self.get_logger().error(f'driver safe_write failed: {e}')

    # -- diagnostics ----------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        """State, fault, command ages, deadline figures, limits, fault counters."""
        try:
            p = self.params
            st = self.supervisor.status()
            level = {ENABLED: 0, DISABLED: 1, FAULT: 2}[st.state]
            ages = {}
            for m, samples, ms in zip(MUSCLES, st.command_age_samples, st.command_age_ms):
                ages[f'command_{m}_age_samples'] = 'none' if samples is None else samples
                ages[f'command_{m}_age_ms'] = 'none' if ms is None else ms
            values = {'state': st.state, 'lifecycle': self.lifecycle_state(),
                      'fault': st.fault_reason, 'driver': p['driver'],
                      'mode': 'lockstep' if self.lockstep else 'real time',
                      'rate_hz': p['controller.rate_hz'], 'safe_state': p['safe_state'],
                      **ages,
                      'command_timeout_ms': p['command_timeout_s'] * 1e3,
                      'setpoint_watchdog_s': p['setpoint_watchdog_s'],
                      'setpoint_age_s': ('none' if st.setpoint_age_s is None
                                         else st.setpoint_age_s),
                      **_lateness_values(st.lateness),
                      'ticks': st.ticks, **self._pacing_values(),
                      'max_tick_compute_ms': self._compute_s * 1e3,
                      'written_pressure_a_pa': st.written_pa[0],
                      'written_pressure_b_pa': st.written_pa[1],
                      **{'limit_' + k.split('.', 1)[1]: p[k] for k in _LIMITS},
                      'sensor_faults': ' '.join(st.sensor_faults) or 'none',
                      **{f'command_source_{m}': src.paired_name or 'none'
                         for m, src in zip(MUSCLES, self.sources)},
                      **{f'foreign_source_{m}': f or 'none'
                         for m, f in zip(MUSCLES, self._foreign)},
                      **{f'faults_{k}': v for k, v in self.faults.items()},
                      **(self.driver.diagnostics()
                         if hasattr(self.driver, 'diagnostics') else {})}
            self._compute_s = 0.0
            msg = self._DiagnosticArray()
            msg.header.stamp = self.get_clock().now().to_msg()
            message = st.state + (f': {st.fault_reason}' if st.fault_reason else '')
            msg.status = [status(f'{self.get_name()}: hardware', self.get_namespace(), level,
                                 message, values)]
            self.pub_diag.publish(msg)
        except Exception as e:
            self._callback_fault('diagnostics', e)

    def _pacing_text(self) -> str:
        """How the real-time loop is clocked, for the log."""
        if self._streaming:
            return "clocked by the driver's samples"
        return f'{self.params["loop_pacing"]} pacing'

    def _pacing_values(self) -> dict[str, Any]:
        """The real-time loop's deadline figures: totals since configure, and the window
        since the last diagnostics message (``overruns``: ticks half a period or more late,
        ``max_lateness_ms``, ``max_period_ms``)."""
        if self.lockstep:
            return {'loop_pacing': 'lockstep'}
        ticks, missed = self.pacer.totals()
        w = self.pacer.take_window()
        return {'loop_pacing': self.params['loop_pacing'], 'missed_deadlines': missed,
                'deadline_miss_fraction': missed / (ticks + missed) if ticks + missed else 0.0,
                'overruns': w.late_ticks, 'max_lateness_ms': w.max_lateness_ms,
                'max_period_ms': w.max_period_ms}

    # -- shutdown -------------------------------------------------------------------------
    def close(self, why: str = 'shutdown') -> None:
        """Ramp into the safe state through the driver and close it; the safe command is the
        last write (the supervisor's shutdown sequence).  Runs without ROS (after shutdown).

        The signal handlers are never touched: rclpy's are installed at the C level, and
        ``signal.signal`` would replace them with Python's for good (a SIGTERM after a
        cleanup then killed the process without the ramp).  A SIGTERM during the ramp only
        shuts the context down (rclpy's handler); a SIGINT also raises KeyboardInterrupt
        here, which is caught so that the ramp is finished first (the write it interrupted is
        made again: a pressure command written twice is the same command).

        ``why``: shutdown (the process ends; the state becomes a latched fault), cleanup
        (disabled) or error.  Nothing happens if the driver is not open.
        """
        if not self.driver_open:
            return
        ticks = self.supervisor.status().ticks
        wall = max(time.monotonic() - self._configured_wall, 1e-9)
        _, missed = self.pacer.totals()
        self.get_logger().info(
            f'{ticks} ticks in {wall:.3g} s wall ({ticks * self.dt_s / wall:.3g} '
            f'simulated s per wall s)' + ('' if self.lockstep else
                                          f', {missed} deadlines missed'))
        writes = self.supervisor.shutdown(why)
        for k, w in enumerate(writes):
            _to_the_end(lambda w=w: self._safe_write(w.pressure_a_pa, w.pressure_b_pa, why,
                                                     w.stamp_ns))
            if not self.lockstep and k < len(writes) - 1:
                _to_the_end(lambda: time.sleep(self.dt_s), again=False)   # one write a period
        final = writes[-1]
        self.driver_open = False
        _to_the_end(self._close_driver)
        _to_the_end(lambda: self.get_logger().info(
            f'{why}: safe state {self.supervisor.status().safe_state} written last '
            f'({final.pressure_a_pa:g}, {final.pressure_b_pa:g}) Pa; driver closed'),
            again=False)
        _to_the_end(self._publish_state, again=False)

    def _close_driver(self) -> None:
        try:
            self.driver.close()
        except Exception as e:
            self.get_logger().error(f'driver close failed: {e}')


def _to_the_end(call, again: bool = True) -> None:
    """``call()``, not cut short by a KeyboardInterrupt (a SIGINT during the shutdown ramp):
    ``again``: made again from the start, else left; the stop is under way either way
    (rclpy's handler has shut the context down).  Never touches the signal handlers."""
    while True:
        try:
            call()
            return
        except KeyboardInterrupt:
            if not again:
                return


def main(argv: list[str] | None = None) -> int:
    """Console script ``hardware_interface``."""
    return end_process(run_node('hardware_interface', lambda args: HardwareInterface(), argv))


if __name__ == '__main__':
    import sys

    sys.exit(main())
