# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""No service call crashes a node: every service of the three nodes, fuzzed.

The nodes run in-process in a private context (the hardware interface in lockstep on the twin,
so that a cleanup's ramp needs no wall time).  Each example is handed to the service's
callback as the executor hands a request to it (``srv.callback(request, Response())``), so
that thousands of examples per service take seconds, not the minutes of as many round trips through
the middleware; the calls that used to end a process (``~/change_state`` with id 1 and an
empty label while active, id 99) also go through an executor and the middleware.  After
each example the node answers ``~/get_state``, and the hardware interface's every write is
finite and within ``[0, limits.pressure_max_pa]``.
"""

from __future__ import annotations

import math
import os

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

pytest.importorskip('rclpy')

pytestmark = pytest.mark.ros

#: Ten times the profile's examples (test/conftest.py): 1500 in CI, 30 000 with
#: HYPOTHESIS_PROFILE=thorough.
EXAMPLES = 10 * settings.default.max_examples
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
                suppress_health_check=list(HealthCheck))

#: uint8 of a lifecycle transition id; labels: the real ones, and anything
IDS = st.integers(0, 255)
LABELS = st.one_of(st.sampled_from(['', 'configure', 'activate', 'deactivate', 'cleanup',
                                    'shutdown', 'unconfigured_shutdown', 'inactive_shutdown',
                                    'active_shutdown', 'transition_success', 'transition_error',
                                    'transition_failure']), st.text(max_size=40))
#: rcl_interfaces ParameterType: 0-9 are types, anything else is not; each example sets the
#: type and one field (the others stay at their defaults: what a client sends)
_FIELDS = {'bool_value': st.booleans(), 'integer_value': st.integers(-2 ** 63, 2 ** 63 - 1),
           'double_value': st.floats(allow_nan=True, allow_infinity=True),
           'string_value': st.text(max_size=20),
           'integer_array_value': st.lists(st.integers(-2 ** 63, 2 ** 63 - 1), max_size=3),
           'double_array_value': st.lists(st.floats(), max_size=3),
           'string_array_value': st.lists(st.text(max_size=5), max_size=3)}
VALUES = st.tuples(st.integers(0, 255), st.sampled_from(sorted(_FIELDS))).flatmap(
    lambda tf: _FIELDS[tf[1]].map(lambda v: {'type': tf[0], tf[1]: v}))


@pytest.fixture(scope='module')
def nodes(module_ros_context):
    from rclpy.parameter import Parameter

    from pam_actuator.nodes.allocator import AllocatorNode
    from pam_actuator.nodes.force_controller import ForceControllerNode
    from pam_actuator.nodes.hardware_interface import HardwareInterface

    ctx = module_ros_context
    args = ['--ros-args', '-r', f'__ns:=/fuzz_{os.getpid()}']
    made = {'hardware_interface': HardwareInterface(context=ctx, cli_args=args + [
                '-p', 'lockstep:=true', '-p', 'lockstep_patience_s:=60.0']),
            'force_controller_a': ForceControllerNode(
                'force_controller_a', context=ctx, cli_args=args,
                parameter_overrides=[Parameter('muscle', value='a')]),
            'allocator': AllocatorNode(context=ctx, cli_args=args)}
    yield made
    for n in made.values():
        n.destroy_node()


def _service(node, suffix: str):
    for srv in node.services:
        if srv.srv_name == suffix or srv.srv_name.endswith('/' + suffix):
            return srv
    raise AssertionError(f'{node.get_name()} offers no {suffix}')


def _call(srv, request):
    response = srv.callback(request, srv.srv_type.Response())
    assert isinstance(response, srv.srv_type.Response), (srv.srv_name, response)
    return response


def _alive(node) -> None:
    """The node still answers, and nothing out of range reached the valves."""
    if hasattr(node, '_state_machine'):
        assert node._state_machine.current_state[1]
    written = getattr(node, 'written', ())
    if written:
        p_max = node.params['limits.pressure_max_pa']
        for row in list(written)[-50:]:
            assert all(math.isfinite(p) and 0.0 <= p <= p_max for p in row[1:3]), row


def _parameter(name: str, value: dict):
    from rcl_interfaces.msg import Parameter, ParameterValue

    v = ParameterValue()
    for key, x in value.items():
        setattr(v, key, x)
    return Parameter(name=name, value=v)


NAMES = st.one_of(st.sampled_from(['limits.pressure_max_pa', 'limits.torque_max_nm',
                                   'safe_state', 'controller.rate_hz', 'muscle',
                                   'command_timeout_s', 'use_sim_time', 'executor',
                                   'monitor_periods', 'controller.type']),
                  st.text(max_size=30))


@pytest.mark.parametrize('which', ['hardware_interface', 'force_controller_a'])
def test_change_state_with_any_id_and_label_never_crashes(nodes, which):
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState

    node = nodes[which]
    change, get = _service(node, 'change_state'), _service(node, 'get_state')

    @FUZZ
    @given(IDS, LABELS)
    def run(transition_id, label):
        _call(change, ChangeState.Request(transition=Transition(id=transition_id, label=label)))
        assert _call(get, GetState.Request()).current_state.label
        _alive(node)

    run()


@pytest.mark.parametrize('which', ['hardware_interface', 'force_controller_a', 'allocator'])
def test_every_parameter_service_takes_any_request(nodes, which):
    from rcl_interfaces.srv import (DescribeParameters, GetParameters, GetParameterTypes,
                                    ListParameters, SetParameters, SetParametersAtomically)
    from type_description_interfaces.srv import GetTypeDescription

    node = nodes[which]
    services = {name: _service(node, name) for name in (
        'set_parameters', 'set_parameters_atomically', 'get_parameters',
        'get_parameter_types', 'describe_parameters', 'list_parameters',
        'get_type_description')}

    @FUZZ
    @given(st.lists(st.tuples(NAMES, VALUES), max_size=3), st.lists(NAMES, max_size=3),
           st.integers(0, 2 ** 64 - 1))
    def run(params, names, depth):
        msgs = [_parameter(n, v) for n, v in params]
        _call(services['set_parameters'], SetParameters.Request(parameters=msgs))
        _call(services['set_parameters_atomically'],
              SetParametersAtomically.Request(parameters=msgs))
        _call(services['get_parameters'], GetParameters.Request(names=names))
        _call(services['get_parameter_types'], GetParameterTypes.Request(names=names))
        _call(services['describe_parameters'], DescribeParameters.Request(names=names))
        _call(services['list_parameters'], ListParameters.Request(prefixes=names, depth=depth))
        _call(services['get_type_description'], GetTypeDescription.Request(
            type_name=(names or [''])[0], type_hash=(names or ['', ''])[-1],
            include_type_sources=bool(depth % 2)))
        _alive(node)

    run()


def test_the_hardware_interfaces_own_services_take_any_request(nodes):
    from std_srvs.srv import SetBool, Trigger

    node = nodes['hardware_interface']
    enable, estop, reset = (_service(node, n) for n in ('enable', 'emergency_stop', 'reset'))

    @FUZZ
    @given(st.lists(st.sampled_from(['enable', 'disable', 'estop', 'reset']), max_size=4))
    def run(calls):
        for c in calls:
            if c in ('enable', 'disable'):
                _call(enable, SetBool.Request(data=c == 'enable'))
            else:
                _call(estop if c == 'estop' else reset, Trigger.Request())
        _alive(node)

    run()


def test_the_calls_that_ended_a_process_are_answered_through_the_middleware(ros_context):
    """Through an executor: change_state id 1 with an empty label while active (not a
    transition of ACTIVE), id 99, and a label no transition has: refused, the node alive."""
    import rclpy
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from pam_actuator.nodes.force_controller import ForceControllerNode
    from pam_actuator.nodes.hardware_interface import HardwareInterface

    args = ['--ros-args', '-r', f'__ns:=/fuzz_dds_{os.getpid()}']
    nodes = [HardwareInterface(context=ros_context, cli_args=args + ['-p', 'lockstep:=true']),
             ForceControllerNode('force_controller_b', context=ros_context, cli_args=args,
                                 parameter_overrides=[Parameter('muscle', value='b')])]
    client = rclpy.create_node('fuzz_client', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    for n in (*nodes, client):
        executor.add_node(n)
    try:
        for node in nodes:
            cli = client.create_client(ChangeState,
                                       f'{node.get_fully_qualified_name()}/change_state')
            assert cli.wait_for_service(timeout_sec=10.0)
            for transition in (Transition(id=1), Transition(id=99),
                               Transition(id=3, label='no such transition')):
                future = cli.call_async(ChangeState.Request(transition=transition))
                executor.spin_until_future_complete(future, timeout_sec=10.0)
                assert future.done() and future.result().success is False, transition
                assert node._state_machine.current_state[1] == 'active'
    finally:
        executor.shutdown(timeout_sec=1.0)
        for n in (client, *nodes):
            n.destroy_node()
