# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""The robot interface in-process, against stand-in joints on a private graph: commands fanned
out whole or not at all, every joint's state in one named message, the emergency stop on every
joint, enable all-or-none, a joint's fault stopping the others, and a forged state refused.

The stand-in joints are plain nodes named ``hardware_interface`` in each joint's namespace,
with the joint's services and topics; the process test (``test_robot_process.py``) runs the
interface against real suites."""

from __future__ import annotations

import math
import os

import pytest

pytest.importorskip('rclpy')

from helpers import spin_until  # noqa: E402

pytestmark = pytest.mark.ros


class StandIn:
    """One joint's hardware interface as the robot interface sees it."""

    def __init__(self, ros_context, namespace: str, accept: bool = True) -> None:
        import rclpy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool, Float64, String
        from std_srvs.srv import SetBool, Trigger

        from pam_actuator.nodes.common import qos_latched, qos_sample, qos_setpoint_input

        self.node = rclpy.create_node('hardware_interface', namespace=namespace,
                                      context=ros_context)
        self.accept = accept
        self.calls: list[str] = []
        self.torque: list[float] = []
        self.stiffness: list[float] = []
        self.estops = 0
        self.state = self.node.create_publisher(String, 'hardware_state', qos_latched())
        self.samples = self.node.create_publisher(JointState, 'joint_states', qos_sample())
        self.node.create_subscription(Float64, 'torque_reference',
                                      lambda m: self.torque.append(m.data), qos_setpoint_input())
        self.node.create_subscription(Float64, 'stiffness_reference',
                                      lambda m: self.stiffness.append(m.data),
                                      qos_setpoint_input())
        self.node.create_subscription(Bool, 'emergency_stop', self._on_estop, 10)
        self.node.create_service(SetBool, 'enable', self._enable)
        self.node.create_service(Trigger, 'emergency_stop', self._trigger('emergency_stop'))
        self.node.create_service(Trigger, 'reset', self._trigger('reset'))
        self._String, self._JointState = String, JointState

    def _on_estop(self, msg) -> None:
        self.estops += int(msg.data)

    def _enable(self, request, response):
        self.calls.append(f'enable {request.data}')
        response.success = self.accept or not request.data
        response.message = 'ok' if response.success else 'controllers not answering'
        return response

    def _trigger(self, name):
        def callback(request, response):
            self.calls.append(name)
            response.success, response.message = True, name
            return response
        return callback

    def publish_state(self, state: str) -> None:
        self.state.publish(self._String(data=state))

    def publish_sample(self, angle: float, velocity: float, torque: float, t_ns: int) -> None:
        msg = self._JointState(name=['joint'], position=[angle], velocity=[velocity],
                               effort=[torque])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
        self.samples.publish(msg)


