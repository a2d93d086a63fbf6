# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""An open-loop pressure profile played through the hardware interface (``pam-actuator excite``).

The profile (``time_s, pressure_a_pa, pressure_b_pa``: what ``pam-actuator identify
--write-profile`` writes, or any CSV with those columns) is checked whole before anything
moves: every cell a finite number, times strictly increasing, pressures gauge Pa within
``[0, limits.pressure_max_pa]`` (values that look like bar or kPa are refused, as in the
identification's data).  :func:`load_profile_csv` and :class:`Profile` need no ROS.

:class:`Exciter` stands in for the two force controllers: it answers each hardware sample
with the profile's pressures at that sample's time, on ``muscle_a/pressure_command`` and
``muscle_b/pressure_command`` (FluidPressure, Pa), stamped with the sample's stamp.  Matching
is the force controllers' (``nodes.force_controller``): a stamp is answered once its
``muscle_states`` and ``muscle_pressures`` are both in, each stamp at most once and in order,
parts of older stamps dropped.  Profile time 0 is the first sample answered while
``hardware_state`` is ``enabled``; until then (and after the end) the answer is the profile's
first (last) row, so that the hardware interface sees fresh answers and may be enabled.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import topics
from ..errors import UsageError
from ..nodes.common import StampMatcher, stamp_ns

__all__ = ['Profile', 'load_profile_csv', 'check_profile', 'Exciter', 'EXCITER_NODE_NAME',
           'PROFILE_COLUMNS', 'recorded_samples']

#: Node name of the exciter (in the suite's namespace).
EXCITER_NODE_NAME = 'pam_excite'
#: The columns a profile CSV must have (SI: s, gauge Pa).
PROFILE_COLUMNS = ('time_s', 'pressure_a_pa', 'pressure_b_pa')
#: A pressure column whose peak is at most this looks like bar (1 bar = 1e5 Pa).
_BAR_PEAK = 20.0
#: ... and at most this like kPa.
_KPA_PEAK = 2000.0
_KEEP = 32          # stamps kept while their parts arrive (as the force controllers)


@dataclass(frozen=True)
class Profile:
    """Pressure commands over time, checked (see :func:`check_profile`).

    Attributes
    ----------
    time_s : ndarray
        Strictly increasing, from 0, s.
    pressure_a_pa, pressure_b_pa : ndarray
        Gauge pressure commands within ``[0, pressure_max_pa]``, Pa.
    source : str
        Where it came from (file name or design), for messages.
    """

    time_s: np.ndarray
    pressure_a_pa: np.ndarray
    pressure_b_pa: np.ndarray
    source: str

    @property
    def duration_s(self) -> float:
        """Time of the last row, s."""
        return float(self.time_s[-1])

    def at(self, t_s: float) -> tuple[float, float]:
        """Pressures at ``t_s`` (linear between rows, the first/last row outside), Pa."""
        return (float(np.interp(t_s, self.time_s, self.pressure_a_pa)),
                float(np.interp(t_s, self.time_s, self.pressure_b_pa)))


def check_profile(time_s, pressure_a_pa, pressure_b_pa, pressure_max_pa: float,
                  source: str) -> Profile:
    """Check a profile and shift its time to start at 0.

    Parameters
    ----------
    time_s, pressure_a_pa, pressure_b_pa : array_like
        Columns of equal length (at least 2 rows), s and gauge Pa.
    pressure_max_pa : float > 0
        ``limits.pressure_max_pa``, Pa.
    source : str
        Named in the messages.

    Raises
    ------
    UsageError
        Non-finite cells (the first is named), times not strictly increasing, a pressure
        below 0 or above ``pressure_max_pa`` (the first is named with its time), a column
        that looks like bar or kPa.
    """
    t = np.asarray(time_s, dtype=float)
    columns = {'pressure_a_pa': np.asarray(pressure_a_pa, dtype=float),
               'pressure_b_pa': np.asarray(pressure_b_pa, dtype=float)}
    if t.size < 2:
        raise UsageError(f'{source}: {t.size} rows: a profile needs at least 2')
    for name, values in (('time_s', t), *columns.items()):
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            more = f' (and {bad.size - 1} more rows)' if bad.size > 1 else ''
            raise UsageError(f'{source}: {name} = {float(values[bad[0]])!r} in row '
                             f'{bad[0] + 1}{more}: every value must be a finite number')
    steps = np.diff(t)
    if np.any(steps <= 0.0):
        k = int(np.flatnonzero(steps <= 0.0)[0])
        raise UsageError(f'{source}: time_s goes from {t[k]:g} to {t[k + 1]:g} s at row '
                         f'{k + 2}: times must increase strictly')
    for name, p in columns.items():
        peak = float(np.max(np.abs(p)))
        if 0.0 < peak <= _BAR_PEAK:
            raise UsageError(f'{source}: {name} peaks at {peak:g}: looks like bar; give gauge '
                             f'Pa (1 bar = 1e5 Pa) within [0, {pressure_max_pa:g}] Pa')
        if _BAR_PEAK < peak <= _KPA_PEAK:
            raise UsageError(f'{source}: {name} peaks at {peak:g}: looks like kPa; give gauge '
                             f'Pa (1 kPa = 1e3 Pa) within [0, {pressure_max_pa:g}] Pa')
        out = np.flatnonzero((p < 0.0) | (p > pressure_max_pa))
        if out.size:
            k = int(out[0])
            raise UsageError(f'{source}: {name} = {p[k]:g} Pa at time_s {t[k]:g} (row {k + 1}, '
                             f'{out.size} rows out of range): must be within [0, '
                             f'{pressure_max_pa:g}] Pa (limits.pressure_max_pa)')
    return Profile(t - t[0], columns['pressure_a_pa'], columns['pressure_b_pa'], source)


def load_profile_csv(path: str | Path, pressure_max_pa: float) -> Profile:
    """Read and check a profile CSV (``#`` comment lines, a header row with
    :data:`PROFILE_COLUMNS` in any order, one row per time).

    Raises
    ------
    UsageError
        Unreadable file, missing columns, a cell that is not a number, or what
        :func:`check_profile` refuses.
    """
    path = Path(path)
    try:
        with open(path, newline='') as f:
            lines = [line for line in f if line.strip() and not line.lstrip().startswith('#')]
        rows = list(csv.reader(lines))
    except (OSError, UnicodeDecodeError) as e:
        raise UsageError(f'--profile {path}: cannot read ({e})') from e
    if not rows:
        raise UsageError(f'--profile {path}: empty; expected a header row with '
                         + ', '.join(PROFILE_COLUMNS))
    header = [h.strip() for h in rows[0]]
    missing = [c for c in PROFILE_COLUMNS if c not in header]
    if missing:
        raise UsageError(f'--profile {path}: no column {", ".join(missing)} in the header '
                         f'{header!r}: a pressure profile has columns '
                         + ', '.join(PROFILE_COLUMNS) + ' (s, gauge Pa)')
    index = [header.index(c) for c in PROFILE_COLUMNS]
    data = np.empty((len(rows) - 1, len(PROFILE_COLUMNS)))
    for i, row in enumerate(rows[1:]):
        for j, k in enumerate(index):
            cell = row[k].strip() if k < len(row) else ''
            try:
                data[i, j] = float(cell)
            except ValueError:
                raise UsageError(f'--profile {path}: {PROFILE_COLUMNS[j]} = {cell!r} in row '
                                 f'{i + 1}: must be a number') from None
    return check_profile(data[:, 0], data[:, 1], data[:, 2], pressure_max_pa, str(path))


def recorded_samples(bag: str | Path, start_ns: int, end_ns: int) -> int:
    """How many ``muscle_states`` samples with stamps in ``[start_ns, end_ns]`` a bag holds
    (to see whether the recorder kept up with the loop).  Needs ``rosbags``, not ROS."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    stamps = set()
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic.endswith('/' + topics.MUSCLE_STATES)]
        for conn, _, raw in reader.messages(connections=conns):
            stamp = reader.deserialize(raw, conn.msgtype).header.stamp
            ns = stamp.sec * 1_000_000_000 + stamp.nanosec
            if start_ns <= ns <= end_ns:
                stamps.add(ns)
    return len(stamps)


class _Range:
    """Running min and max of one measured signal."""

    __slots__ = ('low', 'high')

    def __init__(self) -> None:
        self.low, self.high = math.inf, -math.inf

    def add(self, value: float) -> None:
        if value < self.low:
            self.low = value
        if value > self.high:
            self.high = value

    def text(self, scale: float = 1.0, digits: int = 3) -> str:
        if self.low > self.high:
            return '-'
        return f'{self.low * scale:.{digits}g} to {self.high * scale:.{digits}g}'


class Exciter:
    """The stand-in for the two force controllers (see the module docs).

    Parameters
    ----------
    node : rclpy.node.Node
        The node (in the suite's namespace) that gets the publishers and subscriptions; the
        caller spins it.
    profile : Profile
        What to play.
    pressure_max_pa : float > 0
        The hardware interface's ``limits.pressure_max_pa``: every command is clipped to
        ``[0, pressure_max_pa]``; a non-finite one is never sent.
    duration_s : float > 0, optional
        Play this long (default: the whole profile), s.
    """

    def __init__(self, node, profile: Profile, pressure_max_pa: float,
                 duration_s: float | None = None) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import FluidPressure, JointState
        from std_msgs.msg import String

        from ..nodes.common import qos_command, qos_latched, qos_sample

        self.node = node
        self.profile = profile
        self.pressure_max_pa = float(pressure_max_pa)
        self.duration_s = profile.duration_s if duration_s is None else float(duration_s)
        self._FluidPressure = FluidPressure
        self.pub = [node.create_publisher(FluidPressure, topics.pressure_command(m),
                                          qos_command()) for m in 'ab']
        node.create_subscription(JointState, topics.MUSCLE_STATES,
                                 lambda msg: self._on_part(msg, 'states'), qos_sample())
        node.create_subscription(JointState, topics.MUSCLE_PRESSURES,
                                 lambda msg: self._on_part(msg, 'pressure'), qos_sample())
        node.create_subscription(JointState, topics.JOINT_STATES, self._on_joint, qos_sample())
        node.create_subscription(String, topics.HARDWARE_STATE, self._on_state, qos_latched())
        node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diagnostics, 10)
        #: Last ``hardware_state`` seen ('unknown' before the first).
        self.hardware_state = 'unknown'
        #: Every state change seen: (state, profile time s or None).
        self.transitions: list[tuple[str, float | None]] = []
        #: The hardware status message of ``diagnostics`` (holds the fault reason).
        self.hardware_message = ''
        self.t0_ns: int | None = None
        #: Stamp of the last sample answered within the profile, ns.
        self.end_ns: int | None = None
        self.last_time_s = 0.0
        self.answered = 0
        self.played = 0
        self.refused = 0
        self.faults = {'muscle_states': 0, 'muscle_pressures': 0, 'callback': 0}
        self.errors: list[str] = []
        self._matcher = StampMatcher(2, _KEEP)
        self.ranges = {key: _Range() for key in ('pressure_a_pa', 'pressure_b_pa', 'force_a_n',
                                                 'force_b_n', 'theta_rad')}

    # -- state ------------------------------------------------------------------------------
    @property
    def started(self) -> bool:
        """True once the first enabled sample was answered (profile time runs)."""
        return self.t0_ns is not None

    @property
    def done(self) -> bool:
        """True once a sample at or past the end of the profile was answered."""
        return self.started and self.last_time_s >= self.duration_s

    def _on_state(self, msg) -> None:
        """hardware_state: disabled, enabled or fault."""
        try:
            if msg.data != self.hardware_state:
                self.transitions.append((msg.data, self.last_time_s if self.started else None))
            self.hardware_state = msg.data
        except Exception as e:
            self._callback_fault('hardware_state', e)

    def _on_diagnostics(self, msg) -> None:
        """Keep the hardware interface's status message (its fault reason)."""
        try:
            for s in msg.status:
                if s.name.endswith(': hardware'):
                    self.hardware_message = s.message
        except Exception as e:
            self._callback_fault('diagnostics', e)

    def _on_joint(self, msg) -> None:
        """joint_states: the angle range the excitation reached (while enabled)."""
        try:
            if self.started and not self.done and msg.position:
                theta = float(msg.position[0])
                if math.isfinite(theta):
                    self.ranges['theta_rad'].add(theta)
        except Exception as e:
            self._callback_fault('joint_states', e)

    def _callback_fault(self, where: str, e: Exception) -> None:
        self.faults['callback'] += 1
        if len(self.errors) < 10:
            self.errors.append(f'{where}: {type(e).__name__}: {e}')

    # -- matching and answering -------------------------------------------------------------
    def _on_part(self, msg, part: str) -> None:
        """One part of a sample; answer the stamp once both parts are in."""
        try:
            ns = stamp_ns(msg.header.stamp)
            if self._matcher.is_old(ns):
                return
            # effort: the load cells (N) or the pressures (Pa) of [muscle_a, muscle_b]
            if len(msg.effort) < 2:
                self.faults['muscle_states' if part == 'states' else 'muscle_pressures'] += 1
                return
            entry = self._matcher.add(ns, part, (float(msg.effort[0]), float(msg.effort[1])))
            if entry is not None:
                self._answer(ns, entry)
        except Exception as e:
            self._callback_fault(part, e)

    def _answer(self, ns: int, entry: dict) -> None:
        if self.t0_ns is None and self.hardware_state == 'enabled':
            self.t0_ns = ns
        t_s = 0.0 if self.t0_ns is None else (ns - self.t0_ns) * 1e-9
        if self.started:
            self.last_time_s = t_s
            if t_s <= self.duration_s:
                self.played += 1
                self.end_ns = ns
                for key, value in zip(('pressure_a_pa', 'pressure_b_pa', 'force_a_n',
                                       'force_b_n'), entry['pressure'] + entry['states']):
                    if math.isfinite(value):
                        self.ranges[key].add(value)
        pressures = self.profile.at(min(t_s, self.duration_s))
        if not all(math.isfinite(p) for p in pressures):
            self.refused += 1                  # never sent: the hardware's watchdog acts
            return
        sec, nanosec = divmod(ns, 1_000_000_000)
        for pub, pressure in zip(self.pub, pressures):
            msg = self._FluidPressure()
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
            msg.fluid_pressure = min(max(pressure, 0.0), self.pressure_max_pa)
            msg.variance = 0.0
            pub.publish(msg)
        self.answered += 1

    def summary(self) -> str:
        """What the sensors saw while the profile played (ranges, in human units)."""
        r = self.ranges
        return (f'{self.played} samples over {min(self.last_time_s, self.duration_s):.4g} s; '
                f'measured pressure a {r["pressure_a_pa"].text(1e-5)} bar, b '
                f'{r["pressure_b_pa"].text(1e-5)} bar; force a {r["force_a_n"].text()} N, b '
                f'{r["force_b_n"].text()} N; angle {r["theta_rad"].text()} rad')
