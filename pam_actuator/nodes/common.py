# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""What the three nodes share: QoS per topic class, stamps, diagnostics, ``main``.

The suite's QoS profiles are defined here once; the nodes, the tools and the benchmarks take
them from here (docs/nodes.md, "Topics and QoS", has the table):

* samples (``joint_states``, ``muscle_states``, ``muscle_pressures``, ``stiffness_estimate``,
  ``twin/*``): reliable, volatile, keep last 10.  Reliable because in lockstep a lost sample
  stalls the loop until the patience runs out; a depth of 10 rides out a slow subscriber.
* ``force_references``: reliable, transient local, keep last 1, so that a force controller that
  matched the allocator a moment late still gets the reference of the first sample.  The
  controllers' subscriptions keep 10 (as they do of ``hardware_state``): a stray publisher's
  refused messages must not push the real one out unread.
* setpoints (``torque_reference``, ``stiffness_reference``) and ``hardware_state``: reliable,
  transient local, keep last 1: a late joiner gets the last setpoint and the present state.
* pressure commands: reliable, volatile, keep last 10: only the newest command is used, but a
  burst from another publisher on the topic must not push the real answer out unread.
* ``diagnostics``: reliable, volatile, keep last 10 (what diagnostic_aggregator expects).
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any, Callable, Iterable, NoReturn

from ..core.params import ParameterError

__all__ = ['qos_sample', 'qos_latched', 'qos_command', 'qos_diagnostics', 'is_latched', 'heard',
           'ClockNs', 'stamp_ns', 'to_time_msg', 'all_finite', 'Throttle', 'status',
           'make_executor', 'set_realtime_priority', 'run_node', 'run_nodes', 'end_process',
           'shutting_down', 'spin_once_paced', 'SPIN_WAIT_S', 'guard_services']


def _qos(depth: int, latched: bool):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


def qos_sample():
    """Sensor samples and everything stamped with them: reliable, volatile, depth 10."""
    return _qos(10, False)


def qos_latched(depth: int = 1):
    """Setpoints, force references and the hardware state: reliable, transient local, depth 1.

    A late joiner gets the last message.  ``depth`` (unread messages a subscription keeps) is
    more than 1 only for a watcher that must see each transition of ``hardware_state``
    (bringup: an ``enabled`` followed at once by ``fault``).
    """
    return _qos(depth, True)


def qos_setpoint_input():
    """The allocator's setpoint subscriptions: reliable, volatile, depth 10.

    Volatile, so that ``ros2 topic pub``'s default publisher (reliable, volatile) matches as a
    latched one (``pam-actuator setpoint``, bringup's player) does; a setpoint published before
    the allocator started is not replayed to it, as command topics behave in ros2_control and
    Nav2.  A publisher waits for the allocator to match before it publishes.
    """
    return _qos(10, False)


def qos_command():
    """Pressure commands: reliable, volatile, depth 10."""
    return _qos(10, False)


def qos_diagnostics():
    """diagnostics: reliable, volatile, depth 10."""
    return _qos(10, False)


def is_latched(profile) -> bool:
    """True if ``profile`` (an rclpy QoSProfile) keeps the last message for late joiners, as
    :func:`qos_latched` does (transient local)."""
    from rclpy.qos import DurabilityPolicy, QoSProfile

    return (isinstance(profile, QoSProfile)
            and profile.durability == DurabilityPolicy.TRANSIENT_LOCAL)


def heard(publisher) -> bool:
    """True if a message published now on ``publisher`` (a volatile topic's) reaches anyone.

    The middleware drops a volatile message that no subscription matches, so a message
    nobody would get need not be computed, built or handed to the middleware: a topic that
    only a recorder or a user reads (``valve_commands``, ``twin/*``, ``stiffness_estimate``)
    costs nothing while nobody subscribes, and is published in full from the moment someone
    does (the count is the middleware's matched subscriptions, plus those in the process
    with :mod:`pam_actuator.nodes.local`).  Not for a latched topic: a late joiner must
    get its last message.
    """
    return publisher.get_subscription_count() > 0


class ClockNs:
    """``clock.now().nanoseconds`` of a node's ROS clock, without building a ``Time``.

    While ROS time is not active (no ``use_sim_time``) rcl's ROS clock is the system clock
    (``CLOCK_REALTIME``, which :func:`time.time_ns` reads); while it is (lockstep), the clock's
    own ``now()``.  A jump callback on the clock's change keeps which of the two applies.
    rclpy's ``now()`` costs about 2 us (a ``Time`` built per call), ``time.time_ns()`` about
    0.05 us; a composed joint asks it about ten times per control period.

    Parameters
    ----------
    clock : rclpy.clock.ROSClock
        ``node.get_clock()``.
    """

    def __init__(self, clock) -> None:
        from rclpy.clock import JumpThreshold

        self._clock = clock
        self._ros_time = bool(clock.ros_time_is_active)
        #: Kept: the callback lives as long as its handle.
        self._jump = clock.create_jump_callback(
            JumpThreshold(min_forward=None, min_backward=None, on_clock_change=True),
            post_callback=self._changed)

    def _changed(self, jump) -> None:
        """ROS time was activated or deactivated."""
        self._ros_time = bool(self._clock.ros_time_is_active)

    def __call__(self) -> int:
        """The clock's present time, ns."""
        if self._ros_time:
            return self._clock.now().nanoseconds
        return time.time_ns()


def stamp_ns(stamp) -> int:
    """A builtin_interfaces/Time as integer nanoseconds (exact, for matching)."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def to_time_msg(ns: int):
    """Integer nanoseconds as a builtin_interfaces/Time."""
    from builtin_interfaces.msg import Time

    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def all_finite(values: Iterable[float]) -> bool:
    """True if every value is a finite number."""
    try:
        return all(math.isfinite(v) for v in values)
    except TypeError:
        return False


class StampMatcher:
    """Join the parts of one hardware sample by their header stamp.

    A sample is complete when ``parts`` different parts with the same stamp are in.  Each stamp
    is completed at most once and in order: parts of a stamp at or before the last completed
    one are ignored, and only the ``keep`` newest stamps are held while their parts arrive.
    In lockstep this makes the answers deterministic, whatever order the topics arrive in.
    """

    def __init__(self, parts: int, keep: int = 32) -> None:
        from collections import OrderedDict

        self.parts = parts
        self.keep = keep
        self.answered_ns = -1
        self._pending: OrderedDict[int, dict] = OrderedDict()

    def is_old(self, ns: int) -> bool:
        """True if stamp ``ns`` (ns) is at or before the last completed one."""
        return ns <= self.answered_ns

    def add(self, ns: int, part: str, values: Any) -> dict | None:
        """Add one part; the sample's parts by name once it is complete, else None."""
        if ns <= self.answered_ns:
            return None
        entry = self._pending.setdefault(ns, {})
        entry[part] = values
        while len(self._pending) > self.keep:
            self._pending.popitem(last=False)
        if len(entry) < self.parts:
            return None
        for old in [k for k in self._pending if k <= ns]:
            del self._pending[old]
        self.answered_ns = ns
        return entry

    def clear(self) -> None:
        """Drop the parts of incomplete samples (the last completed stamp is kept)."""
        self._pending.clear()


class Throttle:
    """Let a message through at most once per ``period_s`` of monotonic time."""

    def __init__(self, period_s: float = 1.0) -> None:
        import time

        self._clock = time.monotonic
        self.period_s = period_s
        self._next: dict[str, float] = {}

    def __call__(self, key: str = '') -> bool:
        """True if ``key`` may be reported now."""
        now = self._clock()
        if now >= self._next.get(key, -math.inf):
            self._next[key] = now + self.period_s
            return True
        return False


def report_callback_fault(node, where: str, e: Exception, throttle: Throttle) -> bool:
    """Log an exception a callback caught (``where``: which), at most once per ``throttle``
    period; True if it counts as a fault.

    Not when the node's context is shutting down: a publish or a log that races the stop of
    a process (SIGINT to every node of a launch at once) fails with "publisher's context is
    invalid", and that is the stop, not a fault; it is dropped without a line, since the log
    itself can no longer reach ``rosout``.
    """
    if not node.context.ok() or ('context' in str(e) and 'invalid' in str(e)):
        return False
    if throttle('callback'):
        node.get_logger().error(f'{where}: {type(e).__name__}: {e}')
    return True


def guard_services(node, throttle: Throttle | None = None) -> int:
    """Make every service of ``node`` answer whatever the request: an exception out of a
    callback (rclpy's own lifecycle and parameter services included: ``~/change_state`` with
    an id no transition has raised "Transition is not registered" out of the executor and
    ended the process) is logged in one throttled line naming the service and answered
    with ``success = False`` where the response has it.  Call it once, after the node has
    made its services; returns how many it guards."""
    throttle = throttle or Throttle(1.0)
    guarded = 0
    for srv in list(node.services):
        inner = srv.callback
        if getattr(inner, 'guarded', False):
            continue

        def callback(request, response, inner=inner, srv=srv):
            try:
                return inner(request, response)
            except Exception as e:                  # noqa: BLE001 - a request never kills
                if throttle(srv.srv_name) and node.context.ok():
                    node.get_logger().warning(
                        f'{srv.srv_name}: request refused: {type(e).__name__}: {e}')
                answer = srv.srv_type.Response()
                if hasattr(answer, 'success'):
                    answer.success = False
                return answer
        callback.guarded = True
        srv.callback = callback
        guarded += 1
    return guarded


def status(name: str, hardware_id: str, level: int, message: str, values: dict[str, Any]):
    """One diagnostic_msgs/DiagnosticStatus; values are formatted as text."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    def text(v: Any) -> str:
        if isinstance(v, float):
            return f'{v:.6g}'
        if isinstance(v, bool):
            return 'true' if v else 'false'
        return str(v)

    return DiagnosticStatus(level=bytes([level]), name=name, message=message,
                            hardware_id=hardware_id,
                            values=[KeyValue(key=k, value=text(v)) for k, v in values.items()])


def shutting_down(rclpy, wait_s: float = 0.5) -> bool:
    """True if the default context shuts down within ``wait_s``.

    For an exception out of spin: after SIGINT/SIGTERM rclpy may fail inside it (RCLError
    "context is not valid", or a pybind RuntimeError from a take that raced the shutdown),
    and the context can still read as ok for a moment, while its signal handler's shutdown
    has not run yet.
    """
    import time

    end = time.monotonic() + wait_s
    while rclpy.ok():
        if time.monotonic() >= end:
            return False
        time.sleep(0.01)
    return True


def make_executor(kind: str, context=None):
    """The executor that spins a node: ``events`` or ``single``.

    ``events`` is rclpy's EventsExecutor (``rclpy.experimental``): the middleware's events are
    queued and dispatched in C++, where the SingleThreadedExecutor (``single``) rebuilds a wait
    set of every entity in Python before each callback.  Spin it with :func:`spin_until_shutdown`
    (its ``spin()`` can stop dispatching timers in rclpy 7.1; ``spin_once`` does not).  It does
    not take raw (serialized) subscriptions.
    """
    if kind == 'events':
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    if kind == 'single':
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)
    raise ParameterError(f'executor = {kind!r}: must be one of events, single')


#: The longest the spin loop waits for the middleware at a time, s.
SPIN_WAIT_S = 0.1


def spin_once_paced(executor, bus=None, paced=(), longest_s: float = SPIN_WAIT_S) -> None:
    """One turn of the spin loop: the middleware's next event (waiting at most until the
    earliest deadline of the ``paced`` nodes, and ``longest_s``), then the ticks that are due.

    ``paced``: nodes with a loop on absolute deadlines (``loop_timeout_s(longest_s)`` -> s or
    ``None``, ``run_due()``; the hardware interface's ``loop_pacing: deadline``).  With a
    :class:`~pam_actuator.nodes.local.LocalBus`, what the callbacks and ticks published is
    delivered to the process's own subscribers before the next wait.
    """
    wait = longest_s
    for node in paced:
        t = node.loop_timeout_s(wait)
        if t is not None:
            wait = min(wait, t)
    if bus is None:
        executor.spin_once(timeout_sec=wait)
    else:
        bus.spin_once(executor, wait)
    for node in paced:
        node.run_due()
    if bus is not None and paced:
        bus.drain()                     # what the tick published reaches the process at once


def spin_until_shutdown(executor, context, bus=None, paced=()) -> None:
    """Dispatch callbacks until the context shuts down (SIGINT, SIGTERM, rclpy.shutdown):
    :func:`spin_once_paced` over and over."""
    paced = list(paced)
    while context.ok():
        spin_once_paced(executor, bus, paced)


def set_realtime_priority(priority: int) -> str:
    """Run every thread of this process under SCHED_FIFO at ``priority`` (1-98; 0: leave the
    scheduling as it is).  Threads started later inherit it from the thread that starts them.

    Returns
    -------
    str
        ``''`` on success (or for 0), else why it was not applied (the caller warns and goes on
        at normal priority).
    """
    import os

    if priority <= 0:
        return ''
    if not hasattr(os, 'sched_setscheduler'):
        return 'SCHED_FIFO is not available on this system'
    param = os.sched_param(priority)
    try:
        for tid in os.listdir('/proc/self/task'):
            try:
                os.sched_setscheduler(int(tid), os.SCHED_FIFO, param)
            except ProcessLookupError:                 # a thread that has just ended
                pass
    except PermissionError:
        return ('permission denied: needs root, CAP_SYS_NICE or an rtprio limit of at least '
                f'{priority} (ulimit -r; /etc/security/limits.conf)')
    except OSError as e:
        return str(e)
    return ''


def _process_settings(node) -> None:
    """``realtime_priority`` (wall-clock runs only) and a frozen start-up heap, logged."""
    import gc

    # The start-up heap (numpy, scipy, rclpy, message classes) is never scanned again by
    # the cyclic collector: a full collection over it took 35-140 ms in these processes,
    # i.e. dozens of control periods.
    gc.collect()
    gc.freeze()
    if not node.has_parameter('realtime_priority'):
        return
    priority = node.get_parameter('realtime_priority').value
    simulated = (getattr(node, 'lockstep', False)
                 or node.get_parameter('use_sim_time').value)
    if priority <= 0 or simulated:
        return                     # lockstep runs as fast as it can: never at a real-time priority
    why = set_realtime_priority(priority)
    if why:
        node.get_logger().warning(f'realtime_priority {priority} not applied ({why}); running '
                                  'at normal priority, where a loaded machine can delay the '
                                  'loop by several control periods')
    else:
        node.get_logger().info(f'scheduling: SCHED_FIFO priority {priority}')


def _detach(executor) -> None:
    """Let the executor drop every entity before the nodes are destroyed.

    The EventsExecutor has a callback registered in the middleware for each subscription,
    service and timer; destroying a node while they are registered lets a middleware thread
    call into freed memory (seen: a segfault or a heap-corruption abort after SIGINT, in 1 of
    40 lockstep bringups).  ``shutdown`` clears them (its ``remove_node`` only queues that for
    a spin that no longer comes).
    """
    try:
        executor.shutdown(timeout_sec=1.0)
    except Exception:                   # the process is ending; the nodes are closed already
        pass


def run_node(prog: str, factory: Callable[..., Any], argv: list[str] | None = None) -> int:
    """``main`` of a node: validate the command line, spin, shut down cleanly.

    A bad params file or ``-p`` value ends with one line on stderr and exit code 2.  Ctrl-C,
    SIGTERM and an external shutdown end with exit code 0, after the node's ``close()`` (the
    hardware interface writes its safe command there).
    """
    return run_nodes(prog, lambda args: [factory(args)], argv)


def run_nodes(prog: str, factory: Callable[..., list], argv: list[str] | None = None,
              local: bool = False) -> int:
    """:func:`run_node` for several nodes in one process, on one executor.

    ``factory(args)`` returns the nodes; the first one's ``executor`` and
    ``realtime_priority`` apply to the process, and the nodes are closed in reverse order, so
    that the first (the hardware interface) writes its safe command last.  ``local`` (the
    composition): the topics between the nodes are delivered in the process
    (:mod:`pam_actuator.nodes.local`), and still published for the rest of the graph;
    otherwise, as for a single node, through the middleware only.
    """
    import faulthandler

    import rclpy
    from rclpy.executors import ExternalShutdownException

    from .params import prevalidate_args

    # a crash in the middleware or rclpy's C++ (SIGSEGV, SIGABRT) leaves the Python stack of
    # every thread in the node's log, whichever executor runs
    faulthandler.enable()
    args = list(sys.argv if argv is None else argv)
    try:
        prevalidate_args(args)
    except (ParameterError, OSError) as e:
        print(f'{prog}: error: {e}', file=sys.stderr)
        return 2
    rclpy.init(args=args)
    nodes: list = []
    code = 0
    bus = None
    executor = None
    try:
        bus = _build_nodes(factory, args, local, nodes)
        first = nodes[0]
        kind = (first.get_parameter('executor').value if first.has_parameter('executor')
                else 'single')
        executor = make_executor(kind, first.context)
        for node in nodes:
            executor.add_node(node)
        _process_settings(first)
        spin_until_shutdown(executor, first.context, bus,
                            [n for n in nodes if hasattr(n, 'loop_timeout_s')])
    except ParameterError as e:
        print(f'{prog}: error: {e}', file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    except Exception:
        # a failure inside spin that a stop signal caused (see shutting_down) is a stop
        if not shutting_down(rclpy):
            raise
        code = 0
    finally:
        _close_nodes(nodes, executor)
    return code


def _build_nodes(factory: Callable[..., list], args: list[str], local: bool,
                 nodes: list):
    """Append ``factory(args)``'s nodes to ``nodes`` (so that the caller closes every node
    made before a failure) and return the in-process bus that links them, or None."""
    if not local:
        nodes.extend(factory(args))
        return None
    from .local import LocalBus

    bus = LocalBus()
    with bus.collecting():
        nodes.extend(factory(args))
    bus.link()
    return bus


def _close_nodes(nodes: list, executor) -> None:
    """Close the nodes in reverse order (the hardware interface's safe command last), take
    them off the executor, destroy them and shut rclpy down."""
    import rclpy

    for node in reversed(nodes):
        close = getattr(node, 'close', None)
        if close is not None:
            close()
    if executor is not None:
        _detach(executor)
    for node in reversed(nodes):
        node.destroy_node()
    try:
        rclpy.try_shutdown()
    except RuntimeError as e:
        # rclpy's signal handler can shut the context down between try_shutdown's check
        # and its call ("rcl_shutdown already called"): the process is ending either way
        if 'already called' not in str(e):
            raise
    # the middleware's participant, now, while faulthandler still reports (see end_process)
    rclpy.get_default_context().destroy()


def end_process(code: int) -> NoReturn:
    """End a node process with ``code`` right after :func:`run_nodes` has shut it down.

    Everything of the node is done by then (closed, the safe command written, the nodes, the
    executor and the middleware's participant destroyed).  What is left is the interpreter's
    teardown and the C++ libraries' static destructors, where a stopped node process crashed
    now and then (exit -11 with no Python stack, i.e. after faulthandler's end) and reported a
    failure for a clean stop.  The output buffers are flushed first.
    """
    import ctypes
    import os

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    try:
        ctypes.CDLL(None).fflush(None)          # C stdio (rcutils may log through stdout)
    except (OSError, AttributeError):
        pass
    os._exit(code)