@pytest.fixture
def robot(ros_context, tmp_path):
    """(interface, {name: stand-in}, client node, executor) of a robot of three joints."""
    from rclpy.executors import SingleThreadedExecutor
    import rclpy

    from pam_actuator.core.robot import load_robot
    from pam_actuator.nodes.robot_interface import RobotInterface

    tag = f'r{os.getpid()}'
    path = tmp_path / 'robot.yaml'
    path.write_text(f'robot: {{name: {tag}, state_rate_hz: 200}}\n'
                    f'joints: [{{name: hip, namespace: /{tag}_hip}}, '
                    f'{{name: knee, namespace: /{tag}_knee}}, '
                    f'{{name: ankle, namespace: /{tag}_ankle}}]\n')
    rb = load_robot(path)
    joints = {j.name: StandIn(ros_context, j.namespace, accept=j.name != 'knee')
              for j in rb.joints}
    interface = RobotInterface(rb, namespace=rb.namespace, context=ros_context)
    user = rclpy.create_node('user', namespace=rb.namespace, context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    for n in [interface, user] + [j.node for j in joints.values()]:
        executor.add_node(n)
    yield interface, joints, user, executor
    executor.shutdown()
    for n in [interface, user] + [j.node for j in joints.values()]:
        n.destroy_node()


def _call(user, executor, srv_type, name, request):
    client = user.create_client(srv_type, name)
    spin_until(executor, client.service_is_ready, what=name)
    future = client.call_async(request)
    spin_until(executor, future.done, what=f'the answer of {name}')
    return future.result()


def test_a_command_reaches_every_joint_in_file_order(robot):
    from std_msgs.msg import Float64MultiArray

    from pam_actuator.nodes.common import qos_sample

    interface, joints, user, executor = robot
    pub = user.create_publisher(Float64MultiArray, 'joint_commands', qos_sample())
    spin_until(executor, lambda: pub.get_subscription_count() == 1, what='the match')
    spin_until(executor, lambda: all(
        interface.joints[k].torque.get_subscription_count() == 1 for k in range(3)),
        what='the joints\' setpoint subscriptions')
    pub.publish(Float64MultiArray(data=[1.0, 10.0, 2.0, 20.0, 3.0, 30.0]))
    spin_until(executor, lambda: all(j.torque and j.stiffness for j in joints.values()),
               what='the setpoints')
    assert [joints[n].torque[-1] for n in ('hip', 'knee', 'ankle')] == [1.0, 2.0, 3.0]
    assert [joints[n].stiffness[-1] for n in ('hip', 'knee', 'ankle')] == [10.0, 20.0, 30.0]
    assert interface.commands == 1 and interface.refused_commands == 0


@pytest.mark.parametrize('data, dims, why', [
    ([1.0, 10.0, 2.0, 20.0], None, '4 values; the robot takes 6'),
    ([1.0, 10.0, math.nan, 20.0, 3.0, 30.0], None, 'not finite'),
    ([1.0, 10.0, 2.0, math.inf, 3.0, 30.0], None, 'not finite'),
    ([1.0] * 6, [('interface', 2), ('joint', 3)], 'layout'),
])
def test_a_bad_command_is_refused_whole_and_counted(robot, data, dims, why):
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    from pam_actuator.nodes.common import qos_sample

    interface, joints, user, executor = robot
    pub = user.create_publisher(Float64MultiArray, 'joint_commands', qos_sample())
    spin_until(executor, lambda: pub.get_subscription_count() == 1, what='the match')
    msg = Float64MultiArray(data=data)
    if dims:
        msg.layout.dim = [MultiArrayDimension(label=label, size=size) for label, size in dims]
    pub.publish(msg)
    spin_until(executor, lambda: interface.refused_commands == 1, what='the refusal')
    for _ in range(20):
        executor.spin_once(timeout_sec=0.005)
    assert all(not j.torque and not j.stiffness for j in joints.values())
    assert interface.commands == 0


def test_every_joint_state_in_one_named_message_stamped_with_the_oldest(robot):
    from sensor_msgs.msg import JointState

    from pam_actuator.nodes.common import qos_sample

    interface, joints, user, executor = robot
    got: list = []
    user.create_subscription(JointState, 'joint_states', got.append, qos_sample())
    spin_until(executor, lambda: all(j.sample_sub is not None for j in interface.joints),
               what='the interface to listen once the robot state has a subscriber')
    spin_until(executor, lambda: all(j.samples.get_subscription_count() == 1
                                     for j in joints.values()), what='the match')
    for k, name in enumerate(('hip', 'knee', 'ankle')):
        joints[name].publish_sample(0.1 * k, -0.5 * k, 5.0 + k, 1_000_000_000 + k * 1000)
    spin_until(executor, lambda: got and list(got[-1].effort) == [5.0, 6.0, 7.0],
               what='the robot state')
    msg = got[-1]
    assert list(msg.name) == ['hip', 'knee', 'ankle']
    assert list(msg.position) == pytest.approx([0.0, 0.1, 0.2])
    assert list(msg.velocity) == pytest.approx([0.0, -0.5, -1.0])
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 0)


