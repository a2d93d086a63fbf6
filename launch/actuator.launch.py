# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""One joint's suite for ``ros2 launch pam_actuator actuator.launch.py`` (a ROS 2 install).

The same four processes as ``pam-actuator bringup``: ``hardware_interface``, the force
controllers of muscle a and b (``force_controller_a``, ``force_controller_b``) and
``allocator``, all in one namespace and reading the same parameter files.  The suite starts
disabled.  ``hardware_interface`` is a lifecycle node that configures itself at start
(``autostart``), and with the twin driver activates too; real I/O stays inactive until
``ros2 lifecycle set /NS/hardware_interface activate``.  Then enable it with
``ros2 service call /NS/enable std_srvs/srv/SetBool "{data: true}"`` (or ``auto_enable:=true``
with the twin driver), and publish setpoints.

Launch arguments: ``namespace`` (default: none), ``params_file`` (model, gains, twin; default
the installed config/pam_actuator.yaml), ``nodes_params_file`` (the nodes' own settings and the
500 Hz rate; default config/nodes.yaml), ``controller`` (passivity, pid, pid_ff, leadlag),
``lockstep`` (true: the twin steps once per answered sample, on /clock) and ``auto_enable``.

Two joints: ``ros2 launch pam_actuator actuator.launch.py namespace:=hip`` and, beside it,
``... namespace:=knee``.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

PACKAGE = 'pam_actuator'


def generate_launch_description() -> LaunchDescription:
    """The four nodes of one joint and their launch arguments."""
    share = FindPackageShare(PACKAGE)
    namespace = LaunchConfiguration('namespace')
    params_file = LaunchConfiguration('params_file')
    nodes_params_file = LaunchConfiguration('nodes_params_file')
    controller = LaunchConfiguration('controller')
    lockstep = LaunchConfiguration('lockstep')
    auto_enable = LaunchConfiguration('auto_enable')
    arguments = [
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the joint, e.g. knee'),
        DeclareLaunchArgument('params_file',
                              default_value=PathJoinSubstitution(
                                  [share, 'config', 'pam_actuator.yaml']),
                              description='model, gains, limits and twin parameters'),
        DeclareLaunchArgument('nodes_params_file',
                              default_value=PathJoinSubstitution([share, 'config', 'nodes.yaml']),
                              description='the nodes\' own parameters and the control rate'),
        DeclareLaunchArgument('controller', default_value='passivity',
                              choices=['passivity', 'pid', 'pid_ff', 'leadlag'],
                              description='force controller of both muscles'),
        DeclareLaunchArgument('lockstep', default_value='false', choices=['true', 'false'],
                              description='twin only: one step per answered sample, on /clock'),
        DeclareLaunchArgument('auto_enable', default_value='false', choices=['true', 'false'],
                              description='twin only: enable once both controllers answer'),
    ]
    files = [params_file, nodes_params_file]
    common = {'package': PACKAGE, 'namespace': namespace, 'output': 'screen',
              'emulate_tty': True}
    nodes = [
        Node(executable='hardware_interface', name='hardware_interface',
             parameters=files + [{'lockstep': lockstep, 'auto_enable': auto_enable}],
             **common),
        Node(executable='allocator', name='allocator',
             parameters=files + [{'use_sim_time': lockstep}], **common),
    ]
    for muscle in ('a', 'b'):
        nodes.append(Node(
            executable='force_controller', name=f'force_controller_{muscle}',
            parameters=files + [{'muscle': muscle, 'controller.type': controller,
                                 'use_sim_time': lockstep}],
            **common))
    return LaunchDescription(arguments + nodes)
