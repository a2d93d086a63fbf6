# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""What ``launch/actuator.launch.py`` starts, without ``launch``: its arguments and nodes.

The launch file turns :data:`LAUNCH_ARGUMENTS` into ``DeclareLaunchArgument`` actions and
:func:`suite_nodes` into ``launch_ros`` ``Node`` actions.  The values it passes in are launch
substitutions (``LaunchConfiguration``, ``PathJoinSubstitution``), which this module passes
through untouched, so that a test can call it with plain strings where ``launch`` is not
installed (it is not on PyPI).  Defaults and choices come from the parameter specs, the node
names from :data:`pam_actuator.tools.suite.NODE_NAMES` (the names ``bringup`` gives them).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

from ..core.params import CONTROLLER_TYPES, SPEC
from ..nodes.params import NODE_SPEC
from .suite import NODE_NAMES

__all__ = ['PACKAGE', 'LaunchArgument', 'LAUNCH_ARGUMENTS', 'NodeLaunch', 'suite_nodes',
           'CLOCK_REMAP', 'ROBOT_LAUNCH_ARGUMENTS', 'robot_nodes', 'nested']

#: The package whose share folder holds the default parameter files.
PACKAGE = 'pam_actuator'

_BOOLEAN = ('true', 'false')


@dataclass(frozen=True)
class LaunchArgument:
    """One argument of the launch file.

    Its default is ``default``, or, where ``share_path`` is given, that file in the package's
    share folder (``share/pam_actuator/config/...`` in an install).
    """

    name: str
    description: str
    default: str = ''
    share_path: tuple[str, ...] = ()
    choices: tuple[str, ...] = ()


def _flag(name: str) -> str:
    """A node parameter's boolean default as a launch argument spells it."""
    return 'true' if NODE_SPEC[name].default else 'false'


#: The launch file's arguments, in the order ``ros2 launch --show-args`` lists them.
LAUNCH_ARGUMENTS: tuple[LaunchArgument, ...] = (
    LaunchArgument('namespace', 'namespace of the joint, e.g. knee'),
    LaunchArgument('params_file', 'model, gains, limits and twin parameters',
                   share_path=('config', 'pam_actuator.yaml')),
    LaunchArgument('nodes_params_file', "the nodes' own parameters and the control rate",
                   share_path=('config', 'nodes.yaml')),
    LaunchArgument('controller', 'force controller of both muscles',
                   default=SPEC['controller.type'].default, choices=CONTROLLER_TYPES),
    LaunchArgument('lockstep', 'twin only: one step per answered sample, on /clock',
                   default=_flag('lockstep'), choices=_BOOLEAN),
    LaunchArgument('auto_enable', 'twin only: enable once both controllers answer',
                   default=_flag('auto_enable'), choices=_BOOLEAN),
)


@dataclass(frozen=True)
class NodeLaunch:
    """One node of the suite, in the terms of ``launch_ros.actions.Node``.

    ``parameters`` are the parameter files in order, then one mapping of this node's own
    values, which wins over the files.
    """

    executable: str
    name: str
    namespace: Any
    parameters: tuple[Any, ...]
    #: ``(from, to)`` name remappings: ``/clock`` to the joint's own ``clock``.
    remappings: tuple[tuple[str, str], ...] = ()


#: Every node's clock is the joint's own (``<namespace>/clock``, ``/clock`` without a
#: namespace): in lockstep each joint's hardware interface publishes the time of its own twin,
#: so two lockstep joints of one launch each keep theirs (bringup remaps the same way).
CLOCK_REMAP = (('/clock', 'clock'),)


