# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""``robot_interface``: one robot of several joints for a whole-body controller.

It reads the robot file (``robot_file``; :mod:`pam_actuator.core.robot`) and runs in the
robot's namespace (``/<robot.name>``, e.g. ``/exo``).  Every joint stays a whole suite of its
own (its own namespace, lifecycle, supervisor and topics); this node only fans out and
gathers:

==========================  =====================================  ============================
name                        type                                   meaning
==========================  =====================================  ============================
joint_commands (sub)        std_msgs/msg/Float64MultiArray         ``[tau_1, K_1, tau_2, K_2,
                                                                   ...]`` in the robot file's
                                                                   joint order, N m and N m/rad
                                                                   -> each joint's setpoints
joint_states (pub)          sensor_msgs/msg/JointState             every joint, named as in the
                                                                   robot file: position rad,
                                                                   velocity rad/s, effort =
                                                                   measured torque N m
hardware_state (pub)        std_msgs/msg/String                    enabled, disabled, fault or
                                                                   mixed (latched)
emergency_stop (sub, srv)   std_msgs/msg/Bool, std_srvs/srv/       every joint's emergency
                            Trigger                                stop
enable (srv)                std_srvs/srv/SetBool                   every joint, or none
reset (srv)                 std_srvs/srv/Trigger                   every joint's reset
diagnostics (pub)           diagnostic_msgs/msg/DiagnosticArray    per joint: state, samples,
                                                                   age; refused commands
==========================  =====================================  ============================

``joint_commands`` follows the layout of ros2_control's multi-interface forward command
controller (joint-major, the interfaces of one joint next to each other); the message's
``layout.dim`` may be empty or, if given, must say ``joint`` x N and ``interface`` x 2.  A
command of the wrong length, with a non-finite value or a wrong layout is refused whole (a
throttled warning naming what was wrong, counted on diagnostics): no joint gets part of it.
The allocator of each joint checks the ranges, as for any setpoint.

The emergency stop is sent first on every joint's ``emergency_stop`` topic (one message each,
no round trip) and then confirmed through each joint's service; the service answers once
every joint has.  With ``estop_all_on_fault`` a joint that goes to fault e-stops every other
joint, and the log says which joint did.  ``enable`` true enables every joint or, if one
refuses, disables those that had accepted and says which refused and why.

