# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""The fault table of docs/safety.md, rule by rule, on the ROS-free supervisor.

Each test is one row or rule of "Enable, emergency stop, safe state, watchdogs" and "What the
software guarantees", named for it, on :class:`pam_actuator.supervisor.supervisor.Supervisor`
through its public API only: a :class:`Loop` plays the hardware interface's period (tick,
then a sample, then both force controllers' answers to it), with plain values.  The same
rules are measured on the running nodes by ``test_faults_nodes_*.py`` and
``test_nodes_lifecycle.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings as hsettings, strategies as st

from pam_actuator.core.params import SUPERVISOR_SPEC, ParameterError, Settings
from pam_actuator.core.samples import Measurement
from pam_actuator.supervisor.detector import FaultDetector
from pam_actuator.supervisor.supervisor import (DISABLED, ENABLED, FAULT, Supervisor,
                                                SupervisorConfig, Verdict)

RATE_HZ = 1000.0
PERIOD_NS = 1_000_000
P_MAX = Settings()['limits.pressure_max_pa']
COMMAND = (3.5e5, 2.5e5)
MEASURED = (1.2e5, 0.8e5)
TIMEOUT_S = SUPERVISOR_SPEC['command_timeout_s'].default
#: Periods of a command's age (1 ms each) that are still fresh: 0 .. TIMEOUT_S
FRESH_PERIODS = int(round(TIMEOUT_S * RATE_HZ)) + 1
SAFE_RAMP_S = SUPERVISOR_SPEC['safe_ramp_s'].default
ENABLE_RAMP_S = SUPERVISOR_SPEC['enable_ramp_s'].default


def config(**values) -> SupervisorConfig:
    return SupervisorConfig.from_values({'controller.rate_hz': RATE_HZ, **values})


def reading(k: int, pressures=MEASURED, force_a: float = 900.0) -> Measurement:
    """A plausible sample k (1 ms apart), slightly varying (no frozen channel)."""
    d = 1e-3 * k
    return Measurement(k * 1e-3, 0.0, force_a + d, 800.0 - d, pressures[0] + d, pressures[1] - d)


class Loop:
    """The hardware interface's period around a supervisor: tick (the write), a sample, the
    two answers.  ``writes``: what every tick returned; ``transitions``: (old, new, reason)."""

    def __init__(self, detector: FaultDetector | None = None, fault_reason: str = '',
                 **values) -> None:
        self.transitions: list[tuple[str, str, str]] = []
        self.sup = Supervisor(config(**values), detector, fault_reason,
                              on_transition=lambda *t: self.transitions.append(t))
        self.k = 0
        self.writes: list[tuple[float, float]] = []

    def period(self, command=COMMAND, answer: bool = True, sample: Measurement | None = None,
               setpoint: bool = True):
        """One control period; returns what the tick wrote.  ``setpoint``: a setpoint arrives
        with the sample (the setpoint watchdog's liveness)."""
        written = self.sup.tick()
        self.writes.append(written)
        self.k += 1
        stamp = self.sup.on_sample(sample or reading(self.k), self.k * PERIOD_NS)
        if setpoint:
            self.sup.on_setpoint(stamp)
        if answer:
            self.answer(stamp, command)
        return written

    def answer(self, stamp: int, command=COMMAND) -> list[Verdict]:
        return [self.sup.on_command(m, stamp, p) for m, p in zip('ab', command)]

    def run(self, n: int, **kwargs) -> np.ndarray:
        return np.array([self.period(**kwargs) for _ in range(n)])

    def enabled(self, n: int = 2, auto: bool = False) -> 'Loop':
        """Armed, answered for ``n`` periods, enabled, and the enable ramp over."""
        self.sup.arm(auto_enable=auto)
        self.run(n)
        if not auto:
            ok, why = self.sup.enable()
            assert ok, why
        self.run(int(ENABLE_RAMP_S * RATE_HZ) + 2)
        assert self.sup.state == ENABLED
        return self


def assert_vent_ramp(p: np.ndarray, start, ramp_s: float = SAFE_RAMP_S, into: int = 0) -> None:
    """From ``start`` down to 0 Pa in ``ramp_s``, never up, 0 Pa after; ``into``: the first
    write is that many periods into the ramp (entered at the sample before)."""
    n = int(round(ramp_s * RATE_HZ))
    np.testing.assert_allclose(p[0], np.array(start) * (1.0 - into / n), rtol=1e-12)
    assert np.all(np.diff(p, axis=0) <= 1e-9)
    np.testing.assert_array_equal(p[n - into:], 0.0)
    assert np.all(p[:n - into - 1].max(axis=1) > 0.0)


