# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""The robot file: what it holds, and every way it is refused (one line naming the key)."""

from pathlib import Path

import pytest

from pam_actuator.core.params import SPEC
from pam_actuator.core.robot import RobotFileError, load_robot
from pam_actuator.nodes.params import NODE_SPEC

BOTH = {**SPEC, **NODE_SPEC}
ROOT = Path(__file__).resolve().parents[1]


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / 'robot.yaml'
    path.write_text(text)
    return path


def test_the_example_robot_has_three_joints_in_order_each_its_own_seed():
    robot = load_robot(ROOT / 'robots' / 'exo3.yaml', BOTH)
    assert robot.name == 'exo' and robot.namespace == '/exo'
    assert robot.joint_names == ('hip', 'knee', 'ankle')
    assert [j.namespace for j in robot.joints] == ['/hip', '/knee', '/ankle']
    assert all(j.composed for j in robot.joints)
    assert [j.overrides['twin.seed'] for j in robot.joints] == [1, 2, 3]
    assert robot.estop_all_on_fault is True


def test_paths_are_relative_to_the_file_and_parameters_gather_every_setting(tmp_path):
    (tmp_path / 'knee.yaml').write_text('/**:\n  ros__parameters: {}\n')
    (tmp_path / 'io.yaml').write_text('port: /dev/null\n')
    path = write(tmp_path, '''
robot: {name: leg, estop_all_on_fault: false, state_rate_hz: 50}
joints:
  - name: knee
    namespace: leg/knee
    params: [knee.yaml]
    set: {controller.type: pid_ff}
    driver: ioboard
    driver_config: io.yaml
    rate_hz: 250
    setpoint_watchdog_s: 0.1
    scenario: fig7
''')
    robot = load_robot(path, BOTH)
    knee = robot.joint('knee')
    assert knee.namespace == '/leg/knee'
    assert knee.params == (str(tmp_path / 'knee.yaml'),)
    assert knee.parameters() == {'controller.type': 'pid_ff', 'driver': 'ioboard',
                                 'driver_config': str(tmp_path / 'io.yaml'),
                                 'controller.rate_hz': 250.0, 'setpoint_watchdog_s': 0.1}
    assert knee.scenario == 'fig7'
    assert robot.state_rate_hz == 50.0 and robot.estop_all_on_fault is False


def test_defaults_namespace_from_the_name_twin_driver_no_watchdog(tmp_path):
    robot = load_robot(write(tmp_path, 'joints: [{name: hip}]\n'), BOTH)
    hip = robot.joint('hip')
    assert robot.name == 'robot' and hip.namespace == '/hip' and hip.driver == 'twin'
    assert hip.parameters() == {'driver': 'twin'}


def test_select_picks_joints_in_file_order_and_refuses_unknown_names(tmp_path):
    robot = load_robot(write(tmp_path, 'joints: [{name: a}, {name: b}, {name: c}]\n'))
    assert [j.name for j in robot.select('c,a')] == ['a', 'c']
    assert robot.select('none') == () and len(robot.select(None)) == 3
    with pytest.raises(RobotFileError, match=r"--joints 'a,z'.*has the joints a, b, c"):
        robot.select('a,z')
    with pytest.raises(KeyError, match='no joint'):
        robot.joint('z')


@pytest.mark.parametrize('text, match', [
    ('joints: []\n', r'joints = \[\]: must be a list of 1 to 64'),
    ('- a\n', 'must be a mapping with the keys robot'),
    ('robot: {name: x}\njoints: [{name: a}]\nextra: 1\n', r"unknown key\(s\) \['extra'\]"),
    ('robot: {nam: x}\njoints: [{name: a}]\n', r"robot: unknown key\(s\) \['nam'\]"),
    ('robot: {name: 9x}\njoints: [{name: a}]\n', r"robot: name = '9x'"),
    ('robot: {estop_all_on_fault: 1}\njoints: [{name: a}]\n', 'estop_all_on_fault = 1'),
    ('robot: {state_rate_hz: .nan}\njoints: [{name: a}]\n', 'state_rate_hz = nan'),
    ('joints: [{name: a, speed: 1}]\n', r"joints\[0\]: unknown key\(s\) \['speed'\]"),
    ('joints: [{name: a-b}]\n', r"joints\[0\]: name = 'a-b'"),
    ('joints: [{name: a}, {name: a}]\n', "two joints have the name 'a'"),
    ('joints: [{name: a}, {name: b, namespace: /a}]\n', "two joints have the namespace '/a'"),
    ('robot: {name: a}\njoints: [{name: a}]\n', 'a joint has the namespace /a'),
    ('joints: [{name: a, namespace: /1x}]\n', 'joint a: namespace'),
    ('joints: [{name: a, params: [nope.yaml]}]\n', r'joint a: params = .nope.yaml.: no such'),
    ('joints: [{name: a, driver_config: nope.yaml}]\n', 'joint a: driver_config'),
    ('joints: [{name: a, rate_hz: 0}]\n', r'joint a: rate_hz = 0: must be a number in \[1'),
    ('joints: [{name: a, rate_hz: true}]\n', 'joint a: rate_hz = True'),
    ('joints: [{name: a, composed: yes please}]\n', 'joint a: composed'),
    ('joints: [{name: a, setpoint_watchdog_s: -1}]\n', 'joint a: setpoint_watchdog_s = -1'),
    ('joints: [{name: a, set: {controller.kpp: 1}}]\n', "unknown parameter 'controller.kpp'"),
    ('joints: [{name: a, set: {twin.seed: -5}}]\n', r'joint a: set: twin.seed = -5: must be'),
    ('joints: [{name: a, set: [1]}]\n', r'joint a: set = \[1\]: must be a mapping'),
    ('joints: [{name: a, scenario: nope.yaml}]\n',
     r'joint a: scenario = .nope.yaml.: no such file'),
])
def test_a_bad_robot_file_is_refused_with_one_line_naming_what_is_wrong(tmp_path, text, match):
    with pytest.raises(RobotFileError, match=match) as info:
        load_robot(write(tmp_path, text), BOTH)
    assert '\n' not in str(info.value)


def test_a_file_that_is_not_yaml_or_missing_is_refused(tmp_path):
    with pytest.raises(RobotFileError, match='cannot read robot file'):
        load_robot(tmp_path / 'missing.yaml')
    with pytest.raises(RobotFileError, match='robot.yaml: not valid YAML'):
        load_robot(write(tmp_path, 'joints: [\n'))
