# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""launch/actuator.launch.py: it compiles everywhere; with `launch_ros` (a ROS 2 install; not
on PyPI) it describes the four nodes of one joint with their arguments."""

from __future__ import annotations

import importlib.util
import py_compile
from pathlib import Path

import pytest

LAUNCH_FILE = Path(__file__).resolve().parent.parent / 'launch' / 'actuator.launch.py'


def test_launch_file_compiles(tmp_path):
    py_compile.compile(str(LAUNCH_FILE), cfile=str(tmp_path / 'launch.pyc'), doraise=True)


def test_launch_file_is_installed_by_setup():
    setup = (LAUNCH_FILE.parent.parent / 'setup.py').read_text()
    assert "'share/' + PACKAGE + '/launch', sorted(glob('launch/*.launch.py'))" in setup


def test_launch_description_has_the_suite():
    pytest.importorskip('launch')
    pytest.importorskip('launch_ros')
    from launch.actions import DeclareLaunchArgument
    from launch_ros.actions import Node

    spec = importlib.util.spec_from_file_location('actuator_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    arguments = {e.name for e in description.entities if isinstance(e, DeclareLaunchArgument)}
    assert arguments == {'namespace', 'params_file', 'nodes_params_file', 'controller',
                         'lockstep', 'auto_enable'}
    nodes = [e for e in description.entities if isinstance(e, Node)]
    assert sorted(n.node_executable for n in nodes) == [
        'allocator', 'force_controller', 'force_controller', 'hardware_interface']
