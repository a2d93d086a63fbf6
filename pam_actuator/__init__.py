"""pam_actuator: torque and variable stiffness control of an antagonistic PAM pair (ROS 2)."""

__version__ = '0.1.0'
