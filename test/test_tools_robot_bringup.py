# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""What ``bringup --robot`` plans, and what it refuses before anything starts (no ROS)."""

from __future__ import annotations

import pytest

from pam_actuator.cli import build_parser, main
from pam_actuator.errors import UsageError


def _robot(tmp_path, joints: str = '  - {name: hip}\n  - {name: knee, composed: true}\n'):
    path = tmp_path / 'robot.yaml'
    path.write_text('robot: {name: leg}\njoints:\n' + joints)
    return str(path)


def _plan(*argv):
    from pam_actuator.commands.robot_bringup import RobotPlan

    return RobotPlan(build_parser().parse_args(['bringup', *argv]))


def test_each_joint_is_a_bringup_plan_with_its_own_values_and_the_command_lines(tmp_path):
    robot = _robot(tmp_path, '  - {name: hip, rate_hz: 250, set: {twin.seed: 4}}\n'
                             '  - {name: knee, composed: true, scenario: fig8}\n')
    plan = _plan('--robot', robot, '--scenario', 'fig7', '--set', 'twin.seed=9',
                 '--log-dir', str(tmp_path / 'logs'))
    hip, knee = plan.plans['hip'], plan.plans['knee']
    assert (hip.namespace, knee.namespace) == ('/hip', '/knee')
    assert hip.rate_hz == 250.0 and knee.composed and not hip.composed
    assert hip.scenario.name == 'fig7' and knee.scenario.name == 'fig8'
    # the command line's --set wins over the robot file's
    assert hip.settings['twin.seed'] == 9
    names = [name for name, _ in plan.children()]
    assert names[:4] == ['hip.hardware_interface', 'hip.force_controller_a',
                         'hip.force_controller_b', 'hip.allocator']
    assert names[4:] == ['knee.composition', 'robot_interface']
    interface = dict(plan.children())['robot_interface']
    assert '__ns:=/leg' in interface and '__node:=robot_interface' in interface


def test_one_recorder_records_every_joint_and_the_robot(tmp_path):
    plan = _plan('--robot', _robot(tmp_path), '--record', str(tmp_path / 'bag'))
    argv = dict(plan.children())['recorder']
    assert argv[argv.index('--namespace') + 1] == '/hip'
    assert argv[argv.index('--also') + 1] == '/knee'
    assert argv[argv.index('--robot') + 1] == '/leg'


def test_joints_of_this_host_and_no_interface(tmp_path):
    plan = _plan('--robot', _robot(tmp_path), '--joints', 'knee', '--no-interface')
    assert [name for name, _ in plan.children()] == ['knee.composition']
    plan = _plan('--robot', _robot(tmp_path), '--joints', 'none')
    assert [name for name, _ in plan.children()] == ['robot_interface']
    assert set(plan.plans) == {'hip', 'knee'}         # the remote joints are watched


@pytest.mark.parametrize('extra, match', [
    (['--namespace', '/x'], '--namespace: not with --robot'),
    (['--joints', 'elbow'], "--joints 'elbow': the robot leg has the joints hip, knee"),
    (['--joints', 'none', '--no-interface'], 'nothing to start'),
    (['--lockstep', '--joints', 'hip'], '--lockstep: every joint must run on this host'),
    (['--scenario', 'fig7', '--no-interface'], '--no-interface: a scenario is played through'),
    (['--scenario', 'nope'], "joint hip: scenario 'nope'"),
    (['--set', 'twin.seed=-1'], 'twin.seed = -1'),
])
def test_a_robot_bringup_that_cannot_run_is_refused_before_anything_starts(tmp_path, extra,
                                                                           match):
    with pytest.raises(Exception, match=match):
        _plan('--robot', _robot(tmp_path), *extra)


def test_a_mix_of_joints_with_and_without_a_scenario_is_refused(tmp_path):
    robot = _robot(tmp_path, '  - {name: hip, scenario: fig7}\n  - {name: knee}\n')
    with pytest.raises(UsageError, match='the joints knee have no scenario while others do'):
        _plan('--robot', robot)


def test_the_cli_exits_2_with_one_line_for_a_bad_robot_file(tmp_path, capsys):
    path = tmp_path / 'robot.yaml'
    path.write_text('joints: [{name: hip, speed: 3}]\n')
    assert main(['bringup', '--robot', str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown key(s) ['speed']" in err[0], err
    assert main(['bringup', '--joints', 'hip']) == 2
    assert '--joints and --no-interface: only with --robot' in capsys.readouterr().err
