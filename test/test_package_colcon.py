# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""A real ``colcon build`` of the package gives the ament layout; package.xml names its deps."""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from pam_actuator.sim.scenarios import load_scenario

REPO = Path(__file__).resolve().parent.parent
PACKAGE = 'pam_actuator'
EXECUTABLES = ('hardware_interface', 'force_controller', 'allocator', 'pam-actuator')
#: What a colcon build must not see: the venv, build products, caches.
NOT_SOURCES = ('.venv', 'build', 'install', 'log', '.git', '__pycache__', 'out', '.pytest_cache',
               '.hypothesis', '*.egg-info')
#: rosdep keys of the Python packages the code imports (import name -> key).
ROSDEP_KEYS = {'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'yaml': 'python3-yaml',
               'matplotlib': 'python3-matplotlib', 'tqdm': 'python3-tqdm',
               'rosbags': 'python3-rosbags-pip', 'mcap': 'python3-mcap-pip',
               'pytest': 'python3-pytest', 'serial': 'python3-serial',
               'cobs': 'python3-cobs-pip', 'crc': 'python3-crc-pip',
               'ruamel': 'python3-ruamel.yaml',
               'hypothesis': 'python3-hypothesis'}
#: ROS packages that are imported by their package name.
ROS_PREFIXES = ('rclpy', 'rcl_interfaces', 'builtin_interfaces', 'lifecycle_msgs')


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory, venv_bin):
    """Build a copy of the package with colcon into a temporary folder; its install/ prefix."""
    colcon = venv_bin / 'colcon'
    if not colcon.exists():
        pytest.fail(f'{colcon} not found: install requirements-dev.txt')
    base = tmp_path_factory.mktemp('colcon')
    src = base / 'src' / PACKAGE
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(*NOT_SOURCES))
    env = dict(os.environ, PATH=f'{venv_bin}{os.pathsep}{os.environ.get("PATH", "")}',
               AMENT_PREFIX_PATH=str(venv_bin.parent))
    p = subprocess.run([str(colcon), '--log-base', str(base / 'log'), 'build',
                        '--base-paths', str(base / 'src'), '--build-base', str(base / 'build'),
                        '--install-base', str(base / 'install')],
                       cwd=base, env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    return base / 'install' / PACKAGE


def site_packages(prefix: Path) -> Path:
    """Return the install prefix's site-packages folder."""
    found = sorted(prefix.glob('lib/python3*/site-packages'))
    assert found, f'no site-packages under {prefix}'
    return found[0]


def test_ament_layout(colcon_install):
    for name in EXECUTABLES:
        exe = colcon_install / 'lib' / PACKAGE / name
        assert exe.is_file() and os.access(exe, os.X_OK), exe
    marker = colcon_install / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    assert marker.is_file()
    share = colcon_install / 'share' / PACKAGE
    assert (share / 'package.xml').read_text() == (REPO / 'package.xml').read_text()
    configs = sorted(p.name for p in (share / 'config').glob('*.yaml'))
    assert configs == sorted(p.name for p in (REPO / 'config').glob('*.yaml'))
    assert 'pam_actuator.yaml' in configs
    scenarios = sorted(p.name for p in (share / 'scenarios').glob('*.yaml'))
    assert scenarios == sorted(p.name for p in (REPO / 'scenarios').glob('*.yaml'))
    assert (site_packages(colcon_install) / PACKAGE / 'core' / 'model.py').is_file()


def test_installed_executable_runs(colcon_install, tmp_path, venv_bin):
    # As after sourcing install/setup.bash: the install prefix first on the paths.
    sp = site_packages(colcon_install)
    env = dict(os.environ, PYTHONPATH=str(sp),
               AMENT_PREFIX_PATH=f'{colcon_install}{os.pathsep}{venv_bin.parent}')
    where = subprocess.run([sys.executable, '-c',
                            'import pam_actuator; print(pam_actuator.__file__)'],
                           env=env, capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert Path(where.stdout.strip()).is_relative_to(colcon_install), where.stdout + where.stderr
    out_json = tmp_path / 'm.json'
    p = subprocess.run([str(colcon_install / 'lib' / PACKAGE / 'pam-actuator'), 'experiment',
                        'torque_0p5hz', '--quiet', '--json', str(out_json)],
                       env=env, capture_output=True, text=True, timeout=180, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert 'torque_nrmse' in p.stdout and out_json.is_file()
    # the installed scenario files are usable as they are
    for path in (colcon_install / 'share' / PACKAGE / 'scenarios').glob('*.yaml'):
        assert load_scenario(path).duration_s > 0.0


def package_xml() -> ET.Element:
    """Parse package.xml (raises on malformed XML)."""
    return ET.parse(REPO / 'package.xml').getroot()


def test_package_xml_is_format_3_and_complete():
    root = package_xml()
    assert root.tag == 'package' and root.get('format') == '3'
    assert root.findtext('name') == PACKAGE
    for tag in ('version', 'description', 'maintainer', 'license'):
        assert (root.findtext(tag) or '').strip(), tag
    assert root.find('maintainer').get('email')
    assert root.findtext('export/build_type') == 'ament_python'
    setup_text = (REPO / 'setup.py').read_text()
    assert f"version='{root.findtext('version')}'" in setup_text


def imported_top_levels(folder: Path) -> dict[str, str]:
    """Top-level names imported by the .py files under ``folder`` -> one file that does."""
    out: dict[str, str] = {}
    for path in sorted(folder.rglob('*.py')):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                out.setdefault(name.split('.')[0], str(path.relative_to(REPO)))
    return out


def required_key(top: str) -> str | None:
    """Return the package.xml dependency of an import (None: standard library, ourselves)."""
    if top in sys.stdlib_module_names or top in (PACKAGE, '__future__'):
        return None
    if top in ROSDEP_KEYS:
        return ROSDEP_KEYS[top]
    if top.endswith(('_msgs', '_srvs', '_interfaces')) or top in ROS_PREFIXES:
        return top
    raise AssertionError(f'import {top!r}: no rosdep key known; add it to ROSDEP_KEYS and to '
                         'package.xml')


def test_package_xml_names_every_runtime_import():
    root = package_xml()
    runtime = {e.text.strip() for tag in ('exec_depend', 'depend')
               for e in root.findall(tag)}
    missing = {}
    for top, where in imported_top_levels(REPO / PACKAGE).items():
        key = required_key(top)
        if key is not None and key not in runtime:
            missing[key] = where
    assert not missing, f'package.xml lacks exec_depend for {missing}'


def test_package_xml_names_the_test_imports():
    root = package_xml()
    declared = {e.text.strip() for tag in ('test_depend', 'exec_depend', 'depend')
                for e in root.findall(tag)}
    for top in ('pytest', 'hypothesis'):
        assert ROSDEP_KEYS[top] in declared


def test_required_key_maps_imports():
    assert required_key('os') is None and required_key(PACKAGE) is None
    assert required_key('std_msgs') == 'std_msgs' and required_key('numpy') == 'python3-numpy'
    with pytest.raises(AssertionError, match="import 'pandas'"):
        required_key('pandas')
