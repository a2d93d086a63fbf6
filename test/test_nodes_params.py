# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Parameters of the nodes: descriptors from the spec, runtime sets, bad params files.

The nodes are built in a private rclpy Context (nothing spins); the bad-file cases start the
real console entry points as processes and check the one-line error and exit code 2.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys

import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.context import Context  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from pam_actuator.core.params import SPEC  # noqa: E402
from pam_actuator.nodes.allocator import AllocatorNode  # noqa: E402
from pam_actuator.nodes.force_controller import ForceControllerNode  # noqa: E402
from pam_actuator.nodes.hardware_interface import HardwareInterface  # noqa: E402
from pam_actuator.nodes.params import (  # noqa: E402
    NODE_SPEC, RCLPY_PARAMETERS, ParameterError, prevalidate_args)

pytestmark = pytest.mark.ros


@pytest.fixture(scope='module')
def nodes(module_ros_context):
    """The three nodes (controller of muscle a) in a private context, torn down after."""
    ctx = module_ros_context
    ns = f'/params_test_{os.getpid()}'
    built = {
        'hardware_interface': HardwareInterface(context=ctx, namespace=ns),
        'allocator': AllocatorNode(context=ctx, namespace=ns),
        'force_controller': ForceControllerNode(
            'force_controller_a', context=ctx, namespace=ns,
            cli_args=['--ros-args', '-p', 'muscle:=a']),
    }
    yield built
    for node in built.values():
        close = getattr(node, 'close', None)
        if close:
            close()
        node.destroy_node()


@pytest.mark.parametrize('which', ['hardware_interface', 'allocator', 'force_controller'])
def test_every_parameter_has_description_and_range(nodes, which):
    node = nodes[which]
    names = [n for n in node.params.names]
    assert len(names) > 5
    for name, d in zip(names, node.describe_parameters(names)):
        spec = SPEC.get(name) or NODE_SPEC[name]
        assert d.description.startswith(spec.description), name
        if spec.unit and spec.unit != '1':
            assert f'[{spec.unit}]' in d.description, name
        assert d.additional_constraints.startswith('must be '), name
        if spec.kind is float:
            assert len(d.floating_point_range) == 1, name
            r = d.floating_point_range[0]
            lo = -sys.float_info.max if spec.lo == -math.inf else spec.lo
            hi = sys.float_info.max if spec.hi == math.inf else spec.hi
            assert (r.from_value, r.to_value) == (lo, hi), name
        elif spec.kind is int:
            assert len(d.integer_range) == 1, name
            assert d.integer_range[0].from_value <= spec.default <= d.integer_range[0].to_value
        elif spec.kind is str and spec.choices:
            for choice in spec.choices:
                assert repr(choice) in d.additional_constraints, name
        if spec.read_only:
            assert d.read_only, name


def test_model_rates_and_identity_are_read_only(nodes):
    fc = nodes['force_controller']
    ro = {n: d.read_only for n, d in zip(fc.params.names, fc.describe_parameters(fc.params.names))}
    assert ro['muscle'] and ro['controller.rate_hz'] and ro['model.a.mu0']
    assert not ro['controller.kp']
    hw = nodes['hardware_interface']
    (d,) = hw.describe_parameters(['twin.seed'])
    assert d.read_only                                   # the twin is built once


BAD_SETS = [
    ('force_controller', 'controller.kp', -1.0, 'controller.kp'),
    ('force_controller', 'controller.kp', math.nan, 'controller.kp'),
    ('force_controller', 'controller.kp', 1e308, 'out of range'),
    ('force_controller', 'controller.ti_s', math.inf, ''),
    ('force_controller', 'controller.td_s', 0.5, 'controller.ti_s'),      # eq. 31: T_D < T_I
    ('force_controller', 'controller.type', 'bangbang', "'passivity'"),
    ('force_controller', 'controller.rate_hz', 1000.0, 'read-only'),
    ('force_controller', 'muscle', 'b', 'read-only'),
    ('allocator', 'limits.torque_max_nm', -70.0, ''),
    ('allocator', 'limits.stiffness_min_nm_per_rad', 500.0, 'stiffness_max'),
    ('allocator', 'torque_slew_nm_per_s', 0.0, 'torque_slew_nm_per_s'),    # open at 0
    ('hardware_interface', 'limits.pressure_max_pa', math.nan, 'limits.pressure_max_pa'),
    ('hardware_interface', 'safe_state', 'open', "'vent'"),
    ('hardware_interface', 'command_timeout_s', 0.0, 'command_timeout_s'),
    ('hardware_interface', 'twin.seed', 7, 'read-only'),
]


