# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Parameters of the nodes: descriptors from the spec, runtime sets, bad params files.

The nodes are built in a private rclpy Context (nothing spins); the bad-file cases start the
real console entry points as processes and check the one-line error and exit code 2.
"""

from __future__ import annotations

import math
import os
import random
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
from pam_actuator.nodes.params import NODE_SPEC, ParameterError  # noqa: E402

DOMAIN = str(random.Random(os.getpid()).randint(120, 200))


@pytest.fixture(scope='module')
def nodes():
    """The three nodes (controller of muscle a) in a private context, torn down after."""
    os.environ['ROS_DOMAIN_ID'] = DOMAIN
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    ctx = Context()
    rclpy.init(context=ctx)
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
    rclpy.try_shutdown(context=ctx)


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
    ('hardware_interface', 'command_timeout_periods', 0, ''),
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
    al = nodes['allocator']
    (result,) = al.set_parameters([Parameter('limits.torque_max_nm', value=40.0)])
    assert result.successful and al.allocator.limits.torque_max_nm == 40.0


def test_force_controller_without_muscle_is_refused():
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        with pytest.raises(ParameterError, match="muscle = '': must be one of 'a', 'b'"):
            ForceControllerNode(context=ctx, namespace=f'/nomuscle_{os.getpid()}')
    finally:
        rclpy.try_shutdown(context=ctx)


BAD_FILES = [
    ('allocator', 'controller:\n      kp: -1.0\n', ['controller.kp', '[0, 1000]']),
    ('hardware_interface', 'limits:\n      pressure_max_pa: .nan\n',
     ['limits.pressure_max_pa', '(0, 1e+06]']),
    ('force_controller', 'command_timeout_periods: 0\n',
     ['command_timeout_periods', '[1, 10000]']),
    ('allocator', 'controler:\n      kp: 1.0\n', ["unknown parameter 'controler.kp'"]),
]


@pytest.mark.parametrize('node,body,words', BAD_FILES,
                         ids=[b[1].split(':')[0] for b in BAD_FILES])
def test_bad_params_file_exits_2_with_one_line(tmp_path, node, body, words):
    path = tmp_path / 'bad.yaml'
    path.write_text('/**:\n  ros__parameters:\n    ' + body)
    env = dict(os.environ, ROS_DOMAIN_ID=DOMAIN, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.run(
        [sys.executable, '-m', f'pam_actuator.nodes.{node}', '--ros-args', '--params-file',
         str(path), '-p', 'muscle:=a', '-r', f'__ns:=/badfile_{os.getpid()}'],
        capture_output=True, text=True, timeout=120, env=env)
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
    expected = {n: p.default for n, p in NODE_SPEC.items() if n != 'muscle'}
    assert params == expected
