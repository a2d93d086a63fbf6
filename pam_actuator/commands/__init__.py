# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Subcommands of ``pam-actuator``: one module each, with ``add_parser`` and ``run``."""
