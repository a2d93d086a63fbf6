# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""The README's two commands: the main job and the tests, which CI runs verbatim."""

import re
from pathlib import Path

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
    assert tests.endswith('.venv/bin/python -m pytest -q')


def test_ci_runs_the_readme_test_command_and_fails_on_no_tests():
    tests = _quick_start_commands()[1]
    ci = (ROOT / '.ci' / 'run').read_text()
    assert tests in ci.splitlines()
    assert '"$rc" -eq 5' in ci and 'exit 1' in ci
