# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Record a suite's topics into a rosbag2 directory (metadata.yaml + MCAP) through ``rosbags``.

The subscriptions are raw (``create_subscription(..., raw=True)``): the bytes written are the
CDR that came off the wire, exactly.  ``rclpy.serialization.serialize_message`` is not used,
since it can append padding that CDR readers reject.

Timestamps: the bag's log time of a message is the time it was *published*: the DDS source
timestamp that the sender's middleware put on it (``source_timestamp`` of the message info,
system clock), which rosbag2 keeps as the send time.  Not the receive time: each topic reaches
the recorder by its own path (shared memory for some types, data sharing for fixed-size ones
such as std_msgs/Float64), and on a loaded machine a setpoint sent before a sample can be
received after it, whereas the order of publication is the order in which the suite acted on
them.  On one host every sender uses the same clock; if a stamp is missing the receive time
is used.  Sample times are in the messages' header stamps, which the bag keeps untouched (in
lockstep mode they are simulated time).  :mod:`.baglog` uses both.

QoS: a topic is subscribed once its first publisher is seen, adapted to the publishers as
rosbag2 does: reliable if every publisher is reliable (else best effort), transient-local if
every publisher is (so a setpoint published before the recording started is still recorded),
else volatile.  The publishers' QoS profiles go into metadata.yaml for ``ros2 bag play``.

