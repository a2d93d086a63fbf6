# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""pam_actuator: torque and variable stiffness control of an antagonistic PAM pair (ROS 2)."""

__version__ = '0.1.0'