# -- lifecycle and enable ---------------------------------------------------------------------
def test_start_is_disabled_and_writes_only_the_safe_command():
    loop = Loop()
    assert loop.sup.state == DISABLED
    np.testing.assert_array_equal(loop.run(50), 0.0)


def test_activate_arms_but_moves_nothing_until_enable():
    loop = Loop()
    loop.sup.arm()
    np.testing.assert_array_equal(loop.run(50), 0.0)
    assert loop.sup.state == DISABLED and loop.sup.status().armed


def test_enable_is_refused_unless_armed():
    loop = Loop()
    loop.run(5)
    ok, why = loop.sup.enable()
    assert not ok and 'not armed' in why and loop.sup.state == DISABLED


def test_enable_is_refused_unless_both_controllers_answer_fresh_samples():
    loop = Loop()
    loop.sup.arm()
    loop.run(5, answer=False)
    ok, why = loop.sup.enable()
    assert not ok and 'muscle a and b' in why
    loop.period()
    stamp = loop.sup.sample.stamp_ns
    loop.sup.on_command('a', stamp, 1e5)
    loop.run(FRESH_PERIODS, answer=False)             # a's answer is too old by now
    ok, why = loop.sup.enable()
    assert not ok and 'muscle a and b' in why


def test_auto_enable_enables_once_both_answer_and_never_over_a_latched_fault():
    loop = Loop()
    loop.sup.arm(auto_enable=True)
    assert loop.sup.enable_pending
    loop.run(3, answer=False)
    assert loop.sup.state == DISABLED
    loop.run(2)
    assert loop.sup.state == ENABLED and not loop.sup.enable_pending
    loop.sup.emergency_stop('test')
    loop.sup.arm(auto_enable=True)                     # re-armed over the latched fault
    assert not loop.sup.enable_pending
    loop.run(5)
    assert loop.sup.state == FAULT


def test_deactivate_disables_from_the_next_tick_and_a_latched_fault_stays_latched():
    loop = Loop().enabled()
    loop.sup.disarm()
    assert loop.sup.state == DISABLED
    assert_vent_ramp(loop.run(300), COMMAND)
    assert not loop.sup.enable()[0]                    # disarmed: refused
    loop.sup.arm()
    loop.sup.emergency_stop('test')
    loop.sup.disarm()
    assert loop.sup.state == FAULT


def test_enable_blends_in_from_the_measured_pressures_over_enable_ramp_s():
    loop = Loop()
    loop.sup.arm()
    loop.run(3)
    measured = loop.sup.sample.measurement
    assert loop.sup.enable()[0]
    p = loop.run(int(ENABLE_RAMP_S * RATE_HZ) + 5)
    np.testing.assert_allclose(p[0], (measured.pressure_a_pa, measured.pressure_b_pa))
    n = int(round(ENABLE_RAMP_S * RATE_HZ))
    w = np.arange(n) / n
    start = np.array([measured.pressure_a_pa, measured.pressure_b_pa])
    np.testing.assert_allclose(p[:n], start + w[:, None] * (np.array(COMMAND) - start),
                               rtol=1e-9)
    np.testing.assert_array_equal(p[n:], np.tile(COMMAND, (len(p) - n, 1)))


def test_enable_false_disables_and_clears_a_latched_fault():
    loop = Loop().enabled()
    loop.sup.emergency_stop('test')
    assert loop.sup.disable() == (True, 'disabled')
    assert loop.sup.state == DISABLED and loop.sup.fault_reason == ''
    assert loop.sup.enable()[0]


# -- emergency stop -------------------------------------------------------------------------
def test_emergency_stop_writes_the_safe_state_at_the_next_tick_and_latches_until_reset():
    loop = Loop().enabled()
    ok, _ = loop.sup.emergency_stop('service')
    assert ok and loop.sup.state == FAULT and 'emergency stop (service)' in loop.sup.fault_reason
    assert_vent_ramp(loop.run(300), COMMAND)           # the very next tick ramps down
    ok, why = loop.sup.enable()
    assert not ok and 'reset' in why
    assert loop.sup.status().counts['emergency_stop'] == 1