Durability: :meth:`Recorder.flush`, called every :data:`FLUSH_PERIOD_S` by ``record``, closes
the chunk being filled and hands it to the operating system, so a recorder killed with SIGKILL
leaves every message up to its last flush in the file (:mod:`.bagrecovery` makes it a complete
bag again).  A write that fails (a full disk) stops the recording: :attr:`Recorder.failure`
says why, nothing more is written, and the file keeps what was flushed before.
"""

from __future__ import annotations

import time
from functools import partial
from pathlib import Path
from typing import Mapping

from .rosutil import message_class

__all__ = ['Recorder', 'RECORDER_NODE_NAME', 'BAG_VERSION', 'FLUSH_PERIOD_S', 'ROS_DISTRO',
           'set_ros_distro']

#: Node name of the recorder (bringup looks for it in the graph).
RECORDER_NODE_NAME = 'pam_recorder'
#: rosbag2 metadata version written (9 is what Jazzy writes).
BAG_VERSION = 9
#: Seconds between two flushes of the bag to the operating system: what a SIGKILL can lose.
FLUSH_PERIOD_S = 0.5
#: The ROS distribution named in the bags' metadata (the writer's own default is 'rosbags').
ROS_DISTRO = 'jazzy'
_QUEUE_DEPTH = 1000


def set_ros_distro(path: Path) -> None:
    """Name :data:`ROS_DISTRO` in the ``metadata.yaml`` of the closed bag at ``path``.

    The file is rewritten through a temporary file renamed into place, as the writer does.
    """
    import yaml

    meta = Path(path) / 'metadata.yaml'
    data = yaml.safe_load(meta.read_text('utf8'))
    data['rosbag2_bagfile_information']['ros_distro'] = ROS_DISTRO
    tmp = meta.with_suffix('.yaml.tmp')
    tmp.write_text(yaml.safe_dump(data, sort_keys=False), 'utf8')
    tmp.replace(meta)


def recorder_missing(node, namespace: str, names=None) -> str | None:
    """The first topic of the suite in ``namespace`` that has a publisher but no recorder
    subscription yet (``'the recorder on /ns/topic'``), or None when the recorder is on all.
    ``names``: the topics to look at (default: a suite's, ``topics.TYPES``)."""
    from .. import topics
    from .rosutil import full_topic

    for name in (topics.TYPES if names is None else names):
        full = full_topic(namespace, name)
        if not node.get_publishers_info_by_topic(full):
            continue
        if not any(i.node_name == RECORDER_NODE_NAME
                   for i in node.get_subscriptions_info_by_topic(full)):
            return f'the recorder on {full}'
    return None


def _to_rosbags_qos(profile):
    """An rclpy QoSProfile as a ``rosbags`` Qos for metadata.yaml."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)

    def duration(d) -> QosTime:
        ns = d.nanoseconds
        return QosTime(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)

    return Qos(history=QosHistory(int(profile.history)), depth=int(profile.depth),
               reliability=QosReliability(int(profile.reliability)),
               durability=QosDurability(int(profile.durability)),
               deadline=duration(profile.deadline), lifespan=duration(profile.lifespan),
               liveliness=QosLiveliness(int(profile.liveliness)),
               liveliness_lease_duration=duration(profile.liveliness_lease_duration),
               avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def _adapted_qos(infos):
    """The subscription QoS that matches every publisher in ``infos`` (see module docs)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
    latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=_QUEUE_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class Recorder:
    """Raw-CDR recorder of a fixed set of topics into a new rosbag2 directory.

    Parameters
    ----------
    node : rclpy.node.Node
        The node whose subscriptions receive the messages: the caller either calls
        :meth:`drain` every few milliseconds (``pam-actuator record``) or spins the node.
    path : str or Path
        The bag directory; must not exist yet.
    topics : mapping of str to str
        Absolute topic name -> ROS type string.
    custom_data : mapping of str to str, optional
        Written into metadata.yaml (``custom_data``).
    """

    def __init__(self, node, path: str | Path, topics: Mapping[str, str],
                 custom_data: Mapping[str, str] | None = None) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        self.node = node
        self.path = Path(path)
        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        for key, value in (custom_data or {}).items():
            self._writer.set_custom_data(key, str(value))
        self._writer.open()
        self._storage = self._writer.storage
        if not (hasattr(self._storage, 'close_chunk') and hasattr(self._storage, 'bio')):
            raise RuntimeError('this rosbags release has no MCAP chunk flush (close_chunk, bio);'
                               ' install the version that requirements.txt pins')
        self._pending = dict(topics)
        self._subscriptions = []
        self._taking: list = []
        self._wrong_type: set[str] = set()
        self.counts: dict[str, int] = {name: 0 for name in topics}
        self.closed = False
        #: Why the recording stopped early (a write failed), or None.
        self.failure: str | None = None

    @property
    def subscribed(self) -> list[str]:
        """Topics subscribed so far (their first publisher has been seen)."""
        return [name for name in self.counts if name not in self._pending]

    def poll_graph(self) -> None:
        """Subscribe to the topics whose first publisher has appeared since the last call."""
        for name, type_string in list(self._pending.items()):
            infos = self.node.get_publishers_info_by_topic(name)
            if not infos:
                continue
            right = [i for i in infos if i.topic_type == type_string]
            if len(right) < len(infos) and name not in self._wrong_type:
                self._wrong_type.add(name)
                self.node.get_logger().warning(
                    f'{name}: a publisher of another type than {type_string} is ignored')
            if not right:
                continue
            connection = self._writer.add_connection(
                name, type_string, typestore=self._typestore,
                offered_qos_profiles=[_to_rosbags_qos(i.qos_profile) for i in right])
            holder: list = []
            sub = self.node.create_subscription(
                message_class(type_string), name,
                partial(self._on_message, name, connection, holder), _adapted_qos(right),
                raw=True)
            holder.append(sub)
            self._subscriptions.append(sub)
            self._taking.append((name, connection, sub))
            del self._pending[name]

    def _on_message(self, name: str, connection, holder: list, data: bytes, info) -> None:
        """Write one raw message at its publication time, then every message already queued on
        the same subscription: one executor round per burst instead of per message."""
        if self.closed:
            return
        self._write(name, connection, data, info)
        if holder:
            self._take_all(name, connection, holder[0])

    def _take_all(self, name: str, connection, sub) -> int:
        n = 0
        while not self.closed:
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, True)
            if taken is None:
                return n
            self._write(name, connection, taken[0], taken[1])
            n += 1
        return n

    def drain(self) -> int:
        """Write every message queued on every subscription; the number written.

        The way to record without an executor: the middleware queues up to 1000 messages per
        topic in the subscription, so calling this every few milliseconds loses nothing, and
        costs no executor round (wait-set rebuild, callback dispatch) per message, which at
        a 1 kHz suite's ~10 000 messages/s is most of a core.
        """
        return sum(self._take_all(name, connection, sub)
                   for name, connection, sub in self._taking)

    def _write(self, name: str, connection, data: bytes, info) -> None:
        stamp_ns = 0
        if isinstance(info, dict):
            stamp_ns = info.get('source_timestamp') or info.get('received_timestamp') or 0
        try:
            self._writer.write(connection, int(stamp_ns) or time.time_ns(), data)
            self.counts[name] += 1
        except OSError as e:
            self._fail(e)

    def _fail(self, e: OSError) -> None:
        """Stop recording after a failed write; the file keeps what was flushed before."""
        self.failure = f'cannot write to {self.path} ({e.strerror or e})'
        self.closed = True
        self._unsubscribe()
        try:
            self._writer.abort()
        except OSError:
            pass                  # the buffered tail cannot be written either

    def flush(self) -> None:
        """Close the chunk being filled and hand the file's buffer to the operating system."""
        if self.closed:
            return
        try:
            if self._storage.chunk.bio.tell():
                self._storage.close_chunk()
            self._storage.bio.flush()
        except OSError as e:
            self._fail(e)

    def _unsubscribe(self) -> None:
        for sub in self._subscriptions:
            self.node.destroy_subscription(sub)
        self._subscriptions.clear()
        self._taking.clear()

    def close(self) -> None:
        """Stop receiving and finish the bag (metadata.yaml written); idempotent.

        A failure to finish (a full disk) is reported in :attr:`failure`, not raised.
        """
        if self.closed:
            return
        self.closed = True
        self._unsubscribe()
        try:
            self._writer.close()
        except OSError as e:
            self.failure = f'cannot finish {self.path} ({e.strerror or e})'
            return
        set_ros_distro(self.path)