The joints' ``hardware_state`` is taken only from each joint's own ``hardware_interface``
(:class:`~pam_actuator.nodes.authority.VerifiedState`): a forged ``fault`` cannot stop the
robot, and a forged ``enabled`` hides nothing.
"""

from __future__ import annotations

import math
import time
from typing import Any

from rclpy.node import Node

from .. import topics
from ..core.robot import COMMAND_FIELDS, JointEntry, Robot, load_robot
from ..topics import NODE_NAMES
from .authority import VerifiedState
from .common import (Throttle, all_finite, end_process, qos_diagnostics, qos_latched,
                     qos_sample, report_callback_fault, run_node, stamp_ns, status)
from .params import NodeParameters

__all__ = ['RobotInterface', 'main', 'PARAMETERS', 'NODE_NAME', 'robot_state']

PARAMETERS = ['robot_file', 'diagnostics_rate_hz']
NODE_NAME = 'robot_interface'
#: How long a fan-out service call waits for every joint's answer, s.
CALL_TIMEOUT_S = 5.0
#: A joint's fault this soon after the robot's own emergency stop is taken as its echo, s.
ECHO_S = 1.0


def robot_state(states: list[str | None]) -> str:
    """The robot's one-word state from its joints' ``hardware_state`` (None: not heard yet):
    ``fault`` if any joint is in fault, ``enabled`` or ``disabled`` if all are, else
    ``mixed`` (some joints enabled, or not heard from yet)."""
    if any(s == 'fault' for s in states):
        return 'fault'
    if states and all(s == 'enabled' for s in states):
        return 'enabled'
    if states and all(s == 'disabled' for s in states):
        return 'disabled'
    return 'mixed'


class _Joint:
    """What the robot interface has of one joint: its publishers, clients, newest state."""

    def __init__(self, node: 'RobotInterface', entry: JointEntry) -> None:
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool, Float64, String
        from std_srvs.srv import SetBool, Trigger

        from ..tools.rosutil import setpoint_qos

        ns = entry.namespace
        self.entry = entry
        self.name = entry.name
        self.torque = node.create_publisher(Float64, f'{ns}/{topics.TORQUE_REFERENCE}',
                                            setpoint_qos())
        self.stiffness = node.create_publisher(Float64, f'{ns}/{topics.STIFFNESS_REFERENCE}',
                                               setpoint_qos())
        # volatile, as the hardware interface's subscription: a stop is never replayed later
        self.estop = node.create_publisher(Bool, f'{ns}/{topics.EMERGENCY_STOP}', 10)
        self._node, self._JointState = node, JointState
        #: The joint_states subscription, made only while the robot's joint_states has a
        #: subscriber (500 messages per second per joint cost CPU nobody would use).
        self.sample_sub = None
        self._state_sub = node.create_subscription(
            String, f'{ns}/{topics.HARDWARE_STATE}',
            lambda msg: node.on_joint_state(self, msg), qos_latched(10))
        self.verified = VerifiedState(node, self._state_sub, NODE_NAMES['hardware_interface'],
                                      namespace=ns)
        # the answers come in while a service callback of the node awaits them: another group
        group = node.calls_group
        self.enable = node.create_client(SetBool, f'{ns}/enable', callback_group=group)
        self.stop = node.create_client(Trigger, f'{ns}/emergency_stop', callback_group=group)
        self.reset = node.create_client(Trigger, f'{ns}/reset', callback_group=group)
        #: The newest sample: (stamp ns, position rad, velocity rad/s, torque N m), or None.
        self.sample: tuple[int, float, float, float] | None = None
        self.samples = 0
        self.received_s = math.nan
        self.state: str | None = None

    def listen(self, on: bool) -> None:
        """Subscribe the joint's ``joint_states`` (``on``) or stop (the sample is forgotten).

        The subscription is the sampler node's, which no executor spins: the middleware keeps
        the newest sample and :meth:`take` reads it at the robot state's rate, instead of a
        callback per sample (500 a second per joint took a core for three joints)."""
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        sampler = self._node.sampler
        if on and self.sample_sub is None:
            self.sample_sub = sampler.create_subscription(
                self._JointState, f'{self.entry.namespace}/{topics.JOINT_STATES}',
                lambda msg: None, QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
        elif not on and self.sample_sub is not None:
            sampler.destroy_subscription(self.sample_sub)
            self.sample_sub, self.sample = None, None

    def take(self) -> None:
        """Take the newest sample the middleware holds (if any) as :attr:`sample`."""
        sub = self.sample_sub
        if sub is None:
            return
        newest = None
        while True:
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, False)
            if taken is None:
                break
            newest = taken[0]
        if newest is not None:
            self._on_sample(newest)

    def _on_sample(self, msg) -> None:
        if (len(msg.position) >= 1 and len(msg.velocity) >= 1 and len(msg.effort) >= 1
                and all_finite((msg.position[0], msg.velocity[0], msg.effort[0]))):
            self.sample = (stamp_ns(msg.header.stamp), msg.position[0], msg.velocity[0],
                           msg.effort[0])
            self.samples += 1
            self.received_s = time.monotonic()


class RobotInterface(Node):
    """The robot interface node (see the module docs).

    Parameters
    ----------
    robot : Robot, optional
        The robot; default: read from the parameter ``robot_file``.
    **node_kwargs
        Passed to ``rclpy.node.Node`` (the namespace defaults to the robot's).
    """

    def __init__(self, robot: Robot | None = None, **node_kwargs: Any) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool, Float64, Float64MultiArray, String
        from std_srvs.srv import SetBool, Trigger

        super().__init__(NODE_NAME, **node_kwargs)
        self.params = NodeParameters(self, PARAMETERS)
        if robot is None:
            from ..core.params import ParameterError, SPEC
            from ..core.robot import RobotFileError
            from .params import NODE_SPEC

            path = self.params['robot_file']
            if not path:
                raise ParameterError('robot_file: required (the robot file, YAML)')
            try:
                robot = load_robot(path, {**SPEC, **NODE_SPEC})
            except RobotFileError as e:
                raise ParameterError(f'robot_file: {e}') from None
        self.robot = robot
        self._Float64, self._JointState, self._Bool = Float64, JointState, Bool
        self._DiagnosticArray = DiagnosticArray
        self._throttle = Throttle(1.0)
        from rclpy.callback_groups import ReentrantCallbackGroup

        #: The joints' joint_states subscriptions, taken from at the state's rate, never
        #: spun (see _Joint.listen).
        self.sampler = Node(f'{NODE_NAME}_samples', namespace=self.get_namespace(),
                            context=self.context, start_parameter_services=False)

        #: The joints' service clients and the calls' timeouts (see _Joint).
        self.calls_group = ReentrantCallbackGroup()
        self.joints = [_Joint(self, j) for j in robot.joints]
        self.refused_commands = 0
        self.commands = 0
        self.faults = {'callback': 0}
        self.state = 'unknown'
        #: Why the robot was last e-stopped ('' : never).
        self.last_stop = ''
        self._stopped_at = -math.inf
        self.create_subscription(Float64MultiArray, 'joint_commands', self._on_command,
                                 qos_sample())
        self.create_subscription(Bool, topics.EMERGENCY_STOP, self._on_estop_topic, 10)
        self.pub_states = self.create_publisher(JointState, topics.JOINT_STATES, qos_sample())
        self.pub_state = self.create_publisher(String, topics.HARDWARE_STATE, qos_latched())
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                              qos_diagnostics())
        self._String = String
        self.create_service(SetBool, 'enable', self._enable)
        self.create_service(Trigger, topics.EMERGENCY_STOP, self._estop_service)
        self.create_service(Trigger, 'reset', self._reset)
        from rclpy.clock import Clock, ClockType

        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / robot.state_rate_hz, self._publish_states, clock=steady)
        self.create_timer(1.0 / self.params['diagnostics_rate_hz'], self._publish_diagnostics,
                          clock=steady)
        self._publish_state()
        self.get_logger().info(
            f'robot {robot.name}: joints {", ".join(robot.joint_names)} '
            f'({", ".join(j.namespace for j in robot.joints)}); joint_commands = '
            f'[{", ".join(COMMAND_FIELDS)}] per joint; a joint\'s fault '
            + ('e-stops every joint' if robot.estop_all_on_fault else 'stops that joint only'))

    # -- commands ---------------------------------------------------------------------------
    def _refuse(self, why: str) -> None:
        self.refused_commands += 1
        if self._throttle('joint_commands'):
            self.get_logger().warning(f'joint_commands refused: {why}')

    def _on_command(self, msg) -> None:
        """One command for every joint: all of it is sent, or none."""
        try:
            n = len(self.joints)
            values = msg.data
            if len(values) != 2 * n:
                return self._refuse(f'{len(values)} values; the robot takes {2 * n}: '
                                    f'[{", ".join(COMMAND_FIELDS)}] for each of '
                                    f'{", ".join(self.robot.joint_names)}')
            dims = [(d.label, d.size) for d in msg.layout.dim]
            if dims and dims != [('joint', n), ('interface', 2)]:
                return self._refuse(f'layout {dims}: must be empty or [(joint, {n}), '
                                    '(interface, 2)]')
            if not all_finite(values):
                return self._refuse('a value is not finite')
            for k, joint in enumerate(self.joints):
                joint.torque.publish(self._Float64(data=float(values[2 * k])))
                joint.stiffness.publish(self._Float64(data=float(values[2 * k + 1])))
            self.commands += 1
        except Exception as e:                     # noqa: BLE001 - a message never kills
            self._callback_fault('joint_commands', e)

    # -- emergency stop ---------------------------------------------------------------------
    def stop_all(self, why: str, but: _Joint | None = None) -> int:
        """Send the emergency stop on every joint's topic (``but`` excepted); how many."""
        self.last_stop = why
        self._stopped_at = time.monotonic()
        sent = 0
        for joint in self.joints:
            if joint is not but:
                joint.estop.publish(self._Bool(data=True))
                sent += 1
        self.get_logger().error(f'emergency stop of {sent} joint(s): {why}')
        return sent

    def _on_estop_topic(self, msg) -> None:
        try:
            if msg.data:
                self.stop_all('emergency_stop topic')
        except Exception as e:                     # noqa: BLE001
            self._callback_fault('emergency_stop topic', e)

    async def _estop_service(self, request, response):
        from std_srvs.srv import Trigger

        self.stop_all('emergency_stop service')
        answers = await self._call_all(lambda j: j.stop, Trigger.Request)
        return self._answer(response, answers, 'emergency stop')

    async def _reset(self, request, response):
        from std_srvs.srv import Trigger

        answers = await self._call_all(lambda j: j.reset, Trigger.Request)
        return self._answer(response, answers, 'reset')

    async def _enable(self, request, response):
        from std_srvs.srv import SetBool

        on = bool(request.data)
        answers = await self._call_all(lambda j: j.enable, lambda: SetBool.Request(data=on))
        if on and not all(ok for ok, _ in answers.values()):
            accepted = [j for j in self.joints if answers[j.name][0]]
            if accepted:
                undo = await self._call_all(lambda j: j.enable,
                                            lambda: SetBool.Request(data=False), accepted)
                undone = ', '.join(f'{name}' for name, (ok, _) in undo.items() if ok)
                self.get_logger().warning(f'enable: not every joint accepted; disabled again: '
                                          f'{undone or "none"}')
        return self._answer(response, answers, 'enable' if on else 'disable')

    def _answer(self, response, answers: dict[str, tuple[bool, str]], what: str):
        response.success = all(ok for ok, _ in answers.values())
        if response.success:
            response.message = f'{what}: every joint ({", ".join(answers)})'
        else:
            response.message = f'{what} refused by ' + '; '.join(
                f'{name}: {why}' for name, (ok, why) in answers.items() if not ok)
        return response

    async def _call_all(self, client_of, request_of, joints: list[_Joint] | None = None
                        ) -> dict[str, tuple[bool, str]]:
        """Call one service of every joint at once; {joint: (success, message)} once every
        joint has answered or :data:`CALL_TIMEOUT_S` has passed."""
        from rclpy.task import Future

        joints = self.joints if joints is None else joints
        futures: dict[str, Any] = {}
        answers: dict[str, tuple[bool, str]] = {}
        for joint in joints:
            client = client_of(joint)
            if not client.service_is_ready():
                answers[joint.name] = (False, f'no service {client.srv_name}')
                continue
            futures[joint.name] = client.call_async(request_of())
        if futures:
            done = Future()
            timer = None

            def settle(_=None) -> None:
                if not done.done() and all(f.done() for f in futures.values()):
                    done.set_result(True)

            def expire() -> None:
                if not done.done():
                    done.set_result(False)

            for f in futures.values():
                f.add_done_callback(settle)
            timer = self.create_timer(CALL_TIMEOUT_S, expire, callback_group=self.calls_group)
            settle()
            try:
                await done
            finally:
                self.destroy_timer(timer)
            for name, f in futures.items():
                if not f.done():
                    answers[name] = (False, f'no answer within {CALL_TIMEOUT_S:g} s')
                    f.cancel()
                elif f.exception() is not None:
                    answers[name] = (False, f'{type(f.exception()).__name__}')
                else:
                    result = f.result()
                    answers[name] = (bool(result.success), result.message)
        return {j.name: answers[j.name] for j in joints}

    # -- states -----------------------------------------------------------------------------
    def on_joint_state(self, joint: _Joint, msg) -> None:
        """A joint's ``hardware_state`` (from its own hardware interface only)."""
        try:
            value = joint.verified.offer(msg.data)
            if value is not None:
                self._apply_state(joint, value)
        except Exception as e:                     # noqa: BLE001
            self._callback_fault('hardware_state', e)

    def _apply_state(self, joint: _Joint, value: str) -> None:
        before, joint.state = joint.state, value
        if value == 'fault' and before != 'fault':
            self.get_logger().error(f'joint {joint.name} went to fault')
            # a fault that this node's own stop caused is not passed on again
            echo = time.monotonic() - self._stopped_at < ECHO_S
            if self.robot.estop_all_on_fault and len(self.joints) > 1 and not echo:
                self.stop_all(f'joint {joint.name} went to fault', but=joint)
        self._publish_state()

    def _publish_state(self) -> None:
        state = robot_state([j.state for j in self.joints])
        if state != self.state:
            self.state = state
            self.pub_state.publish(self._String(data=state))

    def _publish_states(self) -> None:
        """Every joint's newest sample in one JointState, once every joint has sent one;
        stamped with the oldest of them (the state is at least that recent)."""
        try:
            listened = self.pub_states.get_subscription_count() > 0
            for joint in self.joints:
                value = joint.verified.take()      # a state that waited for its publisher
                if value is not None:
                    self._apply_state(joint, value)
                joint.listen(listened)
                joint.take()
            samples = [j.sample for j in self.joints]
            if any(s is None for s in samples):
                return
            msg = self._JointState()
            oldest = min(s[0] for s in samples)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(oldest, 1_000_000_000)
            msg.name = list(self.robot.joint_names)
            msg.position = [s[1] for s in samples]
            msg.velocity = [s[2] for s in samples]
            msg.effort = [s[3] for s in samples]
            self.pub_states.publish(msg)
        except Exception as e:                     # noqa: BLE001
            self._callback_fault('joint_states', e)

    def _publish_diagnostics(self) -> None:
        try:
            now = time.monotonic()
            values: dict[str, Any] = {'state': self.state, 'commands': self.commands,
                                      'refused_commands': self.refused_commands,
                                      'last_emergency_stop': self.last_stop or 'none',
                                      'faults_callback': self.faults['callback']}
            for j in self.joints:
                values[f'{j.name}_state'] = j.state or 'unknown'
                values[f'{j.name}_samples'] = j.samples
                values[f'{j.name}_sample_age_s'] = (now - j.received_s if j.samples else 'none')
                values[f'{j.name}_state_refused'] = j.verified.refused
            level = {'fault': 2, 'enabled': 0}.get(self.state,
                                                   1 if self.refused_commands else 0)
            msg = self._DiagnosticArray()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.status = [status(f'{self.get_fully_qualified_name()}: robot', self.robot.name,
                                 level, self.state, values)]
            self.pub_diag.publish(msg)
        except Exception as e:                     # noqa: BLE001
            self._callback_fault('diagnostics', e)

    def _callback_fault(self, where: str, e: Exception) -> None:
        if report_callback_fault(self, where, e, self._throttle):
            self.faults['callback'] += 1

    def destroy_node(self) -> None:
        """Destroy the sampler node too."""
        self.sampler.destroy_node()
        super().destroy_node()


def _factory(args: list[str]) -> RobotInterface:
    return RobotInterface()


def main(argv: list[str] | None = None) -> int:
    """Console script ``robot_interface``: ``robot_interface --ros-args -p
    robot_file:=robot.yaml -r __ns:=/exo``."""
    return end_process(run_node(NODE_NAME, _factory, argv))


if __name__ == '__main__':
    import sys

    sys.exit(main())
