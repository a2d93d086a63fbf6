# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""The two-host harness (:mod:`pam_actuator.tools.netns`): the reasons to skip, the
namespaces and their link, and that a cut link really stops DDS delivery (no shared-memory
path past the veth)."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from pam_actuator.bench.crosshost import WARMUP_S, read_arrivals
from pam_actuator.tools import netns
from pam_actuator.tools.netns import NetnsPair, available

REASON = available()


def test_available_names_why_not_without_root(monkeypatch):
    monkeypatch.setattr(netns.os, 'geteuid', lambda: 1000)
    assert 'root' in available()


def test_available_names_a_missing_ip_command(monkeypatch):
    monkeypatch.setattr(netns.os, 'geteuid', lambda: 0)
    monkeypatch.setattr(netns.shutil, 'which', lambda name: None)
    assert 'no ip command' in available()


def test_a_command_runs_inside_one_side_only():
    pair = NetnsPair()
    argv = pair.command('b', ['true'])
    assert argv[1:] == ['netns', 'exec', pair.names['b'], 'true']
    assert argv[0].endswith('ip')
    with pytest.raises(ValueError, match='must be one of a, b'):
        pair.command('c', ['true'])


RECEIVE = ('import socket, sys\n'
           's = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n'
           's.bind((sys.argv[1], 47999)); s.settimeout(3.0)\n'
           'try:\n    s.recvfrom(64)\nexcept OSError:\n    sys.exit(1)\n')
SEND = ('import socket, sys, time\n'
        's = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n'
        'for _ in range(20):\n'
        '    try:\n        s.sendto(b"x", (sys.argv[1], 47999))\n'
        '    except OSError:\n        pass\n'
        '    time.sleep(0.1)\n')


def udp_reaches(net: NetnsPair) -> bool:
    """A datagram from namespace a reaches namespace b's address."""
    target = net.addresses['b']
    receiver = net.run('b', [sys.executable, '-c', RECEIVE, target])
    sender = net.run('a', [sys.executable, '-c', SEND, target])
    try:
        return receiver.wait(10) == 0
    finally:
        sender.kill()
        sender.wait()


@pytest.mark.skipif(REASON is not None, reason=str(REASON))
def test_two_namespaces_reach_each_other_until_the_link_is_cut_and_are_gone_after():
    with NetnsPair() as net:
        listed = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
        assert net.names['a'] in listed and net.names['b'] in listed
        assert udp_reaches(net)
        net.link_down()
        assert not udp_reaches(net)
        net.link_up()
        assert udp_reaches(net)
    listed = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
    assert net.names['a'] not in listed and net.names['b'] not in listed


@pytest.mark.process
@pytest.mark.skipif(REASON is not None, reason=str(REASON))
def test_a_cut_link_stops_dds_delivery_and_a_restored_one_resumes_it(ros_domain_id):
    env = NetnsPair.dds_env(ROS_DOMAIN_ID=str(ros_domain_id))
    probe = [sys.executable, '-m', 'pam_actuator.bench.crosshost']
    with NetnsPair() as net:
        listener = net.run('b', probe + ['listen', '--seconds', '60'], env=env,
                           stdout=subprocess.PIPE, text=True)
        talker = net.run('a', probe + ['talk', '--seconds', '5', '--rate-hz', '100',
                                       '--wait-s', '30'], env=env, stdout=subprocess.PIPE,
                         text=True)
        try:
            assert 'matched' in talker.stdout.readline()
            time.sleep(WARMUP_S + 1.0)                   # the warm-up is not printed
            cut = time.monotonic()
            net.link_down()
            time.sleep(1.5)
            up = time.monotonic()
            net.link_up()
            talker.wait(30)
            time.sleep(0.5)
        finally:
            for p in (talker, listener):
                if p.poll() is None:
                    p.send_signal(2)
            heard = listener.communicate(timeout=30)[0]
            talker.wait(30)
    arrivals = [r for _, r in read_arrivals(heard.splitlines())]
    before = [r for r in arrivals if r < cut]
    # what was on its way when the link went down (a few ms) may still arrive, nothing after
    during = [r for r in arrivals if cut + 0.05 < r < up]
    after = [r for r in arrivals if r > up]
    print(f'{len(before)} before the cut, {len(during)} during it, {len(after)} after')
    assert len(before) > 50 and len(after) > 50
    assert during == []


@pytest.mark.process
@pytest.mark.skipif(REASON is not None, reason=str(REASON))
def test_static_peers_connect_namespaces_with_discovery_on_localhost_and_only_they(ros_domain_id):
    probe = [sys.executable, '-m', 'pam_actuator.bench.crosshost']
    with NetnsPair() as net:
        env = {side: NetnsPair.dds_env(ROS_DOMAIN_ID=str(ros_domain_id),
                                       ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                                       ROS_STATIC_PEERS=net.addresses[other])
               for side, other in (('a', 'b'), ('b', 'a'))}
        listener = net.run('b', probe + ['listen', '--seconds', '60'], env=env['b'],
                           stdout=subprocess.PIPE, text=True)
        talker = net.run('a', probe + ['talk', '--seconds', '1', '--rate-hz', '100',
                                       '--wait-s', '30'], env=env['a'],
                         stdout=subprocess.PIPE, text=True)
        try:
            talked = talker.communicate(timeout=60)[0]
        finally:
            listener.send_signal(2)
            heard = listener.communicate(timeout=30)[0]
    assert '"sent"' in talked, talked
    assert len(read_arrivals(heard.splitlines())) > 50
    # and without the peers, localhost discovery finds nothing across
    with NetnsPair() as net:
        env = NetnsPair.dds_env(ROS_DOMAIN_ID=str(ros_domain_id),
                                ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
        listener = net.run('b', probe + ['listen', '--seconds', '60'], env=env,
                           stdout=subprocess.PIPE, text=True)
        talker = net.run('a', probe + ['talk', '--seconds', '1', '--wait-s', '4'], env=env,
                         stdout=subprocess.PIPE, text=True)
        try:
            talked = talker.communicate(timeout=60)[0]
        finally:
            listener.send_signal(2)
            listener.communicate(timeout=30)
    assert 'no subscriber' in talked, talked
