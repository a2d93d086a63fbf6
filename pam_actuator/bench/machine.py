# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""A description of the machine a benchmark ran on (absolute times mean little without it)."""

from __future__ import annotations

import os
import platform
import sys

__all__ = ['describe_machine']


def _cpu_model() -> str:
    try:
        with open('/proc/cpuinfo', encoding='utf-8') as f:
            for line in f:
                if line.startswith('model name'):
                    return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or 'unknown'


def _load_average() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


def describe_machine() -> dict:
    """nproc, CPU model, Python version and load average at the time of the call."""
    return {
        'nproc': os.cpu_count(),
        'cpu_model': _cpu_model(),
        'python': platform.python_version(),
        'implementation': sys.implementation.name,
        'platform': platform.platform(),
        'load_average_1_5_15': _load_average(),
    }
