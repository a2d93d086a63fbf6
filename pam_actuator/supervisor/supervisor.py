# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""The hardware interface's rules without ROS: what reaches the valves, and when.

:class:`Supervisor` is the enable / fault / emergency-stop latch, the command freshness
watchdog, the enable blend, the safe states and their ramps, the shutdown sequence, the
sensor-fault detector hook and the single valve-write choke point of ``hardware_interface``,
in plain values (the split of control_toolbox's ``Pid`` and ``PidROS``).  The node is its
shell: clock, timers, messages, services, parameters and lifecycle call it; a driver loop
without ROS can call it the same way.

One control period, as the shell runs it::

    p_a, p_b = supervisor.tick()          # the command for this period; finite, in [0, P_max]
    driver.write(p_a, p_b)                # on an exception: supervisor.fault(..., driver=True)
    stamp = supervisor.on_sample(driver.read(), clock_ns)   # checked, numbered
    ... publish the sample with ``stamp``; the force controllers answer it ...
    supervisor.on_command('a', stamp, pressure_a)           # between ticks
    supervisor.on_command('b', stamp, pressure_b)

States (``state``):

=========  ===========================================================================
disabled   the start, and after ``disable``/``reset``/deactivation: the safe command
enabled    ``enable`` (armed, both commands fresh): the newest commands, blended in from
           the measured pressures over ``enable_ramp_s``
fault      ``emergency_stop``, a command timeout, a sensor fault (detector or non-finite
           reading), a non-finite command, a driver error, the torque and pressure
           monitor, a foreign command source while enabled: the safe command, latched
           until ``reset`` or ``disable``; ``enable`` is refused meanwhile
=========  ===========================================================================

*Armed* is the lifecycle's ACTIVE: only an armed supervisor enables, and disarming an enabled
one disables it.  The safe state (``safe_state``) is entered at the next tick, i.e. within one
control period: ``vent`` ramps from the last written command to 0 Pa over ``safe_ramp_s``,
``cocontract`` to ``safe_cocontract_pa``, ``hold`` keeps the pressures measured on entry.

Lateness is not death.  A command is stamped with the sample it answers, and its age is the
time between that sample's stamp and the newest sample's, so that a late tick of the loop's own
clock is not taken for a late controller.  Enabled, each period writes the newest command of
each muscle: on time when it answers the newest sample, *late* when it is new but answers an
older one, *held* when no new command came since the last period (the last good one is written
again).  Only a command older than ``command_timeout_s`` is a fault (*missing*): the safe state
comes within ``command_timeout_s`` plus one period of the last answer.  Every late, held and
missing period is counted per muscle (:class:`Lateness`).  In lockstep every sample is
answered before the next, so every period is on time.

One authority for the valves.  The shell tells the supervisor, every period, whether anyone
but the paired force controller publishes a muscle's commands (:meth:`command_source`); while
someone does, that muscle's commands are refused and counted (``foreign_a``/``foreign_b``),
``enable`` is refused, and an enabled supervisor latches a fault.

An independent monitor (defence in depth, whoever commanded the valves): the joint torque
from the measured forces beyond ``limits.torque_max_nm`` + ``monitor_torque_margin_nm``, or a
measured pressure beyond ``limits.pressure_max_pa`` + ``monitor_pressure_margin_pa``, for
``monitor_periods`` samples in a row latches a fault, in every state.

The setpoint watchdog, for a commander on another host (``setpoint_watchdog_s`` > 0): while
enabled, no setpoint message (torque or stiffness) for longer than that latches a fault, counted
as ``setpoint_watchdog``, so that a commander that dies or a link that drops puts the joint in
its safe state within ``setpoint_watchdog_s`` plus one period.  The shell tells
:meth:`Supervisor.on_setpoint` when each message arrived, in the samples' time base; any
publisher keeps it alive (liveness, not authority).  ``enable`` starts the clock afresh, and a
returning link moves nothing: the fault stays latched until ``reset`` and a new ``enable``.

``test/test_supervisor.py`` states every
rule as a test.  Times (ages, ramps) run on the samples' stamps: the twin's time in lockstep,
the node clock in real time.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections import OrderedDict
from typing import Callable, Mapping, NamedTuple

from ..core.params import SPEC, SUPERVISOR_SPEC
from ..core.samples import Measurement
from .detector import FaultDetector

__all__ = ['Supervisor', 'SupervisorConfig', 'SupervisorStatus', 'Command', 'Verdict',
           'Sample', 'SafeWrite', 'DISABLED', 'ENABLED', 'FAULT', 'MUSCLES', 'COUNTERS']

DISABLED, ENABLED, FAULT = 'disabled', 'enabled', 'fault'
#: The muscles, in the order of the pressure pairs.
MUSCLES = ('a', 'b')
#: What :attr:`SupervisorStatus.counts` counts: refused commands per muscle, non-finite
#: sensor samples, emergency stops, driver errors, per muscle each appearance of another
#: publisher than the paired one on its topic and each command refused while it was there,
#: monitor trips, setpoint watchdog trips.
COUNTERS = ('command_a', 'command_b', 'sensor', 'emergency_stop', 'driver', 'foreign_a',
            'foreign_b', 'monitor', 'setpoint_watchdog')
#: Samples whose stamps are remembered: a command answering an older one is refused.
_STAMPS_KEPT = 4096

#: SupervisorConfig field -> its parameter in the spec.
_KEYS = {'pressure_max_pa': 'limits.pressure_max_pa', 'safe_state': 'safe_state',
         'safe_ramp_s': 'safe_ramp_s', 'safe_cocontract_pa': 'safe_cocontract_pa',
         'enable_ramp_s': 'enable_ramp_s', 'command_timeout_s': 'command_timeout_s',
         'torque_max_nm': 'limits.torque_max_nm',
         'monitor_torque_margin_nm': 'monitor_torque_margin_nm',
         'monitor_pressure_margin_pa': 'monitor_pressure_margin_pa',
         'monitor_periods': 'monitor_periods', 'setpoint_watchdog_s': 'setpoint_watchdog_s'}


def _spec(key: str):
    return SPEC[key] if key in SPEC else SUPERVISOR_SPEC[key]


@dataclasses.dataclass(frozen=True)
class SupervisorConfig:
    """What the supervisor needs, validated against the parameter spec on construction.

    Build it with :meth:`from_values` (the defaults come from the spec, never from here).

    Parameters
    ----------
    pressure_max_pa : float > 0
        ``limits.pressure_max_pa``: the highest pressure ever written, Pa.
    period_s : float > 0
        The control period, ``1 / controller.rate_hz``, s (the shutdown ramp's step).
    safe_state : {'vent', 'hold', 'cocontract'}
    safe_ramp_s : float >= 0
        Ramp into ``vent`` or ``cocontract``, s.
    safe_cocontract_pa : float >= 0
        Both muscles' pressure in ``cocontract``, Pa (clamped to ``pressure_max_pa``).
    enable_ramp_s : float >= 0
        Blend from the measured pressures to the commands after ``enable``, s.
    command_timeout_s : float > 0
        Enabled, a command answering a sample this long before the newest one is a fault, s.
    torque_max_nm : float > 0
        ``limits.torque_max_nm``, N m: the monitor's torque limit (plus its margin).
    monitor_torque_margin_nm : float >= 0
        N m above ``torque_max_nm`` before the monitor counts a sample.
    monitor_pressure_margin_pa : float >= 0
        Pa above ``pressure_max_pa`` before the monitor counts a sample.
    monitor_periods : int >= 0
        Samples in a row beyond a monitor limit that latch the fault (0: monitor off).
    setpoint_watchdog_s : float >= 0
        Enabled, no setpoint arrival for longer than this is a fault, s (0: off).
    """

    pressure_max_pa: float
    period_s: float
    safe_state: str
    safe_ramp_s: float
    safe_cocontract_pa: float
    enable_ramp_s: float
    command_timeout_s: float
    torque_max_nm: float
    monitor_torque_margin_nm: float
    monitor_pressure_margin_pa: float
    monitor_periods: int
    setpoint_watchdog_s: float

    def __post_init__(self) -> None:
        for field, key in _KEYS.items():
            object.__setattr__(self, field, _spec(key).validate(getattr(self, field)))
        if not (math.isfinite(self.period_s) and self.period_s > 0.0):
            raise ValueError(f'period_s = {self.period_s!r}: must be a finite number > 0')

    @classmethod
    def from_values(cls, values: Mapping[str, object]) -> 'SupervisorConfig':
        """From parameter values by spec name (``limits.pressure_max_pa``, ``safe_state``,
        ``controller.rate_hz``, ...); a missing one takes the spec's default."""
        def get(key: str):
            return values[key] if key in values else _spec(key).default

        rate_hz = _spec('controller.rate_hz').validate(get('controller.rate_hz'))
        return cls(period_s=1.0 / rate_hz, **{f: get(k) for f, k in _KEYS.items()})


class Command(NamedTuple):
    """A muscle's newest accepted command: its stamp (ns, the sample it answers), the
    pressure (Pa) and the number of that sample (see :attr:`Supervisor.sample_index`)."""

    stamp_ns: int
    pressure_pa: float
    sample_index: int


class Verdict(enum.Enum):
    """What :meth:`Supervisor.on_command` did with a command."""

    ACCEPTED = 'accepted'
    #: an answer to an older sample than the newest command's: dropped, not counted
    OVERTAKEN = 'overtaken'
    #: non-finite or outside [0, pressure_max_pa]: refused and counted
    OUT_OF_RANGE = 'out of range'
    #: its stamp names no recent sample: refused and counted
    UNKNOWN_SAMPLE = 'unknown sample'
    #: another publisher than the paired one is on the muscle's topic: refused and counted
    FOREIGN = 'foreign source'


class Sample(NamedTuple):
    """The newest sample: stamp (ns), number (1 for the first) and the reading."""

    stamp_ns: int
    index: int
    measurement: Measurement


class SafeWrite(NamedTuple):
    """One write of the shutdown sequence: the stamp it stands for (ns) and the pressures."""

    stamp_ns: int
    pressure_a_pa: float
    pressure_b_pa: float


@dataclasses.dataclass(frozen=True)
class Lateness:
    """The enabled periods and how their commands came, per muscle (a, b).

    ``late``: a new command that answers an older sample than the newest; ``held``: no new
    command since the last period, the last good one written again; ``missing``: older than
    ``command_timeout_s``, the fault.  A period counts once in :attr:`late_periods` (or
    :attr:`held_periods`) if either muscle's command was late (held).  ``longest_gap_ms``: the
    oldest a command in force has been, ms.
    """

    periods: int = 0
    late: tuple[int, int] = (0, 0)
    held: tuple[int, int] = (0, 0)
    missing: tuple[int, int] = (0, 0)
    late_periods: int = 0
    held_periods: int = 0
    longest_gap_ms: float = 0.0

    @property
    def late_fraction(self) -> float:
        """Late periods per enabled period (0 before the first)."""
        return self.late_periods / self.periods if self.periods else 0.0

    @property
    def held_fraction(self) -> float:
        """Held periods per enabled period (0 before the first)."""
        return self.held_periods / self.periods if self.periods else 0.0


class _LatenessCounter:
    """The running counts behind :class:`Lateness`, updated in place once per enabled
    period (the loop's hot path), frozen into a :class:`Lateness` only when asked."""

    __slots__ = ('periods', 'late', 'held', 'missing', 'late_periods', 'held_periods',
                 'longest_gap_ms')

    def __init__(self) -> None:
        self.periods = self.late_periods = self.held_periods = 0
        self.late, self.held, self.missing = [0, 0], [0, 0], [0, 0]
        self.longest_gap_ms = 0.0

    def count(self, late: tuple[bool, bool], held: tuple[bool, bool],
              missing: tuple[bool, bool], gap_ms: float) -> None:
        """One more enabled period, how its commands came."""
        self.periods += 1
        for i in range(2):
            self.late[i] += late[i]
            self.held[i] += held[i]
            self.missing[i] += missing[i]
        self.late_periods += late[0] or late[1]
        self.held_periods += held[0] or held[1]
        if gap_ms > self.longest_gap_ms:
            self.longest_gap_ms = gap_ms

    def frozen(self) -> Lateness:
        """The counts so far."""
        return Lateness(self.periods, tuple(self.late), tuple(self.held), tuple(self.missing),
                        self.late_periods, self.held_periods, self.longest_gap_ms)


@dataclasses.dataclass(frozen=True)
class SupervisorStatus:
    """A snapshot for diagnostics (:meth:`Supervisor.status`).

    ``commands``: per muscle, the newest accepted command (None: none yet);
    ``command_age_samples``/``command_age_ms``: samples and ms between the newest sample and
    the one that command answers.  ``counts``: see
    :data:`COUNTERS`.  ``written_pa``: the last command returned by a tick or a fault, Pa.
    ``sensor_faults``: the detector's latched codes (``check:channel``).  ``lateness``: how the
    commands of the enabled periods came (:class:`Lateness`).  ``setpoint_age_s``: s between
    the newest setpoint arrival (:meth:`Supervisor.on_setpoint`) and the newest sample (None:
    none yet).
    """

    state: str
    fault_reason: str
    armed: bool
    safe_state: str
    ticks: int
    samples: int
    commands: tuple[Command | None, Command | None]
    command_age_samples: tuple[int | None, int | None]
    command_age_ms: tuple[float | None, float | None]
    counts: Mapping[str, int]
    written_pa: tuple[float, float]
    sensor_faults: tuple[str, ...]
    lateness: Lateness
    setpoint_age_s: float | None


def _clamp(p: tuple[float, float], pmax: float) -> tuple[float, float]:
    """Each pressure within [0, pmax]; a non-finite one is 0 Pa."""
    return (min(max(p[0], 0.0), pmax) if math.isfinite(p[0]) else 0.0,
            min(max(p[1], 0.0), pmax) if math.isfinite(p[1]) else 0.0)


def _timeout_text(late: list[str], commands, index: int, stamp_ns: int,
                  config: SupervisorConfig) -> str:
    """The fault reason of a command timeout, naming each late muscle and its age."""
    parts = []
    for m in late:
        c = commands[MUSCLES.index(m)]
        age = ('none received' if c is None else
               f'{(stamp_ns - c.stamp_ns) * 1e-6:.3g} ms ({index - c.sample_index} samples) '
               'behind')
        parts.append(f'muscle {m} {age}')
    return (f'command timeout: {", ".join(parts)} (limit {config.command_timeout_s * 1e3:.3g} '
            'ms)')


def _toward(start: tuple[float, float], target: tuple[float, float],
            w: float) -> tuple[float, float]:
    """``start + w (target - start)`` per muscle (w in [0, 1])."""
    return (start[0] + w * (target[0] - start[0]), start[1] + w * (target[1] - start[1]))


def _blend(start: tuple[float, float], target: tuple[float, float], elapsed_ns: int,
           ramp_s: float) -> tuple[float, float]:
    """``target`` (Pa), blended in from ``start`` (Pa) over ``ramp_s`` (s), ``elapsed_ns``
    (ns) after the blend began: the enable ramp."""
    if ramp_s > 0.0:
        w = elapsed_ns * 1e-9 / ramp_s
        if w < 1.0:
            return _toward(start, target, max(w, 0.0))
    return target


class _SafeState:
    """The safe state entered last: its mode (``safe_state`` on entry), the time of entry
    (ns) and where it starts (Pa): the command written last, or in ``hold`` the pressures
    measured on entry."""

    __slots__ = ('mode', 'entry_ns', 'start')

    def __init__(self, mode: str) -> None:
        self.mode = mode
        self.entry_ns = 0
        self.start = (0.0, 0.0)

    def enter(self, config: SupervisorConfig, at_ns: int, measured: Measurement | None,
              written: tuple[float, float]) -> None:
        """Enter ``config.safe_state`` at ``at_ns`` (ns), from ``written`` (Pa) or, in
        ``hold``, from the ``measured`` pressures when there is a sample."""
        self.mode = config.safe_state
        self.entry_ns = at_ns
        m = measured
        self.start = (_clamp((m.pressure_a_pa, m.pressure_b_pa), config.pressure_max_pa)
                      if self.mode == 'hold' and m is not None else written)

    def target(self, config: SupervisorConfig) -> tuple[float, float]:
        """Where the safe state ends, Pa: the start (hold), 0 (vent) or the cocontraction."""
        if self.mode == 'hold':
            return self.start
        p = 0.0 if self.mode == 'vent' else config.safe_cocontract_pa
        return p, p

    def command(self, at_ns: int, config: SupervisorConfig) -> tuple[float, float]:
        """The safe command at ``at_ns`` (ns), Pa: ramped from the start to the target over
        ``config.safe_ramp_s`` (s) from the entry (held in ``hold``)."""
        if self.mode == 'hold':
            return self.start
        ramp = config.safe_ramp_s
        t = at_ns - self.entry_ns
        w = 1.0 if ramp <= 0.0 else min(max(t * 1e-9 / ramp, 0.0), 1.0)
        return _toward(self.start, self.target(config), w)


class _Monitor:
    """The torque and pressure monitor (see the module docs): counts the finite samples in a
    row beyond a limit, and names the fault when the count reaches ``monitor_periods``."""

    __slots__ = ('_torque_nm', 'beyond')

    def __init__(self, torque_nm: Callable[[Measurement], float] | None) -> None:
        self._torque_nm = torque_nm
        #: samples in a row beyond a monitor limit
        self.beyond = 0

    def check(self, m: Measurement, stamp_ns: int, config: SupervisorConfig) -> str:
        """One finite sample taken at ``stamp_ns`` (ns), on the limits of ``config``: the
        fault reason when it is the ``monitor_periods``-th in a row beyond a limit, else ''
        (also when the monitor is off, ``monitor_periods`` 0)."""
        c = config
        if c.monitor_periods <= 0:
            return ''
        p_limit = c.pressure_max_pa + c.monitor_pressure_margin_pa
        t_limit = c.torque_max_nm + c.monitor_torque_margin_nm
        torque = self._torque_nm(m) if self._torque_nm is not None else 0.0
        over = []
        if abs(torque) > t_limit:
            over.append(f'torque {torque:.4g} N m beyond +-{t_limit:g}')
        for name, p in (('a', m.pressure_a_pa), ('b', m.pressure_b_pa)):
            if p > p_limit:
                over.append(f'pressure {name} {p:.4g} Pa above {p_limit:g}')
        if not over:
            self.beyond = 0
            return ''
        self.beyond += 1
        if self.beyond != c.monitor_periods:
            return ''
        return (f'monitor: {", ".join(over)} for {self.beyond} samples '
                f'(at {stamp_ns * 1e-9:.6f} s)')


class _SetpointWatchdog:
    """The setpoint watchdog's clock (see the module docs): the newest setpoint arrival and
    the time it restarted from (``enable``, a new ``setpoint_watchdog_s``), ns on the
    samples' time base."""

    __slots__ = ('newest_ns', 'since_ns')

    def __init__(self) -> None:
        #: the newest setpoint arrival, ns; None: none yet
        self.newest_ns: int | None = None
        #: the watchdog counts from here when no setpoint came since, ns
        self.since_ns = 0

    def arrived(self, arrival_ns: int) -> None:
        """A setpoint message arrived at ``arrival_ns`` (ns)."""
        if self.newest_ns is None or arrival_ns > self.newest_ns:
            self.newest_ns = arrival_ns

    def expired(self, now_ns: int, limit_s: float) -> str:
        """The fault reason when no setpoint came since the restart, or none for longer than
        ``limit_s`` (s), at ``now_ns`` (ns); else ''."""
        since = self.since_ns
        if self.newest_ns is not None and self.newest_ns > since:
            since = self.newest_ns
        # in ns: a gap of exactly limit_s is alive, whatever the float rounding
        gap_ns = now_ns - since
        if gap_ns <= int(round(limit_s * 1e9)):
            return ''
        return (f'no setpoint for {gap_ns * 1e-9:.3g} s: the commander or its link is gone '
                f'(setpoint_watchdog_s {limit_s:g} s)')

    def age_s(self, now_ns: int | None) -> float | None:
        """s from the newest arrival to ``now_ns`` (ns); None without either."""
        if self.newest_ns is None or now_ns is None:
            return None
        return (now_ns - self.newest_ns) * 1e-9


class _CommandBook:
    """The force controllers' commands, per muscle (a, b): the newest accepted one, whether
    one came since the last period, and what else publishes the muscle's commands; and the
    recent samples' numbers by stamp, so that a command names the sample it answers."""

    __slots__ = ('commands', 'new', 'foreign', '_index_of')

    def __init__(self) -> None:
        #: per muscle, the newest accepted command
        self.commands: list[Command | None] = [None, None]
        #: per muscle, a command came since the last period
        self.new = [False, False]
        #: per muscle, what else publishes its commands ('' : only the paired source)
        self.foreign = ['', '']
        #: sample stamp (ns) -> its number (1, 2, ...): a command's age is counted in samples
        self._index_of: OrderedDict[int, int] = OrderedDict()

    def numbered(self, stamp_ns: int, index: int) -> None:
        """The sample stamped ``stamp_ns`` (ns) is number ``index``: commands may answer it
        while it is among the newest ``_STAMPS_KEPT``."""
        self._index_of[stamp_ns] = index
        if len(self._index_of) > _STAMPS_KEPT:
            self._index_of.popitem(last=False)

    def offer(self, i: int, stamp_ns: int, pressure_pa: float, pmax_pa: float) -> Verdict:
        """Muscle ``i``'s (0: a, 1: b) command of ``pressure_pa`` (Pa) answering the sample
        stamped ``stamp_ns`` (ns): kept as the newest unless foreign, non-finite, outside
        [0, ``pmax_pa``], answering no recent sample or overtaken (counting is the caller's)."""
        if self.foreign[i]:
            return Verdict.FOREIGN
        if not (math.isfinite(pressure_pa) and 0.0 <= pressure_pa <= pmax_pa * (1 + 1e-12)):
            return Verdict.OUT_OF_RANGE
        index = self._index_of.get(stamp_ns)
        if index is None:
            return Verdict.UNKNOWN_SAMPLE
        old = self.commands[i]
        if old is not None and index < old.sample_index:
            return Verdict.OVERTAKEN
        self.commands[i] = Command(stamp_ns, pressure_pa, index)
        self.new[i] = True
        return Verdict.ACCEPTED

    def fresh(self, newest_ns: int | None, timeout_s: float) -> tuple[bool, bool]:
        """Per muscle, its newest command answers a sample within ``timeout_s`` (s) of the
        newest one, stamped ``newest_ns`` (ns)."""
        # in ns: an age of exactly timeout_s is fresh, whatever the float rounding
        limit_ns = int(round(timeout_s * 1e9))
        a, b = self.commands
        return (a is not None and newest_ns - a.stamp_ns <= limit_ns,
                b is not None and newest_ns - b.stamp_ns <= limit_ns)

    def answered(self, stamp_ns: int | None) -> bool:
        """Both newest commands answer the sample stamped ``stamp_ns`` (ns)."""
        return stamp_ns is not None and all(c is not None and c.stamp_ns == stamp_ns
                                            for c in self.commands)

    def pressures(self) -> tuple[float, float]:
        """The newest commands' pressures (P_a, P_b), Pa (both must have come)."""
        return self.commands[0].pressure_pa, self.commands[1].pressure_pa


class Supervisor:
    """The hardware interface's latch, watchdog, safe states and valve-write choke point.

    The state machine of the fault table (see the module docs): every change of :attr:`state`
    goes through one transition, which enters the safe state.  It asks its parts: the
    commands' book (:class:`_CommandBook`), the torque and pressure monitor
    (:class:`_Monitor`), the setpoint watchdog's clock (:class:`_SetpointWatchdog`), the safe
    state's ramp (:class:`_SafeState`) and the detector, and counts what they find.

    Parameters
    ----------
    config : SupervisorConfig
    detector : FaultDetector, optional
        Run on every sample (:meth:`on_sample`); a detection is a fault.  None: only the
        non-finite check.
    fault_reason : str
        Non-empty: start latched in ``fault`` for this reason (a latched fault outlives the
        supervisor that saw it: the node builds a new one at each configure).
    on_transition : callable, optional
        ``on_transition(old_state, new_state, reason)`` after every change of :attr:`state`
        (the shell publishes and logs it); it must not raise.
    torque_nm : callable, optional
        ``torque_nm(measurement)``: the joint torque from the measured forces, N m (the
        geometry's eq. (2)), for the torque monitor; None: only the pressures are monitored.
    """

    def __init__(self, config: SupervisorConfig, detector: FaultDetector | None = None,
                 fault_reason: str = '',
                 on_transition: Callable[[str, str, str], None] | None = None,
                 torque_nm: Callable[[Measurement], float] | None = None) -> None:
        self._config = config
        self._detector = detector
        self._monitor = _Monitor(torque_nm)
        self._notify = on_transition
        self._state = FAULT if fault_reason else DISABLED
        self._reason = fault_reason
        self._armed = False
        self._enable_pending = False
        self._counts = dict.fromkeys(COUNTERS, 0)
        self._ticks = 0
        self._lateness = _LatenessCounter()
        self._book = _CommandBook()
        self._index = 0
        self._stamp_ns: int | None = None
        #: the loop's newest time, ns: the newest sample's stamp, or a later failed read of a
        #: link that went quiet or bad (the safe ramp runs on it while no sample comes)
        self._time_ns: int | None = None
        self._measurement: Measurement | None = None
        self._written = (0.0, 0.0)
        self._safe = _SafeState(config.safe_state)
        self._enable_ns = 0
        self._enable_from = (0.0, 0.0)
        self._setpoints = _SetpointWatchdog()

    # -- read-only state ------------------------------------------------------------------
    @property
    def config(self) -> SupervisorConfig:
        """The settings in force; set new ones to apply them from the next tick (a new
        ``safe_state`` is entered at once unless enabled; a latched fault stays latched)."""
        return self._config

    @config.setter
    def config(self, config: SupervisorConfig) -> None:
        old, self._config = self._config, config
        if config.setpoint_watchdog_s != old.setpoint_watchdog_s:
            self._setpoints.since_ns = self._stamp_ns or 0  # a new watchdog starts afresh
        if config.safe_state != old.safe_state and self._state != ENABLED:
            self._go(self._state, self._reason)

    @property
    def state(self) -> str:
        """``disabled``, ``enabled`` or ``fault``."""
        return self._state

    @property
    def fault_reason(self) -> str:
        """Why the fault latched (empty unless ``fault``)."""
        return self._reason

    @property
    def enable_pending(self) -> bool:
        """``arm(auto_enable=True)`` waits for both commands to be fresh, then enables."""
        return self._enable_pending

    @property
    def sample(self) -> Sample | None:
        """The newest sample: its stamp, number and reading (None before the first)."""
        if self._stamp_ns is None:
            return None
        return Sample(self._stamp_ns, self._index, self._measurement)

    def answered(self) -> bool:
        """Both newest commands answer the newest sample (lockstep steps on that)."""
        return self._book.answered(self._stamp_ns)

    def status(self) -> SupervisorStatus:
        """Everything diagnostics reports, at once."""
        commands = self._book.commands
        ages = tuple(None if c is None else self._index - c.sample_index for c in commands)
        ms = tuple(None if c is None or self._stamp_ns is None
                   else (self._stamp_ns - c.stamp_ns) * 1e-6 for c in commands)
        codes = () if self._detector is None else tuple(sorted(self._detector.codes))
        setpoint_age = self._setpoints.age_s(self._stamp_ns)
        return SupervisorStatus(self._state, self._reason, self._armed, self._safe.mode,
                                self._ticks, self._index, tuple(commands), ages, ms,
                                dict(self._counts), self._written, codes,
                                self._lateness.frozen(), setpoint_age)

    # -- operator and lifecycle -----------------------------------------------------------
    def arm(self, auto_enable: bool = False) -> None:
        """Arm; ``auto_enable``: enable by itself once both commands are fresh (not while a
        fault is latched)."""
        self._armed = True
        self._enable_pending = bool(auto_enable) and self._state != FAULT

    def disarm(self) -> None:
        """Disarm: an enabled supervisor is disabled (a latched fault stays latched)."""
        self._armed = False
        self._enable_pending = False
        if self._state == ENABLED:
            self._go(DISABLED, 'deactivated')

    def enable(self) -> tuple[bool, str]:
        """Start the motion: refused while a fault is latched, unless armed, and unless both
        commands are fresh.  The commands are blended in from the measured pressures, and the
        detector forgets its latched faults (one that persists is found again at once).

        Returns
        -------
        (bool, str)
            Success and a message for the operator.
        """
        if self._state == FAULT:
            return False, f'latched fault ({self._reason}): call reset or enable false first'
        if self._state == ENABLED:
            return True, 'already enabled'
        if not self._armed:
            return False, 'not armed: activate the hardware interface first'
        foreign = [f'muscle {m}: {why}' for m, why in zip(MUSCLES, self._book.foreign) if why]
        if foreign:
            return False, 'foreign command source (' + '; '.join(foreign) + ')'
        fresh = self._book.fresh(self._stamp_ns, self._config.command_timeout_s)
        stale = [m for m, f in zip(MUSCLES, fresh) if not f]
        if stale:
            return False, ('no fresh pressure command from the force controller of muscle '
                           + ' and '.join(stale) + ': is it running and active?')
        if self._detector is not None:
            self._detector.reset()
        self._enable_ns = self._stamp_ns or 0
        self._setpoints.since_ns = self._enable_ns     # the setpoint watchdog starts afresh
        m = self._measurement
        self._enable_from = (_clamp((m.pressure_a_pa, m.pressure_b_pa),
                                    self._config.pressure_max_pa)
                             if m is not None else self._written)
        self._enable_pending = False
        self._go(ENABLED)
        return True, 'enabled'

    def disable(self) -> tuple[bool, str]:
        """Disable (the safe state from the next tick); also clears a latched fault."""
        self._go(DISABLED)
        return True, 'disabled'

    def emergency_stop(self, source: str) -> tuple[bool, str]:
        """Latch a fault (the safe state from the next tick) until :meth:`reset`."""
        self._counts['emergency_stop'] += 1
        self._enable_pending = False
        self._go(FAULT, f'emergency stop ({source})')
        return True, 'safe state, latched until reset'

    def reset(self) -> tuple[bool, str]:
        """Clear a latched fault, to disabled (nothing moves until :meth:`enable`)."""
        if self._state != FAULT:
            return True, f'no fault to reset ({self._state})'
        self._go(DISABLED)
        return True, 'fault cleared; disabled'

    def fault(self, reason: str, driver: bool = False) -> tuple[float, float]:
        """Latch a fault found outside the supervisor and return the safe command to write
        now (Pa, finite, within [0, pressure_max_pa]).

        ``driver``: the driver refused a write (counted; the fault is entered again with this
        reason); otherwise an internal error of the caller, which does not replace a fault
        latched already.
        """
        if driver:
            self._counts['driver'] += 1
        if driver or self._state != FAULT:
            self._go(FAULT, reason)
        self._written = _clamp(self._safe.command(self._time_ns or 0, self._config),
                               self._config.pressure_max_pa)
        return self._written

    def sensor_fault(self, reason: str, at_ns: int | None = None) -> tuple[float, float]:
        """A sensor fault found by the driver (its link to the sensors failed: ``reason``
        names how): counted as ``sensor``, latched as ``sensor fault: REASON`` unless a fault
        is latched already; returns the safe command (Pa).

        ``at_ns`` is the time of the failed read (ns, on the samples' clock).  No sample comes
        with a link fault, so the safe ramp runs on these times instead: the loop that reports
        the fault every period vents over ``safe_ramp_s`` as it would with samples.
        """
        self._counts['sensor'] += 1
        if at_ns is not None:
            self._time_ns = at_ns if self._time_ns is None else max(self._time_ns, at_ns)
        if self._state != FAULT:
            self._go(FAULT, f'sensor fault: {reason}')
        self._written = _clamp(self._safe.command(self._time_ns or 0, self._config),
                               self._config.pressure_max_pa)
        return self._written

    # -- the loop -------------------------------------------------------------------------
    def on_command(self, muscle: str, stamp_ns: int, pressure_pa: float) -> Verdict:
        """A force controller's pressure command (Pa) for muscle ``a`` or ``b``, stamped with
        the sample it answers (ns); refused unless finite, within [0, pressure_max_pa] and
        answering one of the recent samples."""
        verdict = self._book.offer(MUSCLES.index(muscle), stamp_ns, pressure_pa,
                                   self._config.pressure_max_pa)
        if verdict is Verdict.FOREIGN:
            self._counts[f'foreign_{muscle}'] += 1
        elif verdict is Verdict.OUT_OF_RANGE or verdict is Verdict.UNKNOWN_SAMPLE:
            self._counts[f'command_{muscle}'] += 1
        return verdict

    def command_source(self, muscle: str, foreign: str) -> None:
        """Who publishes muscle ``a``'s or ``b``'s commands, as the shell finds each period:
        ``''`` when only the paired force controller (or nobody) does, else what else does.

        While ``foreign`` is set the muscle's commands are refused (:attr:`Verdict.FOREIGN`,
        counted) and ``enable`` is refused; enabled, the fault latches at once (the commands
        accepted since the last period are not written: the safe state is).
        """
        i = MUSCLES.index(muscle)
        if foreign and not self._book.foreign[i]:
            self._counts[f'foreign_{muscle}'] += 1
        self._book.foreign[i] = foreign
        if foreign and self._state == ENABLED:
            self._go(FAULT, f'foreign command source for muscle {muscle}: {foreign}')

    def on_setpoint(self, arrival_ns: int) -> None:
        """A setpoint message (torque or stiffness, valid or not, from any publisher) arrived
        at ``arrival_ns``, in the samples' time base (ns): the setpoint watchdog's liveness."""
        self._setpoints.arrived(arrival_ns)

    def tick(self) -> tuple[float, float]:
        """The valve command of this control period, (P_a, P_b) Pa: finite and within
        [0, pressure_max_pa] whatever came in.  Enabled: the newest commands (blended in after
        enable), unless one is stale (a fault); otherwise the safe state."""
        self._ticks += 1
        book = self._book
        timeout_s = self._config.command_timeout_s
        if self._enable_pending and all(book.fresh(self._stamp_ns, timeout_s)):
            self.enable()
        if self._state == ENABLED:
            # how this period's commands came; a missing one is the fault
            missing = tuple(not f for f in book.fresh(self._stamp_ns, timeout_s))
            late = tuple(book.new[i] and not missing[i] and c.stamp_ns != self._stamp_ns
                         for i, c in enumerate(book.commands))
            held = tuple(not book.new[i] and not missing[i] for i in range(2))
            gap_ms = max((self._stamp_ns - c.stamp_ns) * 1e-6 for c in book.commands)
            self._lateness.count(late, held, missing, gap_ms)
            if any(missing):
                self._go(FAULT, _timeout_text(
                    [m for m, x in zip(MUSCLES, missing) if x], book.commands, self._index,
                    self._stamp_ns, self._config))
            elif self._config.setpoint_watchdog_s > 0.0:
                gone = self._setpoints.expired(self._stamp_ns or 0,
                                               self._config.setpoint_watchdog_s)
                if gone:
                    self._counts['setpoint_watchdog'] += 1
                    self._go(FAULT, gone)
        book.new = [False, False]
        if self._state == ENABLED and not self._armed:
            self._go(DISABLED, 'not active')            # cannot be; never move unarmed
        if self._state == ENABLED:
            pa, pb = _blend(self._enable_from, book.pressures(),
                            (self._stamp_ns or 0) - self._enable_ns, self._config.enable_ramp_s)
        else:
            pa, pb = self._safe.command(self._time_ns or 0, self._config)
        # the choke point: nothing non-finite or out of range leaves the supervisor
        if not (math.isfinite(pa) and math.isfinite(pb)):
            self._go(FAULT, f'non-finite command ({pa!r}, {pb!r})')
            pa, pb = self._safe.command(self._time_ns or 0, self._config)
        self._written = _clamp((pa, pb), self._config.pressure_max_pa)
        return self._written

    def on_sample(self, measurement: Measurement, stamp_ns: int) -> int:
        """The sample read after this period's write, taken at ``stamp_ns`` (ns).

        Checks it (the detector on the commands in force over the period that ended with it;
        a non-finite reading) and numbers it.  Returns the stamp it is known by: ``stamp_ns``,
        or one more than the previous stamp where the clock did not advance (a stamp must
        identify a sample).
        """
        if self._stamp_ns is not None and stamp_ns <= self._stamp_ns:
            stamp_ns = self._stamp_ns + 1
        if self._detector is not None:
            for d in self._detector.step(measurement, *self._written):
                if self._state != FAULT:
                    self._go(FAULT, f'sensor fault {d.code} at {d.time_s:.6f} s: {d.message}')
        if not all(math.isfinite(x) for x in measurement):
            self._counts['sensor'] += 1
            if self._state != FAULT:
                self._go(FAULT, f'sensor: non-finite reading {tuple(measurement)}')
        else:
            trip = self._monitor.check(measurement, stamp_ns, self._config)
            if trip:
                self._counts['monitor'] += 1
                if self._state != FAULT:
                    self._go(FAULT, trip)
        self._stamp_ns = stamp_ns
        self._time_ns = stamp_ns if self._time_ns is None else max(self._time_ns, stamp_ns)
        self._index += 1
        self._book.numbered(stamp_ns, self._index)
        self._measurement = measurement
        return stamp_ns

    def shutdown(self, why: str = 'shutdown') -> list[SafeWrite]:
        """The writes that end the run: the safe ramp, one per control period, the final safe
        command last (0 Pa in ``vent``).

        ``why``: ``cleanup`` disables (a latched fault stays latched); anything else
        (``shutdown``, ``error``) latches a fault for that reason unless one is latched
        already.  The supervisor takes no more samples after this in a normal run; the
        writes stand for the periods after the newest sample.
        """
        self._armed = False
        self._enable_pending = False
        if self._state == ENABLED or (why != 'cleanup' and self._state != FAULT):
            self._go(DISABLED if why == 'cleanup' else FAULT, '' if why == 'cleanup' else why)
        ramp_s = 0.0 if self._safe.mode == 'hold' else self._config.safe_ramp_s
        period_ns = int(round(self._config.period_s * 1e9))
        start = self._time_ns or 0
        pmax = self._config.pressure_max_pa
        out = []
        for k in range(int(math.ceil(ramp_s / self._config.period_s))):
            t_ns = start + (k + 1) * period_ns
            out.append(SafeWrite(t_ns, *_clamp(self._safe.command(t_ns, self._config), pmax)))
        final = _clamp(self._safe.target(self._config), pmax)
        out.append(SafeWrite(out[-1].stamp_ns if out else start, *final))
        self._written = final
        return out

    # -- the one transition ---------------------------------------------------------------
    def _go(self, state: str, reason: str = '') -> None:
        """Go to ``state`` for ``reason`` (kept as :attr:`fault_reason` in ``fault``): every
        change of :attr:`state` comes here.  To disabled or fault, the safe state starts at
        the loop's newest time."""
        self._reason = reason if state == FAULT else ''
        if state != ENABLED:
            self._safe.enter(self._config, self._time_ns or 0, self._measurement,
                             self._written)
        was, self._state = self._state, state
        if was != state and self._notify is not None:
            self._notify(was, state, reason)