def test_reset_clears_the_fault_to_disabled_and_nothing_moves_until_enable():
    loop = Loop().enabled()
    loop.sup.emergency_stop('topic')
    loop.run(10)
    assert loop.sup.reset() == (True, 'fault cleared; disabled')
    assert loop.sup.state == DISABLED
    assert np.all(np.diff(loop.run(300), axis=0) <= 1e-9)
    assert loop.writes[-1] == (0.0, 0.0)
    assert loop.sup.reset()[1].startswith('no fault to reset')


# -- command watchdog -----------------------------------------------------------------------
def test_no_fresh_command_for_command_timeout_s_is_a_fault_and_the_last_one_holds_until_then():
    loop = Loop().enabled()
    p = loop.run(FRESH_PERIODS, answer=False)          # ages 0 .. command_timeout_s
    assert loop.sup.state == ENABLED
    np.testing.assert_array_equal(p, np.tile(COMMAND, (FRESH_PERIODS, 1)))
    late = loop.sup.status().lateness
    assert late.held[0] == late.held[1] == FRESH_PERIODS - 1      # the first was on time
    p = loop.run(300, answer=False)
    assert loop.sup.state == FAULT and 'command timeout' in loop.sup.fault_reason
    assert 'muscle a' in loop.sup.fault_reason and 'muscle b' in loop.sup.fault_reason
    assert loop.sup.status().lateness.missing == (1, 1)
    assert_vent_ramp(p, COMMAND)


def test_a_late_answer_within_command_timeout_s_is_written_and_counted_late_not_a_fault():
    loop = Loop().enabled()
    for _ in range(100):                               # each answer a sample behind
        previous = loop.sup.sample.stamp_ns
        loop.period(answer=False)
        loop.answer(previous, (3.0e5, 2.0e5))
    assert loop.sup.state == ENABLED and loop.sup.tick() == (3.0e5, 2.0e5)
    late = loop.sup.status().lateness
    assert late.late == (100, 100) and late.held == (0, 0) and late.missing == (0, 0)
    assert late.late_fraction > 0.3 and late.longest_gap_ms == pytest.approx(1.0)


def test_the_safe_state_comes_within_command_timeout_s_and_one_period_of_the_last_answer():
    loop = Loop().enabled()
    last_answered = loop.sup.sample.stamp_ns
    while loop.sup.state == ENABLED:
        loop.period(answer=False)
    # the fault's tick writes for the newest sample; its stamp is that tick's time
    reaction_s = (loop.sup.sample.stamp_ns - PERIOD_NS - last_answered) * 1e-9
    assert TIMEOUT_S < reaction_s <= TIMEOUT_S + 1.0 / RATE_HZ + 1e-12


def test_one_dead_controller_is_enough_for_the_command_timeout():
    loop = Loop().enabled()
    for _ in range(FRESH_PERIODS + 1):
        loop.period(answer=False)
        loop.sup.on_command('a', loop.sup.sample.stamp_ns, COMMAND[0])
    assert loop.sup.state == FAULT
    assert 'muscle b' in loop.sup.fault_reason and 'muscle a' not in loop.sup.fault_reason


def test_command_age_counts_samples_so_a_late_tick_is_not_a_late_controller():
    loop = Loop().enabled()
    for gap_periods in (1, 5, 50, 500):              # the loop's own clock late, not the answers
        loop.sup.tick()
        loop.k += gap_periods
        loop.answer(loop.sup.on_sample(reading(loop.k), loop.k * PERIOD_NS))
    assert loop.sup.state == ENABLED
    assert loop.sup.status().command_age_samples == (0, 0)


def test_a_relaunched_controller_moves_nothing_until_reset_and_enable():
    loop = Loop().enabled()
    loop.run(FRESH_PERIODS + 1, answer=False)
    assert loop.sup.state == FAULT
    p = loop.run(300)                                  # the controllers answer again
    assert loop.sup.state == FAULT and np.all(p[-100:] == 0.0)


def test_a_latched_fault_outlives_a_new_configure():
    loop = Loop(fault_reason='emergency stop (service)')
    loop.sup.arm(auto_enable=True)
    loop.run(10)
    assert loop.sup.state == FAULT and not loop.sup.enable()[0]


