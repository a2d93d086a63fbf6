# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Benchmarks of pam_actuator: the cost of the core's step functions, the offline loop's speed,
and (with ROS) the node suite's latency against the transport's floor.

:mod:`.core` needs numpy only; :mod:`.ros` starts nodes as separate processes.  The
``pam-actuator bench`` subcommand runs both and prints one table.
"""
