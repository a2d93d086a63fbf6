# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Exceptions shared by the tools (kept apart from ``cli`` so that ``python -m
pam_actuator.cli`` and the console script raise and catch the same classes)."""


class UsageError(ValueError):
    """Bad command-line input that argparse cannot see (exit code 2)."""