# -- input checks and the choke point ---------------------------------------------------------
@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf, 1e308, -1e308, -1.0,
                                 P_MAX * 1.001])
def test_a_non_finite_or_out_of_range_command_is_refused_and_counted(bad):
    loop = Loop().enabled()
    stamp = loop.sup.sample.stamp_ns
    assert loop.sup.on_command('b', stamp, bad) is Verdict.OUT_OF_RANGE
    assert loop.sup.status().counts['command_b'] == 1
    assert loop.sup.tick() == COMMAND and loop.sup.state == ENABLED   # not a fault by itself


def test_a_command_answering_no_recent_sample_is_refused_and_an_overtaken_one_dropped():
    loop = Loop().enabled()
    stamp = loop.sup.sample.stamp_ns
    assert loop.sup.on_command('a', stamp + 12345, 1e5) is Verdict.UNKNOWN_SAMPLE
    assert loop.sup.status().counts['command_a'] == 1
    assert loop.sup.on_command('a', stamp - PERIOD_NS, 1e5) is Verdict.OVERTAKEN
    assert loop.sup.status().counts['command_a'] == 1
    assert loop.sup.status().commands[0].pressure_pa == COMMAND[0]


def test_a_non_finite_sensor_reading_is_a_fault_and_counted():
    loop = Loop().enabled()
    m = reading(loop.k + 1)._replace(theta_rad=math.nan)
    loop.period(sample=m)
    assert loop.sup.state == FAULT and 'non-finite reading' in loop.sup.fault_reason
    assert loop.sup.status().counts['sensor'] == 1
    # the safe state starts at the sample before the bad one: the next tick is one period in
    assert_vent_ramp(loop.run(300), COMMAND, into=1)


def test_a_driver_error_is_a_fault_and_the_safe_command_is_what_to_write_instead():
    loop = Loop().enabled()
    safe = loop.sup.fault('driver write failed: EIO', driver=True)
    assert safe == COMMAND                             # the vent ramp's first point
    assert loop.sup.state == FAULT and loop.sup.status().counts['driver'] == 1
    assert_vent_ramp(loop.run(300), COMMAND)


def test_an_internal_error_latches_a_fault_but_keeps_the_first_reason():
    loop = Loop().enabled()
    loop.sup.emergency_stop('service')
    loop.sup.fault('internal error: boom')
    assert loop.sup.fault_reason == 'emergency stop (service)'


@pytest.mark.parametrize('pressures', [(-5e4, 9e5), (math.nan, math.inf), (1e308, -1e308)])
def test_hold_never_writes_what_the_sensors_claim_beyond_the_valve_range(pressures):
    loop = Loop(safe_state='hold').enabled()
    loop.period(sample=reading(loop.k + 1, pressures))
    loop.sup.emergency_stop('test')
    for p in loop.run(10).ravel():
        assert math.isfinite(p) and 0.0 <= p <= P_MAX


value = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                  st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, -1.0, 0.0,
                                   P_MAX, 2e6]))
action = st.one_of(
    st.tuples(st.just('command'), st.sampled_from('ab'), st.integers(-3, 1), value),
    st.tuples(st.just('sample'), value, value, value),
    st.tuples(st.sampled_from(['tick', 'enable', 'disable', 'estop', 'reset', 'arm', 'auto',
                               'disarm', 'driver', 'hold', 'vent', 'cocontract'])))


@hsettings(max_examples=200, deadline=None)
@given(actions=st.lists(action, min_size=1, max_size=80))
def test_whatever_comes_in_every_tick_is_finite_and_within_the_valve_range(actions):
    sup = Supervisor(config(), FaultDetector.from_settings(Settings()))
    k = 0
    out = []
    for a in actions:
        if a[0] == 'command':
            _, muscle, back, p = a
            sup.on_command(muscle, (k + back) * PERIOD_NS, p)
        elif a[0] == 'sample':
            k += 1
            sup.on_sample(Measurement(k * 1e-3, 0.0, 900.0, 800.0, a[1], a[2])
                          ._replace(force_a_n=a[3]), k * PERIOD_NS)
        elif a[0] == 'tick':
            out.append(sup.tick())
        elif a[0] in ('hold', 'vent', 'cocontract'):
            sup.config = config(safe_state=a[0])
        else:
            {'enable': sup.enable, 'disable': sup.disable, 'reset': sup.reset,
             'estop': lambda: sup.emergency_stop('test'), 'arm': sup.arm,
             'auto': lambda: sup.arm(auto_enable=True), 'disarm': sup.disarm,
             'driver': lambda: out.append(sup.fault('driver', driver=True))}[a[0]]()
        out.append(sup.tick())
    out += [(w.pressure_a_pa, w.pressure_b_pa) for w in sup.shutdown()]
    for pa, pb in out:
        assert math.isfinite(pa) and math.isfinite(pb)
        assert 0.0 <= pa <= P_MAX and 0.0 <= pb <= P_MAX


