# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Shared fixtures of the pam_actuator test suite.

The fixtures build the core's objects from the one parameter spec, so that tests exercise the
defaults a user gets.  Hypothesis runs with the ``pam`` profile: no deadline (this machine is
shared and loaded; a deadline would make timing, not behaviour, fail a test) and a bounded number
of examples so that the whole suite stays within its time budget.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings as hypothesis_settings

from pam_actuator.core.allocator import Allocator
from pam_actuator.core.geometry import Geometry
from pam_actuator.core.mas40 import mas40_params
from pam_actuator.core.model import MuscleModel
from pam_actuator.core.params import Settings

hypothesis_settings.register_profile(
    'pam', deadline=None, max_examples=150, derandomize=False,
    suppress_health_check=[HealthCheck.too_slow])
#: A longer search for a quiet machine: HYPOTHESIS_PROFILE=thorough.
hypothesis_settings.register_profile(
    'thorough', deadline=None, max_examples=3000,
    suppress_health_check=[HealthCheck.too_slow])
hypothesis_settings.load_profile(os.environ.get('HYPOTHESIS_PROFILE', 'pam'))

#: The repository root (the folder holding package.xml).
REPO_ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope='session')
def repo_root() -> Path:
    """Return the repository root."""
    return REPO_ROOT


@pytest.fixture(scope='session')
def venv_bin() -> Path:
    """Return the folder of the running interpreter's console scripts (the venv's bin/)."""
    return Path(sys.executable).parent


@pytest.fixture
def default_settings() -> Settings:
    """Build settings with every parameter at its spec default."""
    return Settings()


@pytest.fixture(scope='session')
def nominal_model() -> MuscleModel:
    """Build the controller's model of a MAS-40 muscle (smoothed sign, the spec's v_s and zeta)."""
    s = Settings()
    return MuscleModel(mas40_params(), s['model.friction_smoothing_mps'], s['model.zeta_pa'])


@pytest.fixture(scope='session')
def geometry() -> Geometry:
    """Build the module's default pulley and muscle lengths."""
    return Geometry.from_settings(Settings())


@pytest.fixture(scope='session')
def allocator() -> Allocator:
    """Build the allocator with every default (controller model, limits)."""
    return Allocator.from_settings(Settings())
