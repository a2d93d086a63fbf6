# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""One joint's four nodes in one process, on one single-threaded executor.

The same node classes as the console scripts (``hardware_interface``, two ``force_controller``
and ``allocator``), built in one rclpy context: messages between them still go through the
middleware, but no process boundary and no scheduler wake-up of another process sits between
a sample and its answer.  The bench runs this next to the separate processes to show what the
composition changes.

Usage (the global ``--ros-args`` go to every node: namespace, params file, ``-p``)::

    python -m pam_actuator.bench.composed --ros-args -r __ns:=/knee
        --params-file config/pam_actuator.yaml -p controller.rate_hz:=1000.0

(one command line).
"""

from __future__ import annotations

import sys

__all__ = ['main']


def main(argv: list[str] | None = None) -> int:
    """Spin the four nodes until SIGINT/SIGTERM; the hardware interface closes last."""
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from ..nodes.allocator import AllocatorNode
    from ..nodes.force_controller import ForceControllerNode
    from ..nodes.hardware_interface import HardwareInterface

    args = [sys.argv[0]] + list(sys.argv[1:] if argv is None else argv)
    rclpy.init(args=args)
    nodes = []
    try:
        nodes.append(HardwareInterface(cli_args=['--ros-args', '-p', 'auto_enable:=true']))
        for m in 'ab':
            nodes.append(ForceControllerNode(f'force_controller_{m}',
                                             cli_args=['--ros-args', '-p', f'muscle:={m}']))
        nodes.append(AllocatorNode())
        executor = SingleThreadedExecutor()
        for node in nodes:
            executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise
    finally:
        for node in reversed(nodes):
            close = getattr(node, 'close', None)
            if close is not None:
                close()                    # the hardware interface writes its safe state
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