# -- sensor faults ----------------------------------------------------------------------------
def test_a_sensor_fault_detection_is_a_latched_fault_naming_the_check_and_found_again():
    # a few samples only: the detector's windowed checks (frozen, model, supply) need more
    loop = Loop(FaultDetector.from_settings(Settings()))
    loop.sup.arm()
    loop.run(2)
    assert loop.sup.enable()[0]
    loop.run(2)
    assert loop.sup.state == ENABLED
    loop.period(sample=reading(loop.k + 1, force_a=9000.0))
    sup = loop.sup
    assert sup.state == FAULT and 'out_of_range:force_a' in sup.fault_reason
    assert sup.status().sensor_faults == ('out_of_range:force_a',)
    loop.run(5)                                        # the reading is plausible again
    assert sup.state == FAULT
    assert sup.reset()[0] and sup.enable()[0]          # enable forgets the detections
    assert sup.status().sensor_faults == ()
    loop.period(sample=reading(loop.k + 1, force_a=9000.0))   # a fault that persists
    assert sup.state == FAULT and 'out_of_range:force_a' in sup.fault_reason


# -- safe states ------------------------------------------------------------------------------
def test_vent_ramps_from_the_last_written_command_to_0_pa_over_safe_ramp_s():
    loop = Loop().enabled()
    loop.sup.disable()
    assert_vent_ramp(loop.run(400), COMMAND)


def test_a_link_fault_vents_over_safe_ramp_s_without_samples():
    """The driver's link fails while enabled: no sample comes, each period reports the fault
    at its time, and the vent ramps on those times as it would on samples."""
    loop = Loop().enabled()
    t0 = loop.k * PERIOD_NS
    p = []
    for k in range(1, 400):
        p.append(loop.sup.tick())
        loop.sup.sensor_fault('I/O board link quiet', at_ns=t0 + k * PERIOD_NS)
    assert loop.sup.state == FAULT
    assert loop.sup.fault_reason == 'sensor fault: I/O board link quiet'
    assert p[0] == COMMAND                       # the period before the fault
    assert_vent_ramp(np.array(p[1:]), COMMAND)


def test_hold_keeps_the_pressures_measured_on_entry():
    loop = Loop(safe_state='hold').enabled()
    measured = loop.sup.sample.measurement
    loop.sup.emergency_stop('test')
    p = loop.run(300)
    np.testing.assert_array_equal(p, np.tile((measured.pressure_a_pa, measured.pressure_b_pa),
                                             (300, 1)))


def test_cocontract_ramps_to_safe_cocontract_pa():
    loop = Loop(safe_state='cocontract', safe_cocontract_pa=1.5e5).enabled()
    loop.sup.disable()
    p = loop.run(400)
    np.testing.assert_allclose(p[0], COMMAND)
    np.testing.assert_array_equal(p[int(SAFE_RAMP_S * RATE_HZ):], 1.5e5)


def test_a_new_safe_state_is_entered_at_once_unless_enabled():
    loop = Loop()
    loop.run(5)
    loop.sup.config = config(safe_state='cocontract', safe_ramp_s=0.0)
    assert loop.run(1)[0].tolist() == [1e5, 1e5]
    enabled = Loop().enabled()
    enabled.sup.config = config(safe_state='hold')
    assert enabled.sup.tick() == COMMAND


