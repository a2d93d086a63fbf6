# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Who may publish on a topic that moves the joint: one paired publisher, checked by the graph.

Jazzy's rclpy does not give a subscription callback the publisher of a message (its message
info has the timestamps and sequence numbers, not the publisher's GID), so the identity is
checked on the graph instead: :class:`SoleSource` pairs a subscription with the one publisher
that is matched to it when pairing is allowed (the hardware interface: while not enabled), by
that publisher's GID, and from then on reports every other publisher on the topic as foreign.

The cheap part runs every control period: ``get_publisher_count()`` of the subscription (a
counter of the middleware's matched writers, no graph query).  The graph is queried
(``get_publishers_info_by_topic``: node names and GIDs) when that count changes, and every
``recheck`` polls besides, so that a publisher that replaces the paired one between two polls
(the count unchanged) is found within ``recheck`` periods.  A DDS reader matches a writer
before it takes the writer's data, so a stray's first message comes after its count is up.

A subscription delivered in the process (the composition's :class:`~.local.LocalBus`) has no
middleware subscription: nothing outside the process reaches it, and the check is skipped.
"""

from __future__ import annotations

from typing import Any

__all__ = ['SoleSource', 'VerifiedState']


#: The node name the middleware's graph gives a writer whose node it has not discovered yet.
_UNKNOWN = '_NODE_NAME_UNKNOWN_'


def _gid(info) -> bytes:
    return bytes(info.endpoint_gid)


def _who(info) -> str:
    ns = info.node_namespace.rstrip('/')
    return f'{ns}/{info.node_name}'


class SoleSource:
    """The paired publisher of one subscription (see the module docs).

    Parameters
    ----------
    node : rclpy.node.Node
        The node that owns ``subscription`` (for the graph queries).
    subscription : rclpy Subscription or a LocalBus subscription
        Its ``get_publisher_count()`` and ``topic_name`` are used; a LocalBus subscription
        linked in the process is never foreign.
    recheck : int >= 1
        Polls between two graph queries while the count stays the same.
    name : str, optional
        Pair only with a publisher of a node of this name in ``node``'s namespace (the
        allocator and the controllers take ``hardware_state`` from the hardware interface
        only); ``''``: with any sole publisher.
    namespace : str, optional
        The namespace of the node ``name`` (default: ``node``'s own; the robot interface
        takes each joint's ``hardware_state`` from that joint's namespace).
    """

    def __init__(self, node: Any, subscription: Any, recheck: int = 100,
                 name: str = '', namespace: str | None = None) -> None:
        self._node = node
        self._sub = subscription
        self._name = name
        self._namespace = (node.get_namespace() if namespace is None else namespace).rstrip('/')
        self.recheck = max(int(recheck), 1)
        #: GID of the paired publisher (None: not paired yet), and who it is.
        self.paired: bytes | None = None
        self.paired_name = ''
        self._count = -1
        self._polls = 0
        self._verdict = ''
        #: The verdict is only that the graph does not list the one matched publisher yet.
        self.waiting = False

    def _middleware(self):
        """The middleware subscription, or None when delivered in the process."""
        sub = self._sub
        if hasattr(sub, 'local') and hasattr(sub, 'subscription'):        # a LocalBus one
            return None if sub.local else sub.subscription
        return sub

    def poll(self, may_pair: bool) -> str:
        """``''`` if no publisher but the paired one is on the topic, else who else is.

        ``may_pair``: pairing (or pairing anew) with the sole publisher is allowed now.
        """
        sub = self._middleware()
        if sub is None:
            return ''
        count = sub.get_publisher_count()
        self._polls += 1
        if count == self._count and self._polls < self.recheck and not (
                may_pair and count == 1 and self._verdict):
            return self._verdict
        self._polls = 0
        self._count = count
        self._verdict = self._check(sub, count, may_pair)
        return self._verdict

    def _check(self, sub, count: int, may_pair: bool) -> str:
        self.waiting = False
        if count == 0:
            return ''
        infos = self._node.get_publishers_info_by_topic(sub.topic_name)
        if any(i.node_name == _UNKNOWN for i in infos):
            # the writer is discovered but not yet its node (the middleware's graph cache
            # fills in the name a moment later): nothing can be told yet
            self.waiting = True
            return f'{count} publisher(s) on {sub.topic_name} not known yet'
        if may_pair and count == 1 and len(infos) == 1 and self._may_pair(infos[0]):
            self.paired, self.paired_name = _gid(infos[0]), _who(infos[0])
        foreign = [_who(i) for i in infos if _gid(i) != self.paired]
        if foreign:
            return f'{len(foreign)} other publisher(s) on {sub.topic_name}: ' + ', '.join(foreign)
        if count > 1 or (count == 1 and self.paired is None):
            # matched writers the graph does not list yet: not the paired one
            self.waiting = count == 1 and not infos
            return f'{count} publishers matched on {sub.topic_name}, not the paired one'
        return ''

    def _may_pair(self, info) -> bool:
        if not self._name:
            return True
        return (info.node_name == self._name
                and info.node_namespace.rstrip('/') == self._namespace)


class VerifiedState:
    """The newest message of a state topic, taken only from its paired publisher.

    ``hardware_state`` gates the allocator's setpoints and the controllers' filters; a forged
    ``fault`` or ``disabled`` there made the allocator follow the measured torque while the
    hardware was still enabled, a positive feedback.  A value offered while another publisher
    is on the topic is dropped and counted (:attr:`refused`), never applied later; one offered
    while the graph does not list its (sole) publisher yet waits and is applied by
    :meth:`take` once that publisher is paired (a latched state right after the match).

    Parameters
    ----------
    node, subscription, name, namespace
        As :class:`SoleSource` (``name``: the node that must publish it).
    """

    def __init__(self, node: Any, subscription: Any, name: str,
                 namespace: str | None = None) -> None:
        self.source = SoleSource(node, subscription, recheck=1, name=name, namespace=namespace)
        self._pending: Any = None
        #: Values dropped because another publisher was on the topic.
        self.refused = 0
        #: Why the last one was dropped ('' : none dropped).
        self.why = ''

    def offer(self, value: Any) -> Any:
        """A message's value; returns it if it may be applied now, else None."""
        self._pending = value
        return self.take()

    def take(self) -> Any:
        """The value waiting for its publisher to be paired, once it is (else None)."""
        if self._pending is None:
            return None
        why = self.source.poll(may_pair=True)
        if not why:
            value, self._pending = self._pending, None
            return value
        if not self.source.waiting:
            self._pending = None
            self.refused += 1
            self.why = why
        return None
