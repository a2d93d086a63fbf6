# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""``pam-actuator record DIR``: every topic of one suite into a rosbag2 directory (MCAP)."""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

from .. import topics
from ..errors import UsageError
from ..tools.recorder import FLUSH_PERIOD_S, RECORDER_NODE_NAME
from .common import (add_duration_option, add_namespace_option, add_recording_options,
                     check_writable_folder)

#: How often the graph is looked at for topics whose publishers have not appeared yet (s).
GRAPH_POLL_S = 0.2
#: Seconds between two takes of the queued messages (the queues hold 1000 per topic).
DRAIN_PERIOD_S = 0.005


def add_parser(sub) -> None:
    """Register the subcommand."""
    p = sub.add_parser(
        'record', help='record every topic of a suite into a rosbag2 directory (MCAP)',
        description='Record every topic of one suite (pam_actuator.topics.TYPES, in the '
        'namespace) into a new rosbag2 directory (metadata.yaml + MCAP, version 9), from raw '
        'subscriptions. Log time = publication time (DDS source timestamp, system clock); '
        'header stamps are kept. '
        'Ctrl-C, SIGTERM or the end of --duration closes the bag. The bag is flushed every '
        f'{FLUSH_PERIOD_S:g} s, so a recording that is killed or runs out of disk keeps what '
        'came before; --recover makes it a complete bag again. With --overwrite the previous '
        'recording is replaced only once the new one is closed.')
    add_recording_options(p, positional=True)
    p.add_argument('--recover', action='store_true',
                   help='make the unfinished recording DIR (no metadata.yaml: the recorder was '
                   'killed or ran out of disk) a complete bag, in place, and exit; no ROS')
    add_namespace_option(p)
    p.add_argument('--also', action='append', default=[], metavar='NS',
                   help='the suite of another joint, recorded into the same bag (repeat for '
                   'more joints; bringup --robot records a robot so)')
    p.add_argument('--robot', metavar='NS', default=None,
                   help='the namespace of a robot interface, whose topics are recorded too '
                   '(pam_actuator.topics.ROBOT_TYPES)')
    add_duration_option(p, default='until Ctrl-C or SIGTERM')
    p.set_defaults(run=run)


#: What a rosbag2 directory holds; ``--overwrite`` replaces nothing else.
_BAG_FILES = ('metadata.yaml', '*.mcap', '*.db3', '*.db3-shm', '*.db3-wal')


def is_bag_dir(path: Path) -> bool:
    """True if ``path`` is a rosbag2 directory: metadata.yaml and bag files, nothing else."""
    if not (path.is_dir() and (path / 'metadata.yaml').is_file()):
        return False
    return all(f.is_file() and any(f.match(g) for g in _BAG_FILES) for f in path.iterdir())


def check_new_bag_dir(path: str | Path, option: str, overwrite: bool = False) -> Path:
    """Refuse a bag directory that exists already, unless ``overwrite`` and it is a bag.

    Nothing is removed here; :func:`replace_bag_dir` does that when recording starts.
    """
    path = Path(path)
    if path.is_symlink():
        # a rename would replace the link, and its target would stay: say which to give
        raise UsageError(f'{option} {path}: a symbolic link (to {os.readlink(path)}); give the '
                         'directory itself')
    if path.exists():
        if overwrite and is_bag_dir(path):
            return path
        if overwrite:
            raise UsageError(f'{option} {path}: exists and is not a rosbag2 directory '
                             '(metadata.yaml and bag files only); --overwrite replaces bags only')
        raise UsageError(f'{option} {path}: exists already; give a new directory, or '
                         '--overwrite to replace a previous recording')
    check_writable_folder(path.resolve().parent, f'{option} {path}', word='directory')
    return path


def replace_bag_dir(path: Path) -> None:
    """Remove a previous recording at ``path`` (checked by :func:`check_new_bag_dir`)."""
    import shutil

    if path.exists() and is_bag_dir(path):
        shutil.rmtree(path)


def staging_dir(path: Path) -> Path:
    """Where a recording that replaces the bag at ``path`` is written until it is closed: a new
    directory beside it (same file system, so the swap is a rename), named after it."""
    import tempfile

    return Path(tempfile.mkdtemp(prefix=f'{path.name}.recording-', dir=path.parent)) / path.name


def stage_recording(path: Path | None) -> tuple[Path | None, Path | None]:
    """Where a run records the bag asked for at ``path``, and the previous recording that it
    replaces once the run has played (:func:`place_recording`): ``(path, None)`` for a new
    bag, ``(a staging_dir, path)`` for one that replaces a previous recording."""
    if path is None or not path.exists():
        return path, None
    return staging_dir(path), path


def swap_into_place(new: Path, path: Path) -> None:
    """Put the closed bag ``new`` (from :func:`staging_dir`) at ``path``, replacing the
    previous recording there only now; the staging directory goes."""
    old = new.parent / 'previous'
    if path.exists():
        path.rename(old)
    new.rename(path)
    replace_bag_dir(old)
    new.parent.rmdir()


