# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""ROS helpers shared by the tools: namespaces, setpoint QoS, a context, stop signals."""

from __future__ import annotations

import importlib
import re
import signal
import threading
from contextlib import contextmanager
from typing import Iterator, Sequence

from ..errors import UsageError

__all__ = ['normalize_namespace', 'full_topic', 'message_class', 'setpoint_qos', 'ros_context',
           'StopSignal']

_NAMESPACE_RE = re.compile(r'^(/[A-Za-z_][A-Za-z0-9_]*)*$')


def normalize_namespace(namespace: str | None) -> str:
    """``'knee'``, ``'/knee/'`` -> ``'/knee'``; ``None`` or ``''`` -> ``'/'``.

    Raises
    ------
    pam_actuator.errors.UsageError
        If ``namespace`` is not a valid ROS 2 namespace.
    """
    text = (namespace or '').strip()
    if not text or text == '/':
        return '/'
    if not text.startswith('/'):
        text = '/' + text
    text = text.rstrip('/')
    if not _NAMESPACE_RE.match(text):
        raise UsageError(f'--namespace {namespace!r}: must be a ROS 2 namespace such as /knee or '
                         '/leg/knee (parts of letters, digits and _, not starting with a digit)')
    return text


def full_topic(namespace: str, name: str) -> str:
    """The absolute name of the relative topic ``name`` in ``namespace``."""
    if name.startswith('/'):
        return name
    return f'{namespace.rstrip("/")}/{name}'


def message_class(type_string: str):
    """The rclpy message class of a ROS type string such as ``'std_msgs/msg/Float64'``."""
    package, kind, name = type_string.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def setpoint_qos():
    """The setpoints' QoS, the suite's latched profile (:func:`~pam_actuator.nodes.common.
    qos_latched`): a late subscriber still gets the setpoint in force."""
    from ..nodes.common import qos_latched

    return qos_latched()


@contextmanager
def ros_context() -> Iterator[object]:
    """A private rclpy context without rclpy's signal handlers (the tools install their own,
    so that Ctrl-C and SIGTERM end the work in order: a bag is closed, children are stopped)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


class StopSignal:
    """SIGINT and SIGTERM set an event instead of raising, while in a ``with`` block.

    Outside the main thread (a test running a tool in a thread) no handler can be installed;
    then only :meth:`set` stops the work.
    """

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signal_number: int | None = None
        self._previous: dict[int, object] = {}

    def __enter__(self) -> 'StopSignal':
        if threading.current_thread() is threading.main_thread():
            for number in (signal.SIGINT, signal.SIGTERM):
                self._previous[number] = signal.signal(number, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for number, handler in self._previous.items():
            signal.signal(number, handler)
        self._previous.clear()

    def _handle(self, number, frame) -> None:
        self.signal_number = number
        self.event.set()

    def set(self) -> None:
        """Ask the work to stop."""
        self.event.set()

    def is_set(self) -> bool:
        """True once a stop was asked for."""
        return self.event.is_set()

    def wait(self, timeout_s: float) -> bool:
        """Sleep up to ``timeout_s`` (s) or until a stop is asked; True if asked."""
        return self.event.wait(timeout_s)


#: How long the namespace probe listens for a suite that is already up, s: a node on this host
#: is usually discovered within the middleware's initial announcements (0.1 s apart), but when
#: those are missed it is found only at the next periodic one, which Fast DDS sends every 3 s
#: (probes of a running hardware interface were seen to take 0.5-3.3 s, and one of 3 s missed
#: it): a period and a margin.
PROBE_WAIT_S = 4.0


def suite_nodes_in(namespace: str | Sequence[str], wait_s: float = PROBE_WAIT_S) -> list[str]:
    """The nodes of a joint's suite (:data:`pam_actuator.topics.NODE_NAMES`, and the robot
    interface) already on the graph in ``namespace`` (one, or several at once), found by
    listening for up to ``wait_s`` (less once one is seen).

    Runs in a child interpreter (:func:`namespace_in_use`), so that the caller has no DDS
    thread when it starts the suite's processes.
    """
    import time

    import rclpy
    from rclpy.context import Context

    from ..topics import NODE_NAMES

    names = set(NODE_NAMES.values()) | {'robot_interface'}
    spaces = {ns.rstrip('/') or '/' for ns in ([namespace] if isinstance(namespace, str)
                                               else namespace)}
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('pam_namespace_probe', context=ctx)
    try:
        end = time.monotonic() + wait_s
        while True:
            found = sorted(f'{space.rstrip("/")}/{n}' for n, space in
                           node.get_node_names_and_namespaces()
                           if n in names and (space.rstrip('/') or '/') in spaces)
            if found or time.monotonic() >= end:
                return found
            time.sleep(0.05)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def namespace_in_use(namespace: str | Sequence[str], wait_s: float = PROBE_WAIT_S) -> list[str]:
    """:func:`suite_nodes_in` (one namespace or several, in one probe), in a child
    interpreter; [] when the probe cannot run."""
    import subprocess
    import sys

    spaces = [namespace] if isinstance(namespace, str) else list(namespace)
    code = ('import sys\nfrom pam_actuator.tools.rosutil import suite_nodes_in\n'
            'print("\\n".join(suite_nodes_in(sys.argv[2:], float(sys.argv[1]))))\n')
    try:
        out = subprocess.run([sys.executable, '-c', code, str(wait_s), *spaces],
                             capture_output=True, text=True, timeout=wait_s + 60.0,
                             stdin=subprocess.DEVNULL)
    except (OSError, subprocess.TimeoutExpired):
        return []
    return [line for line in out.stdout.splitlines() if line.startswith('/')]