# -- shutdown ---------------------------------------------------------------------------------
def test_shutdown_is_the_safe_ramp_with_0_pa_last_and_latches_a_fault():
    loop = Loop().enabled()
    stamp = loop.sup.sample.stamp_ns
    writes = loop.sup.shutdown()
    n = int(round(SAFE_RAMP_S * RATE_HZ))
    assert len(writes) == n + 1
    assert [w.stamp_ns for w in writes[:n]] == [stamp + (k + 1) * PERIOD_NS for k in range(n)]
    p = np.array([(w.pressure_a_pa, w.pressure_b_pa) for w in writes])
    assert np.all(np.diff(p, axis=0) <= 1e-9) and p[0].max() > 0.0
    assert tuple(p[-1]) == (0.0, 0.0)
    assert loop.sup.state == FAULT and loop.sup.fault_reason == 'shutdown'
    assert not loop.sup.status().armed


def test_cleanup_ramps_to_the_safe_state_and_disables_but_keeps_a_latched_fault():
    loop = Loop().enabled()
    assert loop.sup.shutdown('cleanup')[-1][1:] == (0.0, 0.0)
    assert loop.sup.state == DISABLED
    latched = Loop().enabled()
    latched.sup.emergency_stop('test')
    latched.sup.shutdown('cleanup')
    assert latched.sup.state == FAULT and 'emergency stop' in latched.sup.fault_reason


def test_shutdown_in_hold_writes_the_held_pressures_once():
    loop = Loop(safe_state='hold').enabled()
    m = loop.sup.sample.measurement
    writes = loop.sup.shutdown()
    assert [w[1:] for w in writes] == [(m.pressure_a_pa, m.pressure_b_pa)]


# -- reporting and configuration --------------------------------------------------------------
def test_every_state_change_is_reported_once_with_its_reason():
    loop = Loop().enabled()
    loop.sup.emergency_stop('service')
    loop.sup.emergency_stop('service')                 # no change: not reported again
    loop.sup.reset()
    assert loop.transitions == [(DISABLED, ENABLED, ''),
                                (ENABLED, FAULT, 'emergency stop (service)'),
                                (FAULT, DISABLED, '')]


def test_status_reports_ages_counts_and_the_written_command():
    loop = Loop().enabled()
    loop.run(2, answer=False)
    s = loop.sup.status()
    assert s.command_age_samples == (2, 2)
    assert s.command_age_ms == (2.0, 2.0)
    assert s.written_pa == COMMAND and s.state == ENABLED and s.safe_state == 'vent'
    assert s.ticks == len(loop.writes) and s.samples == loop.k
    # the first of the two unanswered periods still wrote an answer to the newest sample
    assert s.lateness.held == (1, 1) and s.lateness.held_periods == 1
    assert s.lateness.held_fraction == 1 / s.lateness.periods


def test_the_config_comes_from_the_spec_and_refuses_a_value_out_of_range():
    c = SupervisorConfig.from_values({})
    for field in ('safe_state', 'safe_ramp_s', 'safe_cocontract_pa', 'enable_ramp_s',
                  'command_timeout_s'):
        assert getattr(c, field) == SUPERVISOR_SPEC[field].default
    assert c.pressure_max_pa == P_MAX
    with pytest.raises(ParameterError, match='command_timeout_s'):
        config(command_timeout_s=0.0)
    with pytest.raises(ParameterError, match='safe_state'):
        config(safe_state='drop')


# -- one authority for the valves ----------------------------------------------------------
def test_a_foreign_command_source_is_refused_and_counted_and_enabled_it_latches_the_fault():
    loop = Loop()
    sup = loop.sup
    sup.arm()
    loop.run(2)
    sup.command_source('a', '1 other publisher(s) on /x/muscle_a/pressure_command: /x/stray')
    assert loop.answer(sup.sample.stamp_ns) == [Verdict.FOREIGN, Verdict.ACCEPTED]
    ok, why = sup.enable()
    assert not ok and 'foreign command source' in why and '/x/stray' in why
    assert sup.status().counts['foreign_a'] == 2      # the appearance, the refused command
    sup.command_source('a', '')                       # the stray left: no restart needed
    loop.run(2)
    loop.enabled(0)
    assert sup.state == ENABLED
    sup.command_source('b', 'someone else')
    assert sup.state == FAULT and 'foreign command source for muscle b' in sup.fault_reason
    # from the next tick on, whatever was commanded: the vent ramp from the last write
    last = loop.writes[-1]
    rows = loop.run(int(SAFE_RAMP_S * RATE_HZ) + 2, command=(P_MAX, P_MAX))
    assert_vent_ramp(rows, last)
    sup.command_source('b', '')
    assert sup.reset()[0]
    loop.run(2)                                       # the paired controller's answers again
    ok, why = sup.enable()
    assert ok, why


