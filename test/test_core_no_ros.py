# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""The core imports no ROS: neither at run time (fresh interpreter) nor in its sources."""

from __future__ import annotations

import ast
import json
import pkgutil
import subprocess
import sys
from pathlib import Path

import pam_actuator.core

CORE = Path(pam_actuator.core.__file__).resolve().parent


def is_ros(module: str) -> bool:
    """Tell whether a module is ROS: rclpy, rosidl*, rcl*, message/service/interface packages."""
    top = module.split('.')[0]
    return (top in ('rclpy', 'rcl', 'rmw', 'launch', 'launch_ros', 'rosbag2_py',
                    'ament_index_python')
            or top.startswith(('rosidl', 'rcl_', 'rmw_'))
            or top.endswith(('_msgs', '_srvs', '_interfaces')))


def core_modules() -> list[str]:
    """Every module of pam_actuator.core, found on disk (new modules are included)."""
    names = ['pam_actuator.core']
    for info in pkgutil.walk_packages([str(CORE)], prefix='pam_actuator.core.'):
        names.append(info.name)
    return names


def test_the_walk_finds_the_core_modules():
    names = core_modules()
    for expected in ('model', 'geometry', 'allocator', 'filters', 'controllers', 'twin',
                     'scenarios', 'metrics', 'experiment', 'params'):
        assert f'pam_actuator.core.{expected}' in names


def test_importing_the_core_loads_no_ros_module():
    code = ('import importlib, json, sys\n'
            f'for name in {core_modules()!r}:\n'
            '    importlib.import_module(name)\n'
            'print(json.dumps(sorted(sys.modules)))\n')
    p = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    loaded = json.loads(p.stdout.strip().splitlines()[-1])
    assert 'pam_actuator.core.model' in loaded
    ros = [m for m in loaded if is_ros(m)]
    assert not ros, ros
    # the core must not pull in the ROS shell of the package either
    assert not [m for m in loaded if m.startswith(('pam_actuator.nodes', 'pam_actuator.tools'))]


def test_is_ros_recognises_ros_modules():
    for name in ('rclpy', 'rclpy.node', 'std_msgs.msg', 'rosidl_runtime_py', 'std_srvs.srv',
                 'rcl_interfaces.msg', 'sensor_msgs'):
        assert is_ros(name), name
    for name in ('numpy', 'scipy.signal', 'yaml', 'pam_actuator.core.model'):
        assert not is_ros(name), name


def test_core_sources_import_no_ros():
    offenders = []
    for path in sorted(CORE.rglob('*.py')):
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level > 0:
                    # relative imports must stay inside the core
                    if node.level > 1:
                        offenders.append(f'{path.name}:{node.lineno}: from {"." * node.level}')
                    continue
                names = [node.module or '']
            elif (isinstance(node, ast.Call) and getattr(node.func, 'attr', '') == 'import_module'
                  and node.args and isinstance(node.args[0], ast.Constant)):
                names = [str(node.args[0].value)]
            else:
                continue
            for name in names:
                if is_ros(name) or name.startswith(('pam_actuator.nodes', 'pam_actuator.tools')):
                    offenders.append(f'{path.name}:{node.lineno}: {name}')
    assert not offenders, offenders
