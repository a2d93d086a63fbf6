# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""The math core of pam_actuator: numpy/scipy only, no ROS imports.

Modules: :mod:`.model` (eq. 1-15), :mod:`.geometry` (eq. 3-6), :mod:`.allocator` (eq. 16-20),
:mod:`.filters` and :mod:`.controllers` (eq. 21-31), :mod:`.twin` and :mod:`.faults` (the
simulated module, fault injection and detection), :mod:`.scenarios`, :mod:`.metrics`,
:mod:`.experiment` (the offline loop), :mod:`.tuning` (Ziegler-Nichols-like gains),
:mod:`.identification` and :mod:`.excitation` (section III), :mod:`.params` (the parameter
spec), :mod:`.mas40` (physically grounded default constants).
"""
