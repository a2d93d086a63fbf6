# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Every joint of a robot file and its robot interface for ``ros2 launch pam_actuator
robot.launch.py robot_file:=FILE`` (a ROS 2 install; docs/robot.md).

Each joint is the suite of ``actuator.launch.py`` in its own namespace, with the robot file's
parameter files and values (a composed joint is the one-process ``composition``), then the
robot interface in the robot's namespace.  The joints configure themselves and stay disabled:
``ros2 service call /<robot>/enable std_srvs/srv/SetBool "{data: true}"`` enables every joint.

Launch arguments: ``robot_file`` (default the installed robots/exo3.yaml) and ``lockstep``.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from pam_actuator.tools.launch_plan import PACKAGE, ROBOT_LAUNCH_ARGUMENTS, robot_nodes


def _nodes(context):
    from pam_actuator.core.params import SPEC
    from pam_actuator.core.robot import load_robot
    from pam_actuator.nodes.params import NODE_SPEC
    from pam_actuator.tools.suite import default_params_files

    path = LaunchConfiguration('robot_file').perform(context)
    lockstep = LaunchConfiguration('lockstep').perform(context) == 'true'
    robot = load_robot(path, {**SPEC, **NODE_SPEC})
    return [Node(package=PACKAGE, executable=n.executable, name=n.name or None,
                 namespace=n.namespace, parameters=list(n.parameters),
                 remappings=list(n.remappings), output='screen', emulate_tty=True)
            for n in robot_nodes(robot, [str(p) for p in default_params_files()], lockstep)]


def generate_launch_description() -> LaunchDescription:
    """The robot's nodes and the launch arguments."""
    share = FindPackageShare(PACKAGE)
    arguments = [
        DeclareLaunchArgument(
            a.name, description=a.description, choices=list(a.choices) or None,
            default_value=(PathJoinSubstitution([share, *a.share_path]) if a.share_path
                           else a.default))
        for a in ROBOT_LAUNCH_ARGUMENTS]
    return LaunchDescription(arguments + [OpaqueFunction(function=_nodes)])