@pytest.mark.parametrize('which,name,value,reason', BAD_SETS,
                         ids=[f'{b[1]}={b[2]}' for b in BAD_SETS])
def test_invalid_set_is_refused_with_reason_and_old_value_kept(nodes, which, name, value, reason):
    node = nodes[which]
    before = node.get_parameter(name).value
    held = node.params[name]
    (result,) = node.set_parameters([Parameter(name, value=value)])
    assert not result.successful
    assert result.reason
    assert reason in result.reason
    assert node.get_parameter(name).value == before
    assert node.params[name] == held


def test_valid_set_rebuilds_the_controller(nodes):
    fc = nodes['force_controller']
    old = fc.controller
    (result,) = fc.set_parameters([Parameter('controller.kp', value=0.8)])
    assert result.successful, result.reason
    assert fc.controller is not old
    assert fc.controller.config.kp == 0.8
    (result,) = fc.set_parameters([Parameter('controller.type', value='pid_ff')])
    assert result.successful and fc.controller.config.type == 'pid_ff'


@pytest.mark.parametrize('which', ['allocator', 'hardware_interface', 'force_controller'])
def test_a_shared_limit_is_refused_at_runtime_on_every_node(nodes, which):
    """A limit changed on one node only would leave the joint with two sets of limits (the
    allocator at 40 N m, the hardware interface's monitor at 70)."""
    node = nodes[which]
    name = ('limits.pressure_max_pa' if which == 'force_controller'
            else 'limits.torque_max_nm')
    before = node.params[name]
    (result,) = node.set_parameters([Parameter(name, value=0.5 * before)])
    assert not result.successful
    assert f'{name}: a limit that every node of the joint holds' in result.reason
    assert 'restart the suite' in result.reason
    assert node.params[name] == before and node.get_parameter(name).value == before
    (same,) = node.set_parameters([Parameter(name, value=before)])   # a dump loaded back
    assert same.successful, same.reason


def test_force_controller_without_muscle_is_refused(ros_context):
    with pytest.raises(ParameterError, match="muscle = '': must be one of 'a', 'b'"):
        ForceControllerNode(context=ros_context, namespace=f'/nomuscle_{os.getpid()}')


BAD_FILES = [
    ('allocator', 'controller:\n      kp: -1.0\n', ['controller.kp', '[0, 1000]']),
    ('hardware_interface', 'limits:\n      pressure_max_pa: .nan\n',
     ['limits.pressure_max_pa', '(0, 1e+06]']),
    ('force_controller', 'command_timeout_s: 0.0\n',
     ['command_timeout_s', '(0, 10]']),
    ('allocator', 'controler:\n      kp: 1.0\n', ["unknown parameter 'controler.kp'"]),
]


@pytest.mark.parametrize('node,body,words', BAD_FILES,
                         ids=[b[1].split(':')[0] for b in BAD_FILES])
@pytest.mark.process
def test_bad_params_file_exits_2_with_one_line(tmp_path, ros_env, node, body, words):
    path = tmp_path / 'bad.yaml'
    path.write_text('/**:\n  ros__parameters:\n    ' + body)
    proc = subprocess.run(
        [sys.executable, '-m', f'pam_actuator.nodes.{node}', '--ros-args', '--params-file',
         str(path), '-p', 'muscle:=a', '-r', f'__ns:=/badfile_{os.getpid()}'],
        capture_output=True, text=True, timeout=120, env=ros_env)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f'{node}: error: ')
    for word in words:
        assert word in lines[0]


def test_nodes_yaml_holds_every_node_parameter_at_its_default(repo_root):
    import yaml

    tree = yaml.safe_load((repo_root / 'config' / 'nodes.yaml').read_text())
    params = tree['/**']['ros__parameters']
    assert params.pop('controller') == {'rate_hz': 500.0}       # the suite's rate
    # muscle and robot_file are given per process; rclpy declares its own (lockstep sets
    # use_sim_time)
    expected = {n: p.default for n, p in NODE_SPEC.items()
                if n not in ('muscle', 'robot_file') and n not in RCLPY_PARAMETERS}
    assert params == expected


SECTIONS = """\
/knee/hardware_interface:
  ros__parameters:
    driver: exact
    controller: {kp: 1.5}
/**:
  ros__parameters:
    driver: everyone
    safe_state: hold
    lockstep_patience_s: 2.0
    controller: {kp: 0.5, ti_s: 0.02}
/**/hardware_interface:
  ros__parameters:
    safe_state: cocontract
    lockstep_patience_s: 3.0
knee:
  hardware_interface:
    ros__parameters:
      lockstep_patience_s: 4.0
/*/hardware_interface:
  ros__parameters:
    command_timeout_s: 0.05
hardware_interface:
  ros__parameters:
    sample_timeout_periods: 7
"""