# -- the independent torque and pressure monitor -------------------------------------------
def _torque(m: Measurement) -> float:
    return 0.03 * (m.force_a_n - m.force_b_n)           # a 30 mm moment arm


def test_the_monitor_latches_a_fault_on_measured_torque_beyond_the_limit_whoever_commanded():
    periods = SUPERVISOR_SPEC['monitor_periods'].default
    limit = Settings()['limits.torque_max_nm'] + SUPERVISOR_SPEC[
        'monitor_torque_margin_nm'].default
    sup = Supervisor(config(), torque_nm=_torque)
    sup.arm()
    k = 0

    def sample(force_a: float) -> None:
        nonlocal k
        k += 1
        sup.tick()
        stamp = sup.on_sample(reading(k, force_a=force_a), k * PERIOD_NS)
        for m, p in zip('ab', COMMAND):
            sup.on_command(m, stamp, p)

    for _ in range(3):
        sample(900.0)
    assert sup.enable()[0]
    over = 800.0 + (limit + 1.0) / 0.03                  # just beyond the limit
    for _ in range(periods - 1):
        sample(over)
    sample(900.0)                                        # a run shorter than periods: nothing
    for _ in range(periods - 1):
        sample(over)
    assert sup.state == ENABLED
    sample(over)
    assert sup.state == FAULT and sup.fault_reason.startswith('monitor: torque')
    assert sup.status().counts['monitor'] == 1
    sample(900.0)
    assert sup.reset()[0] and sup.enable()[0]            # recovery without a restart


@pytest.mark.parametrize('state', ['disabled', 'enabled'])
def test_the_monitor_latches_a_fault_on_a_pressure_beyond_the_limit_in_any_state(state):
    margin = SUPERVISOR_SPEC['monitor_pressure_margin_pa'].default
    loop = Loop(**{'monitor_periods': 3})
    if state == 'enabled':
        loop.enabled()
    high = (P_MAX + margin + 10.0, MEASURED[1])
    loop.run(2, sample=None)
    for k in range(3):
        assert loop.sup.state == ('enabled' if state == 'enabled' else 'disabled')
        loop.period(sample=reading(loop.k + 1, pressures=high))
    assert loop.sup.state == FAULT and 'pressure a' in loop.sup.fault_reason


def test_the_monitor_is_off_with_zero_periods():
    loop = Loop(**{'monitor_periods': 0})
    loop.enabled()
    for _ in range(20):
        loop.period(sample=reading(loop.k + 1, pressures=(2 * P_MAX, 2 * P_MAX)))
    assert loop.sup.state == ENABLED


# -- the setpoint watchdog (remote use) -----------------------------------------------------
WATCHDOG_S = 0.1
#: Periods (1 ms each) of a setpoint gap that are still alive: 0 .. WATCHDOG_S
ALIVE_PERIODS = int(round(WATCHDOG_S * RATE_HZ))


def test_the_setpoint_watchdog_is_off_by_default_and_no_setpoint_ever_is_no_fault():
    assert SupervisorConfig.from_values({}).setpoint_watchdog_s == 0.0
    loop = Loop().enabled()
    loop.run(2000, setpoint=False)
    assert loop.sup.state == ENABLED
    assert loop.sup.status().counts['setpoint_watchdog'] == 0


def test_setpoints_that_keep_coming_keep_the_joint_enabled():
    loop = Loop(setpoint_watchdog_s=WATCHDOG_S).enabled()
    loop.run(1000)
    assert loop.sup.state == ENABLED
    assert loop.sup.status().setpoint_age_s == 0.0


def test_no_setpoint_for_setpoint_watchdog_s_latches_a_fault_that_names_it_and_vents():
    loop = Loop(setpoint_watchdog_s=WATCHDOG_S).enabled(n=2)
    loop.run(5)
    loop.run(ALIVE_PERIODS, setpoint=False)              # gaps 1 .. WATCHDOG_S: alive
    assert loop.sup.state == ENABLED
    p = loop.run(300, setpoint=False)
    assert loop.sup.state == FAULT
    assert loop.sup.fault_reason.startswith('no setpoint for 0.101 s: the commander or its '
                                            'link is gone')
    assert loop.sup.status().counts['setpoint_watchdog'] == 1
    assert loop.transitions[-1][:2] == (ENABLED, FAULT)
    # the first tick still sees a gap of WATCHDOG_S (its newest sample); the next one faults
    np.testing.assert_array_equal(p[0], COMMAND)
    assert_vent_ramp(p[1:], COMMAND)