def test_the_emergency_stop_reaches_every_joint_topic_and_service(robot):
    from std_msgs.msg import Bool
    from std_srvs.srv import Trigger

    interface, joints, user, executor = robot
    spin_until(executor, lambda: all(j.estop.get_subscription_count() == 1
                                     for j in interface.joints), what='the match')
    answer = _call(user, executor, Trigger, 'emergency_stop', Trigger.Request())
    assert answer.success, answer.message
    spin_until(executor, lambda: all(j.estops == 1 for j in joints.values()), what='the stops')
    assert all(j.calls == ['emergency_stop'] for j in joints.values())
    # the topic too, from anyone
    pub = user.create_publisher(Bool, 'emergency_stop', 10)
    spin_until(executor, lambda: pub.get_subscription_count() == 1, what='the match')
    pub.publish(Bool(data=False))
    pub.publish(Bool(data=True))
    spin_until(executor, lambda: all(j.estops == 2 for j in joints.values()), what='the stops')
    assert 'emergency_stop topic' in interface.last_stop


def test_enable_is_all_or_none_and_says_which_joint_refused(robot):
    from std_srvs.srv import SetBool

    interface, joints, user, executor = robot
    answer = _call(user, executor, SetBool, 'enable', SetBool.Request(data=True))
    assert not answer.success
    assert answer.message == 'enable refused by knee: controllers not answering'
    # the joints that had accepted are disabled again
    assert joints['hip'].calls == ['enable True', 'enable False']
    assert joints['ankle'].calls == ['enable True', 'enable False']
    assert joints['knee'].calls == ['enable True']
    joints['knee'].accept = True
    answer = _call(user, executor, SetBool, 'enable', SetBool.Request(data=True))
    assert answer.success, answer.message
    assert all(j.calls[-1] == 'enable True' for j in joints.values())


def test_reset_reaches_every_joint(robot):
    from std_srvs.srv import Trigger

    interface, joints, user, executor = robot
    answer = _call(user, executor, Trigger, 'reset', Trigger.Request())
    assert answer.success and all(j.calls == ['reset'] for j in joints.values())


def test_one_joints_fault_stops_the_others_and_the_robot_state_says_fault(robot):
    from std_msgs.msg import String

    from pam_actuator.nodes.common import qos_latched

    interface, joints, user, executor = robot
    states: list[str] = []
    user.create_subscription(String, 'hardware_state', lambda m: states.append(m.data),
                             qos_latched(10))
    spin_until(executor, lambda: all(j.estop.get_subscription_count() == 1
                                     for j in interface.joints), what='the match')
    for j in joints.values():
        j.publish_state('enabled')
    spin_until(executor, lambda: interface.state == 'enabled', what='enabled')
    joints['knee'].publish_state('fault')
    spin_until(executor, lambda: joints['hip'].estops == 1 and joints['ankle'].estops == 1,
               what='the others stopped')
    assert joints['knee'].estops == 0
    spin_until(executor, lambda: states and states[-1] == 'fault', what='the robot state')
    assert 'joint knee went to fault' in interface.last_stop


def test_a_forged_fault_from_another_node_stops_nothing(robot, ros_context):
    import rclpy
    from std_msgs.msg import String

    from pam_actuator.nodes.common import qos_latched

    interface, joints, user, executor = robot
    ns = interface.joints[1].entry.namespace
    forger = rclpy.create_node('forger', namespace=ns, context=ros_context)
    executor.add_node(forger)
    try:
        for j in joints.values():
            j.publish_state('enabled')
        spin_until(executor, lambda: interface.state == 'enabled', what='enabled')
        pub = forger.create_publisher(String, 'hardware_state', qos_latched())
        spin_until(executor, lambda: pub.get_subscription_count() >= 1, what='the match')
        pub.publish(String(data='fault'))
        spin_until(executor, lambda: interface.joints[1].verified.refused >= 1,
                   what='the refusal')
        for _ in range(20):
            executor.spin_once(timeout_sec=0.005)
        assert all(j.estops == 0 for j in joints.values())
        assert interface.state == 'enabled'
    finally:
        executor.remove_node(forger)
        forger.destroy_node()
