# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Topic names and message types of one joint's suite (all relative, so ``__ns`` namespaces a
whole joint).  No ROS import here: the types are given as ROS type strings, so tools that only
read bags (rosbags) can use this table too.

Public contract (docs/nodes.md):

==========================  ===================================  =================================
topic                       type                                 meaning, unit
==========================  ===================================  =================================
torque_reference            std_msgs/msg/Float64                 desired joint torque, N m
stiffness_reference         std_msgs/msg/Float64                 desired joint stiffness, N m/rad
joint_states                sensor_msgs/msg/JointState           position rad, velocity rad/s,
                                                                 effort = measured torque N m
stiffness_estimate          std_msgs/msg/Float64                 eq. (6) from measured P, N m/rad
diagnostics                 diagnostic_msgs/msg/DiagnosticArray  state, saturation, faults
==========================  ===================================  =================================

Between the nodes (this package's design; stamped where the data is a sample, the stamp being
the hardware sample's time):

==========================  ===================================  =================================
muscle_states               sensor_msgs/msg/JointState           names [muscle_a, muscle_b];
                                                                 position = length m, velocity =
                                                                 rate m/s, effort = load cell N
muscle_pressures            sensor_msgs/msg/JointState           names [muscle_a, muscle_b];
                                                                 effort = measured pressure Pa
force_references            sensor_msgs/msg/JointState           names [muscle_a, muscle_b];
                                                                 effort = force reference N
muscle_a/pressure_command   sensor_msgs/msg/FluidPressure        pressure command Pa (stamp = the
muscle_b/pressure_command                                        sample it answers): a request
valve_commands              sensor_msgs/msg/JointState           names [muscle_a, muscle_b];
                                                                 effort = the pressure written
                                                                 to the valves Pa, every period
                                                                 (stamp = the newest sample)
twin/truth                  sensor_msgs/msg/JointState           twin only: names [joint,
                                                                 muscle_a, muscle_b]; docs/nodes.md
twin/stiffness_true         std_msgs/msg/Float64                 twin only: true intrinsic
                                                                 stiffness, N m/rad
clock                       rosgraph_msgs/msg/Clock              lockstep mode only (absolute
                                                                 /clock)
hardware_state              std_msgs/msg/String                  hardware_interface state:
                                                                 disabled, enabled or fault
                                                                 (latched, transient local)
emergency_stop              std_msgs/msg/Bool                    true: enter the safe state and
                                                                 latch (also a Trigger service)
==========================  ===================================  =================================
"""

from __future__ import annotations

#: Node name of each node of one joint's suite, whether started as processes, composed or
#: launched (the force controllers get one per muscle; composed, the hardware interface closes
#: last).
NODE_NAMES = {'hardware_interface': 'hardware_interface',
              'force_controller_a': 'force_controller_a',
              'force_controller_b': 'force_controller_b',
              'allocator': 'allocator'}

JOINT_NAME = 'joint'
MUSCLE_NAMES = ('muscle_a', 'muscle_b')

TORQUE_REFERENCE = 'torque_reference'
STIFFNESS_REFERENCE = 'stiffness_reference'
JOINT_STATES = 'joint_states'
STIFFNESS_ESTIMATE = 'stiffness_estimate'
DIAGNOSTICS = 'diagnostics'
MUSCLE_STATES = 'muscle_states'
MUSCLE_PRESSURES = 'muscle_pressures'
FORCE_REFERENCES = 'force_references'
VALVE_COMMANDS = 'valve_commands'
TWIN_TRUTH = 'twin/truth'
TWIN_STIFFNESS_TRUE = 'twin/stiffness_true'
HARDWARE_STATE = 'hardware_state'
EMERGENCY_STOP = 'emergency_stop'


def pressure_command(muscle: str) -> str:
    """Topic of one muscle's pressure command (``muscle`` is 'a' or 'b')."""
    if muscle not in ('a', 'b'):
        raise ValueError(f'muscle = {muscle!r}: must be one of a, b')
    return f'muscle_{muscle}/pressure_command'


#: Every topic of one suite with its ROS type string (what `record` subscribes to).
TYPES = {
    TORQUE_REFERENCE: 'std_msgs/msg/Float64',
    STIFFNESS_REFERENCE: 'std_msgs/msg/Float64',
    JOINT_STATES: 'sensor_msgs/msg/JointState',
    STIFFNESS_ESTIMATE: 'std_msgs/msg/Float64',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    MUSCLE_STATES: 'sensor_msgs/msg/JointState',
    MUSCLE_PRESSURES: 'sensor_msgs/msg/JointState',
    FORCE_REFERENCES: 'sensor_msgs/msg/JointState',
    pressure_command('a'): 'sensor_msgs/msg/FluidPressure',
    pressure_command('b'): 'sensor_msgs/msg/FluidPressure',
    VALVE_COMMANDS: 'sensor_msgs/msg/JointState',
    TWIN_TRUTH: 'sensor_msgs/msg/JointState',
    TWIN_STIFFNESS_TRUE: 'std_msgs/msg/Float64',
    HARDWARE_STATE: 'std_msgs/msg/String',
    EMERGENCY_STOP: 'std_msgs/msg/Bool',
}

#: The topics of a robot interface (``pam_actuator.nodes.robot_interface``, in the robot's
#: namespace) with their ROS type strings.
JOINT_COMMANDS = 'joint_commands'
ROBOT_TYPES = {
    JOINT_COMMANDS: 'std_msgs/msg/Float64MultiArray',
    JOINT_STATES: 'sensor_msgs/msg/JointState',
    HARDWARE_STATE: 'std_msgs/msg/String',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    EMERGENCY_STOP: 'std_msgs/msg/Bool',
}