def suite_nodes(namespace: Any, files: Sequence[Any], controller: Any, lockstep: Any,
                auto_enable: Any) -> list[NodeLaunch]:
    """The four nodes of one joint: hardware interface, allocator, force controllers a and b.

    Parameters
    ----------
    namespace : str or launch substitution
        Namespace of the joint ('' for none).
    files : sequence of str or launch substitutions
        Parameter files for every node, later wins (the model file, then the nodes' file).
    controller : str or launch substitution
        ``controller.type`` of both force controllers, one of
        :data:`~pam_actuator.core.params.CONTROLLER_TYPES`.
    lockstep, auto_enable : str or launch substitution
        ``'true'`` or ``'false'``: lockstep mode (the hardware interface's ``lockstep``, the
        other nodes' ``use_sim_time``) and the hardware interface's ``auto_enable``.

    Returns
    -------
    list of NodeLaunch
        In start order.
    """
    files = tuple(files)

    def node(executable: str, name: str, own: dict[str, Any]) -> NodeLaunch:
        return NodeLaunch(executable, NODE_NAMES[name], namespace, files + (own,), CLOCK_REMAP)

    return [
        node('hardware_interface', 'hardware_interface',
             {'lockstep': lockstep, 'auto_enable': auto_enable}),
        node('allocator', 'allocator', {'use_sim_time': lockstep}),
        *(node('force_controller', f'force_controller_{muscle}',
               {'muscle': muscle, 'controller.type': controller, 'use_sim_time': lockstep})
          for muscle in 'ab'),
    ]


#: The robot launch file's arguments (``launch/robot.launch.py``).
ROBOT_LAUNCH_ARGUMENTS: tuple[LaunchArgument, ...] = (
    LaunchArgument('robot_file', 'the robot file (docs/robot.md)',
                   share_path=('robots', 'exo3.yaml')),
    LaunchArgument('lockstep', 'twin only: each joint steps once per answered sample, on its '
                   'own clock', default=_flag('lockstep'), choices=_BOOLEAN),
)


def nested(parameters: dict[str, Any]) -> dict[str, Any]:
    """Dotted parameter names as the nested mapping of a parameter file
    (``{'controller.rate_hz': 250}`` -> ``{'controller': {'rate_hz': 250}}``)."""
    tree: dict[str, Any] = {}
    for name, value in parameters.items():
        node = tree
        *parents, leaf = name.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return tree


def robot_nodes(robot: Any, default_files: Sequence[Any], lockstep: bool = False
                ) -> list[NodeLaunch]:
    """Every joint's nodes and the robot interface of a robot file.

    Parameters
    ----------
    robot : pam_actuator.core.robot.Robot
        The checked robot file.
    default_files : sequence of str
        The parameter files of a joint whose entry names none (the package's defaults).
    lockstep : bool
        Lockstep mode for every joint (each on its own clock).

    Returns
    -------
    list of NodeLaunch
        Per joint in the file's order: the four nodes, or the one composition
        (``composition``) for a composed joint in real time, with the joint's files and then
        its parameters; last the robot interface.  The hardware interfaces configure themselves
        (twin: and activate) and stay disabled: ``enable`` of the robot interface enables the
        robot.
    """
    from ..nodes.robot_interface import NODE_NAME

    flag = 'true' if lockstep else 'false'
    out: list[NodeLaunch] = []
    for joint in robot.joints:
        files = tuple(joint.params) or tuple(default_files)
        own = nested(joint.parameters())
        nodes = suite_nodes(joint.namespace, files, '', flag, 'false')
        if joint.composed and not lockstep:
            # (in lockstep the hardware interface and the others take different clock
            # parameters, which one parameter mapping for the process cannot say: four nodes)
            out.append(NodeLaunch('composition', '', joint.namespace, files + (own,),
                                  CLOCK_REMAP))
            continue
        for n in nodes:
            head, own_values = n.parameters[:-1], dict(n.parameters[-1])
            own_values.pop('controller.type', None)       # the files' and the joint's
            own_values = {k: (v == 'true' if v in _BOOLEAN else v)
                          for k, v in own_values.items()}
            out.append(NodeLaunch(n.executable, n.name, n.namespace,
                                  head + ({**own, **own_values},), n.remappings))
    out.append(NodeLaunch('robot_interface', NODE_NAME, robot.namespace,
                          ({'robot_file': robot.path},)))
    return out
