# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""The robot file: several joints of one robot, each a whole suite in its own namespace.

A robot file is YAML::

    robot:
      name: exo                  # the robot interface's namespace (/exo); default: robot
      estop_all_on_fault: true   # a joint's fault e-stops every other joint; default: true
      state_rate_hz: 100         # rate of the robot's joint_states, Hz; default: 100
    joints:                      # in the order of the robot's commands and states
      - name: knee               # the joint's name in the robot's messages
        namespace: /knee         # default: /<name>
        params: [knee.yaml]      # parameter files (ROS 2 format), relative to this file;
                                 # default: the package's config/pam_actuator.yaml, nodes.yaml
        set: {controller.kp: 2.0}  # parameter overrides, as --set
        driver: twin             # default: twin
        driver_config: io.yaml   # the driver's file, relative to this file
        rate_hz: 500             # controller.rate_hz; default: the files' rate
        composed: true           # the four nodes in one process; default: false
        setpoint_watchdog_s: 0.1 # remote commander: no setpoint for this long -> safe state
        scenario: fig7           # what bringup --robot plays on this joint (name or file)

Every key is checked when the file is read: an unknown key, a value of the wrong kind or out
of range, a duplicate name or namespace, a missing file, each raises :class:`RobotFileError`
naming the file, the joint and what is allowed.  Parameter values are checked against the
parameter spec where the caller passes it (``spec``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from .params import ParameterError, ParamSpec, read_yaml, suggest

__all__ = ['RobotFileError', 'JointEntry', 'Robot', 'load_robot', 'ROBOT_KEYS', 'JOINT_KEYS',
           'COMMAND_FIELDS']

#: The keys of the ``robot:`` mapping and their defaults.
ROBOT_KEYS: dict[str, Any] = {'name': 'robot', 'estop_all_on_fault': True,
                              'state_rate_hz': 100.0}
#: The keys of one entry of ``joints:``.
JOINT_KEYS = ('name', 'namespace', 'params', 'set', 'driver', 'driver_config', 'rate_hz',
              'composed', 'setpoint_watchdog_s', 'scenario')
#: What the robot's ``joint_commands`` carry per joint, in this order: torque (N m),
#: stiffness (N m/rad).
COMMAND_FIELDS = ('torque_nm', 'stiffness_nm_per_rad')

#: The most joints one robot file may name.
MAX_JOINTS = 64

_NAME_RE = re.compile(r'^[A-Za-z][A-Za-z0-9_]*$')
_NAMESPACE_RE = re.compile(r'^(/[A-Za-z_][A-Za-z0-9_]*)+$')


class RobotFileError(ValueError):
    """A robot file is malformed: names the file, the joint, the key and what is allowed."""


@dataclass(frozen=True)
class JointEntry:
    """One joint of a robot file (paths absolute, values checked)."""

    #: The joint's name in the robot's messages (letters, digits, _; a letter first).
    name: str
    #: The joint suite's ROS namespace, e.g. ``/knee``.
    namespace: str
    #: Parameter files, absolute; empty: the package's defaults.
    params: tuple[str, ...] = ()
    #: Parameter overrides (dotted names), applied over the files as ``--set``.
    overrides: Mapping[str, Any] = field(default_factory=dict)
    #: The hardware interface's driver (``twin``, ``ioboard`` or an entry point's name).
    driver: str = 'twin'
    #: The driver's file, absolute ('' for none).
    driver_config: str = ''
    #: The control rate (Hz); None: the parameter files' ``controller.rate_hz``.
    rate_hz: float | None = None
    #: The four nodes in one process.
    composed: bool = False
    #: No setpoint for this long while enabled is a fault (s); 0: off.
    setpoint_watchdog_s: float = 0.0
    #: The scenario bringup plays on this joint (a built-in name or an absolute path).
    scenario: str | None = None

    def parameters(self) -> dict[str, Any]:
        """Every parameter this entry sets on the joint's nodes: its ``set:``, then the driver,
        its file, the rate and the watchdog where given (these win)."""
        out = dict(self.overrides)
        out['driver'] = self.driver
        if self.driver_config:
            out['driver_config'] = self.driver_config
        if self.rate_hz is not None:
            out['controller.rate_hz'] = self.rate_hz
        if self.setpoint_watchdog_s > 0.0:
            out['setpoint_watchdog_s'] = self.setpoint_watchdog_s
        return out


@dataclass(frozen=True)
class Robot:
    """A checked robot file."""

    #: The robot interface's namespace without the slash, e.g. ``exo``.
    name: str
    joints: tuple[JointEntry, ...]
    estop_all_on_fault: bool = True
    #: Rate of the robot's ``joint_states``, Hz.
    state_rate_hz: float = 100.0
    #: The file it was read from.
    path: str = ''

    @property
    def namespace(self) -> str:
        """The robot interface's namespace, e.g. ``/exo``."""
        return '/' + self.name

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joints' names in the file's order (the order of commands and states)."""
        return tuple(j.name for j in self.joints)

    def joint(self, name: str) -> JointEntry:
        """The joint called ``name``; KeyError names the ones there are."""
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(f'no joint {name!r}; the robot has {", ".join(self.joint_names)}')

    def select(self, names: str | None) -> tuple[JointEntry, ...]:
        """The joints a comma-separated list names (``None`` or ``'all'``: every joint,
        ``'none'``: no joint), in the file's order.

        Raises
        ------
        RobotFileError
            For a name the robot does not have.
        """
        if names is None or names.strip() == 'all':
            return self.joints
        if names.strip() == 'none':
            return ()
        wanted = [n.strip() for n in names.split(',') if n.strip()]
        unknown = [n for n in wanted if n not in self.joint_names]
        if unknown or not wanted:
            raise RobotFileError(f'--joints {names!r}: the robot {self.name} has the joints '
                                 f'{", ".join(self.joint_names)} (or give all, none)')
        return tuple(j for j in self.joints if j.name in wanted)


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _path(base: Path, value: Any, where: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise RobotFileError(f'{where} = {value!r}: must be a file path')
    p = Path(value).expanduser()
    p = p if p.is_absolute() else base / p
    if not p.is_file():
        raise RobotFileError(f'{where} = {value!r}: no such file ({p})')
    return str(p.resolve())


def _overrides(raw: Any, where: str, spec: Mapping[str, ParamSpec] | None) -> dict[str, Any]:
    if raw is None:
        return {}
    if not isinstance(raw, Mapping):
        raise RobotFileError(f'{where} = {raw!r}: must be a mapping of parameter: value')
    out: dict[str, Any] = {}
    for key, value in raw.items():
        if not isinstance(key, str):
            raise RobotFileError(f'{where}: key {key!r} must be a parameter name')
        if spec is not None:
            if key not in spec:
                raise RobotFileError(f'{where}: unknown parameter {key!r}' + suggest(key, spec))
            try:
                value = spec[key].validate(value)
            except ParameterError as e:
                raise RobotFileError(f'{where}: {e}') from None
        out[key] = value
    return out


def _joint(raw: Any, index: int, base: Path, where: str,
           spec: Mapping[str, ParamSpec] | None) -> JointEntry:
    here = f'{where}: joints[{index}]'
    if not isinstance(raw, Mapping):
        raise RobotFileError(f'{here} = {raw!r}: must be a mapping with the keys '
                             f'{", ".join(JOINT_KEYS)}')
    unknown = sorted(set(map(str, raw)) - set(JOINT_KEYS))
    if unknown:
        raise RobotFileError(f'{here}: unknown key(s) {unknown}; allowed: {", ".join(JOINT_KEYS)}')
    name = raw.get('name')
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise RobotFileError(f'{here}: name = {name!r}: must be letters, digits and _, '
                             'starting with a letter (e.g. knee)')
    here = f'{where}: joint {name}'
    namespace = raw.get('namespace', '/' + name)
    if isinstance(namespace, str) and not namespace.startswith('/'):
        namespace = '/' + namespace
    if not isinstance(namespace, str) or not _NAMESPACE_RE.match(namespace.rstrip('/') or '/'):
        raise RobotFileError(f'{here}: namespace = {raw.get("namespace")!r}: must be a ROS 2 '
                             'namespace such as /knee or /leg/knee')
    namespace = namespace.rstrip('/')
    params = raw.get('params', [])
    if isinstance(params, str):
        params = [params]
    if not isinstance(params, list):
        raise RobotFileError(f'{here}: params = {params!r}: must be a list of parameter files')
    files = tuple(_path(base, p, f'{here}: params') for p in params)
    overrides = _overrides(raw.get('set'), f'{here}: set', spec)
    driver = raw.get('driver', 'twin')
    if not isinstance(driver, str) or not driver.strip():
        raise RobotFileError(f'{here}: driver = {driver!r}: must be a driver name (twin, '
                             'ioboard, or an installed driver entry point)')
    config = raw.get('driver_config')
    config = _path(base, config, f'{here}: driver_config') if config is not None else ''
    rate = raw.get('rate_hz')
    if rate is not None and not (_finite(rate) and 1.0 <= rate <= 10000.0):
        raise RobotFileError(f'{here}: rate_hz = {rate!r}: must be a number in [1, 10000] (Hz)')
    composed = raw.get('composed', False)
    if not isinstance(composed, bool):
        raise RobotFileError(f'{here}: composed = {composed!r}: must be true or false')
    watchdog = raw.get('setpoint_watchdog_s', 0.0)
    if not (_finite(watchdog) and 0.0 <= watchdog <= 3600.0):
        raise RobotFileError(f'{here}: setpoint_watchdog_s = {watchdog!r}: must be a number in '
                             '[0, 3600] (s; 0: off)')
    scenario = raw.get('scenario')
    if scenario is not None:
        if not isinstance(scenario, str) or not scenario.strip():
            raise RobotFileError(f'{here}: scenario = {scenario!r}: must be a built-in '
                                 'scenario\'s name or a scenario file')
        if scenario.endswith(('.yaml', '.yml')) or '/' in scenario:
            scenario = _path(base, scenario, f'{here}: scenario')
    return JointEntry(name=name, namespace=namespace, params=files, overrides=overrides,
                      driver=driver.strip(), driver_config=config,
                      rate_hz=float(rate) if rate is not None else None, composed=composed,
                      setpoint_watchdog_s=float(watchdog), scenario=scenario)


def load_robot(path: str | Path, spec: Mapping[str, ParamSpec] | None = None) -> Robot:
    """Read and check a robot file (module docs).

    Parameters
    ----------
    path : str or Path
        The robot file.  Relative paths inside it are relative to its folder.
    spec : mapping of str to ParamSpec, optional
        The parameters a joint's ``set:`` may name (the core's and the nodes' own); None: the
        names and values are not checked here.

    Raises
    ------
    RobotFileError
        Names the file, the joint, the key and what is allowed.
    """
    path = Path(path)
    raw = read_yaml(path, 'robot file', RobotFileError)
    where = str(path)
    if not isinstance(raw, Mapping) or 'joints' not in raw:
        raise RobotFileError(f'{where}: a robot file must be a mapping with the keys robot '
                             '(optional) and joints (a list)')
    unknown = sorted(set(map(str, raw)) - {'robot', 'joints'})
    if unknown:
        raise RobotFileError(f'{where}: unknown key(s) {unknown}; allowed: robot, joints')
    head = raw.get('robot') or {}
    if not isinstance(head, Mapping):
        raise RobotFileError(f'{where}: robot = {head!r}: must be a mapping with the keys '
                             f'{", ".join(ROBOT_KEYS)}')
    unknown = sorted(set(map(str, head)) - set(ROBOT_KEYS))
    if unknown:
        raise RobotFileError(f'{where}: robot: unknown key(s) {unknown}; allowed: '
                             f'{", ".join(ROBOT_KEYS)}')
    name = head.get('name', ROBOT_KEYS['name'])
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise RobotFileError(f'{where}: robot: name = {name!r}: must be letters, digits and _, '
                             'starting with a letter (the robot interface\'s namespace)')
    estop_all = head.get('estop_all_on_fault', ROBOT_KEYS['estop_all_on_fault'])
    if not isinstance(estop_all, bool):
        raise RobotFileError(f'{where}: robot: estop_all_on_fault = {estop_all!r}: must be true '
                             'or false')
    rate = head.get('state_rate_hz', ROBOT_KEYS['state_rate_hz'])
    if not (_finite(rate) and 0.1 <= rate <= 10000.0):
        raise RobotFileError(f'{where}: robot: state_rate_hz = {rate!r}: must be a number in '
                             '[0.1, 10000] (Hz)')
    joints_raw = raw['joints']
    if not isinstance(joints_raw, list) or not 1 <= len(joints_raw) <= MAX_JOINTS:
        raise RobotFileError(f'{where}: joints = {joints_raw!r}: must be a list of 1 to '
                             f'{MAX_JOINTS} joints')
    base = path.resolve().parent
    joints = tuple(_joint(j, i, base, where, spec) for i, j in enumerate(joints_raw))
    for key in ('name', 'namespace'):
        seen: set[str] = set()
        for j in joints:
            value = getattr(j, key)
            if value in seen:
                raise RobotFileError(f'{where}: two joints have the {key} {value!r}: each joint '
                                     f'needs its own')
            seen.add(value)
    if '/' + name in {j.namespace for j in joints}:
        raise RobotFileError(f'{where}: robot: name = {name!r}: a joint has the namespace '
                             f'/{name}; the robot interface needs one of its own')
    return Robot(name=name, joints=joints, estop_all_on_fault=estop_all,
                 state_rate_hz=float(rate), path=str(path.resolve()))
