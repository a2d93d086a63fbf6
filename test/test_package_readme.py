# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""The README's two commands: the main job and the tests, which CI runs verbatim."""

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _quick_start_commands() -> list[str]:
    text = (ROOT / 'README.md').read_text()
    section = text.split('## Quick start', 1)[1].split('\n## ', 1)[0]
    return re.findall(r'```sh\n(.+?)\n```', section)


def test_first_two_commands_set_up_the_venv_and_run_the_main_job_and_the_tests():
    main_job, tests = _quick_start_commands()[:2]
    for command in (main_job, tests):
        assert command.startswith('python3 -m venv .venv && .venv/bin/pip install ')
        assert ' -e . && ' in command
    assert 'pam-actuator bringup --scenario fig7' in main_job
    assert '--record' in main_job and '--plot' in main_job and '--json' in main_job
    # the tests that start no node process on two workers, then those that do, alone
    assert tests.endswith('.venv/bin/python -m pytest -q -n 2 -m "not process" && '
                          '.venv/bin/python -m pytest -q -m process')


def test_ci_runs_the_readme_test_command_and_fails_on_no_tests():
    tests = _quick_start_commands()[1]
    ci = (ROOT / '.ci' / 'run').read_text()
    assert tests in ci.splitlines()
    assert '"$rc" -eq 5' in ci and 'exit 1' in ci


SCRIPT = ROOT / 'examples' / 'ros2_readme.sh'


def _readme_ros_example() -> list[str]:
    text = (ROOT / 'README.md').read_text()
    blocks = re.findall(r'```sh\n(.+?)\n```', text, re.S)
    (block,) = [b for b in blocks if b.startswith('ros2 launch ')]
    return block.splitlines()


def test_the_readme_ros_example_is_the_scripts():
    """Every line of the README's ros2 block starts a line of examples/ros2_readme.sh, in
    order: what a user copies is what the script runs."""
    lines = [line.strip() for line in SCRIPT.read_text().splitlines()]
    at = 0
    for wanted in _readme_ros_example():
        found = [i for i, line in enumerate(lines) if i >= at and line.startswith(wanted)]
        assert found, f'README line not in {SCRIPT.name} (in order): {wanted}'
        at = found[0] + 1


@pytest.mark.process
@pytest.mark.skipif(shutil.which('ros2') is None or subprocess.run(
    ['ros2', 'pkg', 'prefix', 'pam_actuator'], capture_output=True).returncode != 0
    if shutil.which('ros2') else True,
    reason='needs ROS 2 Jazzy\'s ros2cli and launch (not on the package registries) with '
    'pam_actuator built and sourced (colcon build; source install/setup.bash)')
def test_the_readme_ros_example_runs_with_the_upstream_cli(tmp_path, ros_env):
    done = subprocess.run(['bash', str(SCRIPT)], capture_output=True, text=True, timeout=300,
                          env=dict(ros_env, PAM_ACTUATOR_EXAMPLE_LOG=str(tmp_path / 'l.log')))
    assert done.returncode == 0, done.stdout + done.stderr + (tmp_path / 'l.log').read_text()
    assert 'measured torque' in done.stdout
