# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""launch/actuator.launch.py: what it starts, through the plan it is built from.

``launch`` and ``launch_ros`` are not on PyPI, so the launch file takes its arguments and nodes
from :mod:`pam_actuator.tools.launch_plan`, which is plain Python: the tests here check the
plan everywhere (executables, node names, parameter files, parameters, namespace, the
controller choices from the spec) and that the launch file is built from it; where a ROS 2
install provides ``launch_ros`` they also load the launch description itself.
"""

from __future__ import annotations

import ast
import importlib.util
import json
import py_compile
import re
import subprocess
import sys

import pytest

from pam_actuator.core.params import CONTROLLER_TYPES, SPEC
from pam_actuator.nodes.params import NODE_SPEC
from pam_actuator.tools.launch_plan import LAUNCH_ARGUMENTS, PACKAGE, suite_nodes
from pam_actuator.tools.suite import NODE_NAMES


@pytest.fixture(scope='module')
def launch_file(repo_root):
    """Return the path of the launch file."""
    return repo_root / 'launch' / 'actuator.launch.py'


@pytest.fixture(scope='module')
def plan():
    """Return the plan for namespace knee, two files, pid, lockstep on, auto_enable off."""
    return suite_nodes('knee', ['model.yaml', 'nodes.yaml'], 'pid', 'true', 'false')


def console_scripts(repo_root) -> dict[str, str]:
    """Return setup.py's console scripts: name -> module."""
    text = (repo_root / 'setup.py').read_text()
    return dict(re.findall(r"'([\w-]+) = ([\w.]+):main'", text))


def test_the_plan_and_the_nodes_spec_import_no_ros():
    """The launch plan and NODE_SPEC serve where ROS is not installed (the offline tools)."""
    code = ('import json, sys\n'
            'import pam_actuator.tools.launch_plan, pam_actuator.nodes.params\n'
            'print(json.dumps(sorted(sys.modules)))\n')
    p = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    loaded = json.loads(p.stdout)
    ros = [m for m in loaded if m.split('.')[0] in ('rclpy', 'launch', 'launch_ros')
           or m.split('.')[0].endswith(('_msgs', '_interfaces'))]
    assert not ros, ros


def test_launch_file_compiles(launch_file, tmp_path):
    py_compile.compile(str(launch_file), cfile=str(tmp_path / 'launch.pyc'), doraise=True)


def test_launch_file_is_installed_by_setup(repo_root):
    setup = (repo_root / 'setup.py').read_text()
    assert "'share/' + PACKAGE + '/launch', sorted(glob('launch/*.launch.py'))" in setup
    assert "PACKAGE = '" + PACKAGE + "'" in setup


def test_the_plan_starts_the_four_nodes_of_bringup(plan, repo_root):
    scripts = console_scripts(repo_root)
    assert [n.executable for n in plan] == ['hardware_interface', 'allocator',
                                            'force_controller', 'force_controller']
    for n in plan:
        assert scripts[n.executable] == f'pam_actuator.nodes.{n.executable}'
        assert n.namespace == 'knee'
    assert sorted(n.name for n in plan) == sorted(NODE_NAMES.values())


def test_every_node_reads_the_files_in_order_then_its_own_values(plan):
    own = {}
    for n in plan:
        assert n.parameters[:-1] == ('model.yaml', 'nodes.yaml'), n.name
        own[n.name] = n.parameters[-1]
    assert own['hardware_interface'] == {'lockstep': 'true', 'auto_enable': 'false'}
    assert own['allocator'] == {'use_sim_time': 'true'}
    for muscle in 'ab':
        assert own[f'force_controller_{muscle}'] == {
            'muscle': muscle, 'controller.type': 'pid', 'use_sim_time': 'true'}
    # every value is one its node accepts (launch passes 'true' as a string to the YAML parser)
    for values in own.values():
        for name, value in values.items():
            (SPEC.get(name) or NODE_SPEC[name]).validate(value)


def test_the_arguments_take_their_choices_and_defaults_from_the_specs(repo_root):
    arguments = {a.name: a for a in LAUNCH_ARGUMENTS}
    assert list(arguments) == ['namespace', 'params_file', 'nodes_params_file', 'controller',
                               'lockstep', 'auto_enable']
    controller = arguments['controller']
    assert controller.choices == CONTROLLER_TYPES
    assert controller.default == SPEC['controller.type'].default
    for name in ('lockstep', 'auto_enable'):
        assert arguments[name].choices == ('true', 'false')
        assert NODE_SPEC[name].validate(arguments[name].default) is NODE_SPEC[name].default
    for a in LAUNCH_ARGUMENTS:
        assert a.description, a.name
        if a.choices:
            assert a.default in a.choices, a.name
        if a.share_path:
            # installed to share/pam_actuator/config by setup.py's config glob
            assert a.share_path[0] == 'config' and (repo_root.joinpath(*a.share_path)).is_file()
    assert arguments['params_file'].share_path == ('config', 'pam_actuator.yaml')
    assert arguments['nodes_params_file'].share_path == ('config', 'nodes.yaml')


