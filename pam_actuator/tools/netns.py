# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Two hosts on one machine: two Linux network namespaces joined by a veth pair.

For the tests and the bench of a commander on one host and joints on another
(docs/crosshost.md).  Each namespace has its loopback up and one end of the veth, with an
address on a private /24; the names are unique per process id, so that parallel runs do not
meet.  The link can be cut (``link_down``: the commander's end of the cable pulled) and
restored, as a dropped network would be::

    reason = available()                # None, or why two namespaces cannot be made here
    with NetnsPair() as net:
        joint = net.run('b', ['pam-actuator', 'bringup', ...], env=net.dds_env())
        commander = net.run('a', [...], env=net.dds_env())
        net.link_down()
        ...

DDS across the veth: :meth:`NetnsPair.dds_env` sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``
(discovery by multicast on the veth; Fast DDS sends it on each interface, no route is needed)
and ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``: both namespaces see the same ``/dev/shm``, and Fast DDS's
shared-memory transport would carry the data past the veth, so that a cut link would not cut it.

Needs root (or CAP_NET_ADMIN and CAP_SYS_ADMIN) and the ``ip`` command of iproute2.  No ROS
import here.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from typing import Any, Mapping, Sequence

__all__ = ['NetnsPair', 'available', 'DDS_ENV', 'remove_stale']

#: The environment of a ROS process in a namespace: discovery on the subnet, UDP only.
DDS_ENV = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4',
           'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'}
#: Prefix of every namespace and interface this module makes (followed by the pid).
PREFIX = 'pamnet'


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    """``ip ARGS``; a failure raises RuntimeError with ip's message."""
    done = subprocess.run(['ip', *args], capture_output=True, text=True, timeout=30)
    if check and done.returncode != 0:
        raise RuntimeError(f'ip {" ".join(args)}: {done.stderr.strip() or done.returncode}')
    return done


def available() -> str | None:
    """None if two namespaces can be made here; else why not, one line (to skip with)."""
    if not hasattr(os, 'geteuid') or os.geteuid() != 0:
        return 'network namespaces need root (or CAP_NET_ADMIN and CAP_SYS_ADMIN)'
    if shutil.which('ip') is None:
        return 'no ip command (iproute2) on PATH'
    probe = f'{PREFIX}{os.getpid()}probe'
    try:
        done = _ip('netns', 'add', probe, check=False)
    except (OSError, subprocess.SubprocessError) as e:
        return f'ip netns add failed: {e}'
    if done.returncode != 0:
        return f'network namespaces are not permitted here: {done.stderr.strip()}'
    _ip('netns', 'delete', probe, check=False)
    return None


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale() -> list[str]:
    """Delete the namespaces left by runs of this module whose process is gone (a run that
    was killed); returns their names."""
    done = _ip('netns', 'list', check=False)
    gone = []
    for line in done.stdout.splitlines():
        name = line.split()[0] if line.split() else ''
        digits = name[len(PREFIX):].rstrip('abprobe')
        if name.startswith(PREFIX) and digits.isdigit() and not _pid_alive(int(digits)):
            _ip('netns', 'delete', name, check=False)
            gone.append(name)
    return gone


class NetnsPair:
    """Namespaces ``a`` and ``b``, a veth between them, addresses ``.1`` and ``.2`` of a
    private /24; made on entry (or :meth:`create`), deleted on exit (or :meth:`close`).

    Attributes
    ----------
    names : dict
        ``{'a': namespace, 'b': namespace}``.
    addresses : dict
        ``{'a': '10.X.Y.1', 'b': '10.X.Y.2'}``.
    """

    def __init__(self) -> None:
        pid = os.getpid()
        self.names = {side: f'{PREFIX}{pid}{side}' for side in 'ab'}
        # interface names: at most 15 characters
        self.devices = {side: f'pn{pid}{side}' for side in 'ab'}
        subnet = f'10.{200 + (pid >> 8) % 50}.{pid & 255}'
        self.addresses = {'a': f'{subnet}.1', 'b': f'{subnet}.2'}
        self.created = False

    # -- life -----------------------------------------------------------------------------
    def create(self) -> 'NetnsPair':
        """Make both namespaces and the link; RuntimeError (ip's message) if that fails."""
        remove_stale()
        try:
            for side in 'ab':
                _ip('netns', 'add', self.names[side])
            self.created = True
            _ip('link', 'add', self.devices['a'], 'type', 'veth', 'peer', 'name',
                self.devices['b'])
            for side in 'ab':
                ns, dev = self.names[side], self.devices[side]
                _ip('link', 'set', dev, 'netns', ns)
                _ip('-n', ns, 'addr', 'add', f'{self.addresses[side]}/24', 'dev', dev)
                _ip('-n', ns, 'link', 'set', 'lo', 'up')
                _ip('-n', ns, 'link', 'set', dev, 'up')
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        """Delete both namespaces (and with them the veth); never raises."""
        for side in 'ab':
            try:
                _ip('netns', 'delete', self.names[side], check=False)
            except (OSError, subprocess.SubprocessError):
                pass
        self.created = False

    def __enter__(self) -> 'NetnsPair':
        return self.create()

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # -- the link -------------------------------------------------------------------------
    def link_down(self, side: str = 'a') -> None:
        """Cut the link: ``ip link set down`` on ``side``'s end of the veth."""
        _ip('-n', self.names[side], 'link', 'set', self.devices[side], 'down')

    def link_up(self, side: str = 'a') -> None:
        """Restore the link: ``ip link set up`` on ``side``'s end."""
        _ip('-n', self.names[side], 'link', 'set', self.devices[side], 'up')

    # -- processes ------------------------------------------------------------------------
    def command(self, side: str, cmd: Sequence[str]) -> list[str]:
        """The command line that runs ``cmd`` inside namespace ``side`` (``ip netns exec``
        execs it: the process started is ``cmd`` itself, and signals reach it); the path of
        ``ip`` is absolute, for an ``execv``."""
        if side not in self.names:
            raise ValueError(f'side = {side!r}: must be one of a, b')
        return [shutil.which('ip') or 'ip', 'netns', 'exec', self.names[side], *cmd]

    def run(self, side: str, cmd: Sequence[str], **popen: Any) -> subprocess.Popen:
        """Start ``cmd`` inside namespace ``side``; ``popen``: as for subprocess.Popen."""
        return subprocess.Popen(self.command(side, cmd), **popen)

    @staticmethod
    def dds_env(base: Mapping[str, str] | None = None, **extra: str) -> dict[str, str]:
        """``base`` (default: this process's environment) with :data:`DDS_ENV` and ``extra``."""
        env = dict(os.environ if base is None else base)
        env.update(DDS_ENV)
        env.update(extra)
        return env