def test_the_watchdog_safe_state_comes_within_setpoint_watchdog_s_and_one_period():
    loop = Loop(setpoint_watchdog_s=WATCHDOG_S).enabled()
    loop.run(3)
    last = loop.sup.sample.stamp_ns
    while loop.sup.state == ENABLED:
        loop.period(setpoint=False)
    # the fault's tick writes for the newest sample; its stamp is that tick's time
    reaction_s = (loop.sup.sample.stamp_ns - PERIOD_NS - last) * 1e-9
    assert WATCHDOG_S < reaction_s <= WATCHDOG_S + 1.0 / RATE_HZ + 1e-12


def test_either_setpoint_topic_and_any_arrival_time_keep_it_alive_only_the_newest_counts():
    loop = Loop(setpoint_watchdog_s=WATCHDOG_S).enabled()
    for _ in range(3 * ALIVE_PERIODS):
        loop.period(setpoint=False)
        stamp = loop.sup.sample.stamp_ns
        loop.sup.on_setpoint(stamp)
        loop.sup.on_setpoint(stamp - 10 * PERIOD_NS)     # an older arrival changes nothing
    assert loop.sup.state == ENABLED
    assert loop.sup.status().setpoint_age_s == 0.0


def test_enable_starts_the_setpoint_clock_afresh():
    loop = Loop(setpoint_watchdog_s=WATCHDOG_S)
    loop.sup.arm()
    loop.run(2)
    loop.run(5 * ALIVE_PERIODS, setpoint=False)          # disabled: no watchdog, no fault
    assert loop.sup.state == DISABLED
    assert loop.sup.status().setpoint_age_s > WATCHDOG_S
    assert loop.sup.enable()[0]
    loop.run(ALIVE_PERIODS, setpoint=False)              # the old arrival does not count
    assert loop.sup.state == ENABLED
    loop.run(2, setpoint=False)
    assert loop.sup.state == FAULT and 'no setpoint' in loop.sup.fault_reason


def test_setpoints_that_return_move_nothing_until_reset_and_enable():
    loop = Loop(setpoint_watchdog_s=WATCHDOG_S).enabled()
    loop.run(ALIVE_PERIODS + 2, setpoint=False)
    assert loop.sup.state == FAULT
    loop.run(300)                            # the link is back
    assert loop.sup.state == FAULT and loop.writes[-1] == (0.0, 0.0)
    ok, why = loop.sup.enable()
    assert not ok and 'no setpoint' in why
    assert loop.sup.reset() == (True, 'fault cleared; disabled')
    loop.run(300)
    assert loop.sup.state == DISABLED and loop.writes[-1] == (0.0, 0.0)
    assert loop.sup.enable()[0]
    loop.run(int(ENABLE_RAMP_S * RATE_HZ) + 2)
    assert loop.sup.state == ENABLED and loop.writes[-1] == COMMAND
    assert loop.sup.status().counts['setpoint_watchdog'] == 1


def test_a_new_setpoint_watchdog_s_at_runtime_starts_its_clock_afresh():
    loop = Loop().enabled()
    loop.run(500, setpoint=False)                        # off: no setpoint for 0.5 s
    loop.sup.config = config(setpoint_watchdog_s=WATCHDOG_S)
    loop.run(ALIVE_PERIODS, setpoint=False)
    assert loop.sup.state == ENABLED
    loop.run(2, setpoint=False)
    assert loop.sup.state == FAULT and loop.sup.status().counts['setpoint_watchdog'] == 1


def test_setpoint_watchdog_s_out_of_range_is_refused_by_name():
    with pytest.raises(ParameterError, match='setpoint_watchdog_s'):
        config(setpoint_watchdog_s=-1.0)
    with pytest.raises(ParameterError, match='setpoint_watchdog_s'):
        config(setpoint_watchdog_s=math.nan)