def test_the_launch_file_is_built_from_the_plan(launch_file):
    """Without launch installed: the launch file names no node, controller or choice itself."""
    tree = ast.parse(launch_file.read_text())
    imported = {(node.module, alias.name) for node in ast.walk(tree)
                if isinstance(node, ast.ImportFrom) for alias in node.names}
    for name in ('LAUNCH_ARGUMENTS', 'PACKAGE', 'suite_nodes'):
        assert ('pam_actuator.tools.launch_plan', name) in imported
    called = {node.func.id for node in ast.walk(tree)
              if isinstance(node, ast.Call) and isinstance(node.func, ast.Name)}
    assert {'suite_nodes', 'Node', 'DeclareLaunchArgument', 'LaunchDescription'} <= called
    keywords = {k.arg for node in ast.walk(tree) if isinstance(node, ast.Call)
                and isinstance(node.func, ast.Name) and node.func.id == 'Node'
                for k in node.keywords}
    assert {'name', 'namespace', 'parameters', 'remappings'} <= keywords
    strings = {node.value for node in ast.walk(tree)
               if isinstance(node, ast.Constant) and isinstance(node.value, str)}
    written_out = strings & ({*CONTROLLER_TYPES, *NODE_NAMES.values(), 'force_controller'})
    assert not written_out, f'the launch file writes out {written_out}: take them from the plan'


def test_the_launch_description_has_the_suite(launch_file):
    pytest.importorskip('launch')
    pytest.importorskip('launch_ros')
    from launch.actions import DeclareLaunchArgument
    from launch_ros.actions import Node

    spec = importlib.util.spec_from_file_location('actuator_launch', launch_file)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    arguments = {e.name: e for e in description.entities if isinstance(e, DeclareLaunchArgument)}
    assert list(arguments) == [a.name for a in LAUNCH_ARGUMENTS]
    assert tuple(arguments['controller'].choices) == CONTROLLER_TYPES
    nodes = [e for e in description.entities if isinstance(e, Node)]
    assert sorted(n.node_executable for n in nodes) == [
        'allocator', 'force_controller', 'force_controller', 'hardware_interface']
    assert sorted(n.node_package for n in nodes) == [PACKAGE] * 4


@pytest.mark.ros
def test_two_lockstep_joints_of_one_launch_each_have_their_own_clock(ros_context):
    """The plan's remapping, applied by rcl as ``ros2 launch`` passes it (``-r from:=to``):
    every node of a joint resolves /clock to that joint's clock."""
    import rclpy

    resolved = {}
    for ns in ('hip', 'knee', ''):
        for n in suite_nodes(ns, ['model.yaml'], 'passivity', 'true', 'false'):
            args = ['--ros-args'] + [a for f, t in n.remappings for a in ('-r', f'{f}:={t}')]
            node = rclpy.create_node(n.name, namespace=ns or '/', context=ros_context,
                                     cli_args=args, start_parameter_services=False)
            try:
                resolved.setdefault(ns, set()).add(node.resolve_topic_name('/clock'))
            finally:
                node.destroy_node()
    assert resolved == {'hip': {'/hip/clock'}, 'knee': {'/knee/clock'}, '': {'/clock'}}


# --- launch/robot.launch.py --------------------------------------------------------------------

def _flat(tree, prefix=''):
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_flat(value, f'{prefix}{key}.'))
        else:
            out[f'{prefix}{key}'] = value
    return out


def test_the_robot_launch_file_compiles_and_is_installed_with_its_robot(repo_root, tmp_path):
    path = repo_root / 'launch' / 'robot.launch.py'
    py_compile.compile(str(path), cfile=str(tmp_path / 'robot.pyc'), doraise=True)
    setup = (repo_root / 'setup.py').read_text()
    assert "'share/' + PACKAGE + '/robots', sorted(glob('robots/*.yaml'))" in setup
    from pam_actuator.tools.launch_plan import ROBOT_LAUNCH_ARGUMENTS

    default = {a.name: a for a in ROBOT_LAUNCH_ARGUMENTS}['robot_file'].share_path
    assert repo_root.joinpath(*default).is_file()


@pytest.mark.parametrize('lockstep', [False, True])
def test_the_robot_plan_starts_every_joint_with_its_values_then_the_interface(
        repo_root, tmp_path, lockstep):
    from pam_actuator.core.robot import load_robot
    from pam_actuator.tools.launch_plan import robot_nodes

    (tmp_path / 'knee.yaml').write_text('/**:\n  ros__parameters: {}\n')
    path = tmp_path / 'robot.yaml'
    path.write_text('robot: {name: leg}\njoints:\n'
                    '  - {name: hip, composed: true, set: {twin.seed: 4}}\n'
                    '  - {name: knee, params: [knee.yaml], rate_hz: 250}\n')
    robot = load_robot(path, {**SPEC, **NODE_SPEC})
    plan = robot_nodes(robot, ['model.yaml', 'nodes.yaml'], lockstep)
    scripts = console_scripts(repo_root)
    by_ns: dict = {}
    for n in plan:
        by_ns.setdefault(n.namespace, []).append(n)
        assert n.executable in scripts, n.executable
    hip, knee, leg = by_ns['/hip'], by_ns['/knee'], by_ns['/leg']
    assert [n.executable for n in hip] == (
        ['hardware_interface', 'allocator', 'force_controller', 'force_controller'] if lockstep
        else ['composition'])
    assert [n.executable for n in knee] == ['hardware_interface', 'allocator',
                                            'force_controller', 'force_controller']
    assert leg == [plan[-1]] and leg[0].executable == 'robot_interface'
    assert leg[0].parameters == ({'robot_file': str(path)},)
    for n in hip:
        assert n.parameters[:-1] == ('model.yaml', 'nodes.yaml')
        values = _flat(n.parameters[-1])
        assert values['twin.seed'] == 4 and values['driver'] == 'twin'
    for n in knee:
        assert n.parameters[:-1] == (str(tmp_path / 'knee.yaml'),)
        values = _flat(n.parameters[-1])
        assert values['controller.rate_hz'] == 250.0
        if n.name == 'hardware_interface':
            assert values['lockstep'] is lockstep and values['auto_enable'] is False
        for name, value in values.items():
            (SPEC.get(name) or NODE_SPEC[name]).validate(value)
