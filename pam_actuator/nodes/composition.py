# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""One joint's four nodes in one process, on one executor (``bringup --composed``).

The same node classes as the three executables (``hardware_interface``,
``force_controller_a``/``_b``, ``allocator``, with those names), with the same topics, so
that the rest of the graph (setpoints, recorder, ``ros2 param``, the lifecycle services) does
not see a difference; what changes is that a sample and its answers stay in one process and
one executor.  The bench measured its sensor-to-command latency at 0.3-0.6 of the bare
transport floor, against 0.45-0.74 for separate processes (README "Performance").

Command line: ``python -m pam_actuator.nodes.composition --ros-args ...``, with the params
files of the suite, which apply to every node (``/**``) or to one (a section named
``/**/force_controller_a``, ...), and remaps by node (``-r allocator:force_references:=...``).
The process takes its ``executor`` and ``realtime_priority`` from the hardware interface's
parameters.  A kill of this process is a kill of the whole joint: the driver's own firmware
watchdog is then what vents (README "Safety").
"""

from __future__ import annotations

import sys

from .common import run_nodes

__all__ = ['main', 'NODE_NAMES']

#: The nodes of the composition, in start order (the hardware interface closes last).
NODE_NAMES = ('hardware_interface', 'force_controller_a', 'force_controller_b', 'allocator')


def _nodes(args: list[str]) -> list:
    from .allocator import AllocatorNode
    from .force_controller import ForceControllerNode
    from .hardware_interface import HardwareInterface

    from rclpy.parameter import Parameter

    # the node name says the muscle: constructor overrides win over the params files
    return [HardwareInterface(),
            *(ForceControllerNode(f'force_controller_{m}',
                                  parameter_overrides=[Parameter('muscle', value=m)])
              for m in 'ab'),
            AllocatorNode()]


def main(argv: list[str] | None = None) -> int:
    """``python -m pam_actuator.nodes.composition --ros-args ...``."""
    return run_nodes('composition', _nodes, argv)


if __name__ == '__main__':
    sys.exit(main())