def place_recording(written: Path, replaces: Path | None, keep: bool) -> Path:
    """Where a run's bag ends up, once its recorder has stopped.

    Parameters
    ----------
    written : Path
        The bag the run's recorder wrote.
    replaces : Path or None
        The previous recording that ``written`` is to replace (``written`` is then a
        :func:`staging_dir`), or None when ``written`` is the bag asked for.
    keep : bool
        Whether the run went far enough to replace the previous recording (it started).

    Returns
    -------
    Path
        The path of the run's bag: ``replaces`` once swapped in, else ``written``.
    """
    if replaces is None:
        return written
    if keep and (written / 'metadata.yaml').is_file():
        swap_into_place(written, replaces)
        return replaces
    print(f'the previous recording {replaces} is kept; this run\'s recording, if any, is in '
          f'{written.parent}', file=sys.stderr)
    return written


def _recover(args: argparse.Namespace) -> int:
    from ..tools.bagrecovery import recover_in_place, unfinished_mcap

    path = Path(args.dir)
    if unfinished_mcap(path) is None:
        raise UsageError(f'DIR {path}: not an unfinished recording (--recover wants a directory '
                         'without metadata.yaml holding one .mcap file)')
    recovery = recover_in_place(path)
    print(f'recovered {path}: {recovery.describe()}')
    return 0


def check_duration(value: float | None, option: str = '--duration') -> None:
    """A duration must be a finite number of seconds > 0."""
    if value is not None and not (math.isfinite(value) and value > 0.0):
        raise UsageError(f'{option} = {value!r}: must be a finite number of seconds > 0')


def run(args: argparse.Namespace) -> int:
    """Record until Ctrl-C, SIGTERM or the end of the duration (or recover, with --recover)."""
    if args.recover:
        return _recover(args)
    from ..tools.rosutil import normalize_namespace

    namespace = normalize_namespace(args.namespace)
    also = [normalize_namespace(ns) for ns in args.also]
    robot = normalize_namespace(args.robot) if args.robot is not None else None
    spaces = [namespace] + also + ([robot] if robot else [])
    if len(set(spaces)) != len(spaces):
        raise UsageError(f'record: a namespace is given twice ({", ".join(spaces)}): give each '
                         'suite once')
    check_duration(args.duration)
    path = check_new_bag_dir(args.dir, 'DIR', args.overwrite)
    target, replaces = stage_recording(path)
    recorder = _record(target, namespace, args.duration, also, robot)
    if recorder.failure:
        raise UsageError(f'record: {recorder.failure} after {sum(recorder.counts.values())} '
                         'messages; the file keeps what was flushed before: free space, then '
                         f'pam-actuator record --recover {target}')
    place_recording(target, replaces, keep=True)
    total = sum(recorder.counts.values())
    missing = [n for n in recorder.counts if n not in recorder.subscribed]
    print(f'bag closed: {path} ({total} messages in {len(recorder.subscribed)} topics)')
    if missing:
        print('  never published: ' + ', '.join(missing), file=sys.stderr)
    return 0


def _record(path: Path, namespace: str, duration: float | None, also: list[str] = (),
            robot: str | None = None):
    """Record the suite in ``namespace`` (and those in ``also``, and the robot interface's
    topics in ``robot``) into the new bag ``path``; the closed Recorder."""
    from ..tools.recorder import Recorder
    from ..tools.rosutil import StopSignal, full_topic, ros_context

    import rclpy

    wanted = {full_topic(ns, name): kind for ns in [namespace, *also]
              for name, kind in topics.TYPES.items()}
    if robot is not None:
        wanted.update({full_topic(robot, name): kind for name, kind in topics.ROBOT_TYPES.items()})
    with StopSignal() as stop, ros_context() as context:
        node = rclpy.create_node(RECORDER_NODE_NAME, namespace=namespace, context=context,
                                 start_parameter_services=False)
        custom = {'pam_actuator.namespace': namespace}
        if also or robot:
            custom['pam_actuator.namespaces'] = ','.join([namespace, *also])
        if robot:
            custom['pam_actuator.robot'] = robot
        recorder = Recorder(node, path, wanted, custom_data=custom)
        print(f'recording {len(wanted)} topics of {", ".join([namespace, *also])} to {path} '
              f'({"for %g s" % duration if duration else "until Ctrl-C"})', flush=True)
        start = time.monotonic()
        next_poll = next_flush = start
        try:
            while not (stop.is_set() or recorder.closed):
                now = time.monotonic()
                if duration is not None and now - start >= duration:
                    break
                if now >= next_poll:
                    recorder.poll_graph()
                    next_poll = now + GRAPH_POLL_S
                # no executor: take what the middleware queued, then sleep (see Recorder.drain)
                recorder.drain()
                if now >= next_flush:
                    recorder.flush()
                    next_flush = now + FLUSH_PERIOD_S
                stop.event.wait(DRAIN_PERIOD_S)
            recorder.drain()
        finally:
            recorder.close()
            node.destroy_node()
    return recorder