@pytest.mark.parametrize('namespace', ['/', '/knee', '/hip/knee'])
def test_the_one_reader_gives_a_node_what_rclpy_gives_it(tmp_path, ros_domain_id, namespace):
    """read_parameter_file against rclpy itself: wildcards, namespaces, nesting, file order."""
    from pam_actuator.core.params import read_parameter_file

    path = tmp_path / 'sections.yaml'
    path.write_text(SECTIONS)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain_id,
               args=['--ros-args', '--params-file', str(path)])
    try:
        node = rclpy.create_node('hardware_interface', namespace=namespace, context=ctx,
                                 automatically_declare_parameters_from_overrides=True,
                                 start_parameter_services=False)
        # less the two that rclpy declares in every node
        names = [n for n in node.list_parameters([], 0).names
                 if n not in ('use_sim_time', 'start_type_description_service')]
        from_rclpy = {n: node.get_parameter(n).value for n in names}
        fqn = node.get_fully_qualified_name()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    assert len(from_rclpy) >= 4
    assert read_parameter_file(path, fqn) == from_rclpy


def test_command_line_check_takes_core_node_and_rclpy_names(tmp_path):
    path = tmp_path / 'ok.yaml'
    path.write_text(SECTIONS)
    values = prevalidate_args(['hardware_interface', '--ros-args', '--params-file', str(path),
                               '-p', 'use_sim_time:=true', '-p', 'safe_ramp_s:=0.5'])
    assert values['driver'] == 'exact'                 # every section, /** first
    assert values['sample_timeout_periods'] == 7 and values['controller.ti_s'] == 0.02
    assert values['use_sim_time'] is True and values['safe_ramp_s'] == 0.5


@pytest.mark.parametrize('body, match', [
    ('use_sim_time: maybe\n', "use_sim_time = 'maybe': must be true or false"),
    ('safe_state: open\n', "safe_state = 'open': must be one of 'vent'"),
    ('drivr: twin\n', "unknown parameter 'drivr' \\(did you mean 'driver'\\?\\)"),
])
def test_command_line_check_names_file_key_value_and_range(tmp_path, body, match):
    path = tmp_path / 'bad.yaml'
    path.write_text('/**/hardware_interface:\n  ros__parameters:\n    ' + body)
    with pytest.raises(ParameterError, match=match) as info:
        prevalidate_args(['hardware_interface', '--ros-args', '--params-file', str(path)])
    assert str(info.value).startswith(f'{path}: ')


def test_an_unknown_p_is_refused_as_in_a_file():
    with pytest.raises(ParameterError, match=r"-p 'drivr:=twin': unknown parameter 'drivr' "
                       r"\(did you mean 'driver'\?\)"):
        prevalidate_args(['hardware_interface', '--ros-args', '-p', 'drivr:=twin'])
    with pytest.raises(ParameterError, match=r"safe_ramp_s = '\[1': must be a finite number"):
        prevalidate_args(['hardware_interface', '--ros-args', '-p', 'safe_ramp_s:=[1'])


@pytest.mark.parametrize('which', ['hardware_interface', 'allocator', 'force_controller'])
def test_a_node_starts_from_its_own_parameter_dump(nodes, which, tmp_path, ros_domain_id):
    """What `ros2 param dump` writes (every parameter, rclpy's own included) passes the
    command-line check and starts the node with the same values."""
    import yaml

    node = nodes[which]
    names = node.list_parameters([], 0).names
    assert 'start_type_description_service' in names and 'use_sim_time' in names
    dump = {node.get_fully_qualified_name(): {'ros__parameters': {
        n: node.get_parameter(n).value for n in names}}}
    path = tmp_path / 'dump.yaml'
    path.write_text(yaml.safe_dump(dump))
    values = prevalidate_args([which, '--ros-args', '--params-file', str(path)])
    assert values['start_type_description_service'] is True
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain_id,
               args=['--ros-args', '--params-file', str(path)])
    cls = type(node)
    try:
        again = cls(node.get_name(), context=ctx, namespace=node.get_namespace())
        assert {n: again.get_parameter(n).value for n in names} == dump[
            node.get_fully_qualified_name()]['ros__parameters']
        close = getattr(again, 'close', None)
        if close:
            close()
        again.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
