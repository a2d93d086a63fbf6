# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""Commander-to-joint setpoint latency across a network link: two namespaces and a veth.

The commander's host is namespace ``a``, the joints' host namespace ``b``
(:class:`pam_actuator.tools.netns.NetnsPair`; DDS over UDP only, discovery on the subnet).  In
``b`` run ``joints`` joints (``bringup --composed``, the twin, real time, 500 Hz: the CPU load of
the joints' host) and a probe subscriber; in ``a`` a probe publisher sends setpoints
(``std_msgs/Float64``) at ``rate_hz`` with the publisher QoS of ``pam-actuator setpoint``
(reliable, transient local, depth 1) to a subscription with the allocator's setpoint QoS
(reliable, volatile, depth 10).  Each message carries its send time on ``CLOCK_MONOTONIC``, which
every network namespace shares: the one-way latency is the arrival's monotonic time minus it.

The probe is its own topic (``/crosshost_probe/torque_reference``), not a joint's: a send time
is no torque.  What it measures is what a joint's setpoint goes through (serialisation, UDP over
the veth, the receiving process's executor), on the joints' host under their load.

Run alone: ``python -m pam_actuator.bench.crosshost [--seconds S] [--joints N]`` prints the
figures as JSON; ``talk`` and ``listen`` are the probe's two ends.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ['crosshost_latency', 'PROBE_TOPIC']

#: The probe's topic (absolute: no joint listens to it).
PROBE_TOPIC = '/crosshost_probe/torque_reference'
#: How long the joints get to start and the probe to match, s.
STARTUP_TIMEOUT_S = 90.0


def _percentile(values: list[float], q: float) -> float:
    """The q-th percentile (0-100), linear between order statistics."""
    s = sorted(values)
    k = (len(s) - 1) * q / 100.0
    lo = int(k)
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (k - lo)


# -- the probe's two ends (run inside the namespaces) ----------------------------------------
#: Before the measured messages, messages marked -1 for this long, s: the subscriber's side
#: of the match may come after the publisher's, and the first messages then wait for a
#: retransmission (tens of ms), a start-up effect, not the link's.
WARMUP_S = 2.0


def talk(rate_hz: float, seconds: float, wait_s: float) -> int:
    """Publish the send time (monotonic s) at ``rate_hz`` for ``seconds`` once matched, after
    :data:`WARMUP_S` of messages marked -1."""
    import rclpy
    from std_msgs.msg import Float64

    from ..tools.rosutil import setpoint_qos

    rclpy.init()
    node = rclpy.create_node('crosshost_talker')
    pub = node.create_publisher(Float64, PROBE_TOPIC, setpoint_qos())
    try:
        deadline = time.monotonic() + wait_s
        while pub.get_subscription_count() < 1:
            if time.monotonic() > deadline:
                print(json.dumps({'error': f'no subscriber on {PROBE_TOPIC} in {wait_s:g} s'}),
                      flush=True)
                return 1
            time.sleep(0.02)
        print(json.dumps({'matched': True}), flush=True)
        period = 1.0 / rate_hz
        start = time.monotonic()
        k = n = 0                                # messages sent, measured ones
        while True:
            due = start + k * period
            now = time.monotonic()
            if now - start >= WARMUP_S + seconds:
                break
            if due > now:
                time.sleep(due - now)
            warm = time.monotonic() - start >= WARMUP_S
            pub.publish(Float64(data=time.monotonic() if warm else -1.0))
            k += 1
            n += warm
        print(json.dumps({'sent': n}), flush=True)
        time.sleep(0.5)                           # the last ones are on their way
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def listen(seconds: float) -> int:
    """Print one line ``sent_s received_s`` (monotonic) per probe message, for ``seconds``."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64

    from ..nodes.common import qos_setpoint_input

    rclpy.init()
    node = rclpy.create_node('crosshost_listener')
    out = sys.stdout

    def on_msg(msg) -> None:
        if msg.data < 0.0:                       # the warm-up
            return
        out.write(f'{msg.data!r} {time.monotonic()!r}\n')
        out.flush()

    node.create_subscription(Float64, PROBE_TOPIC, on_msg, qos_setpoint_input())
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def read_arrivals(lines) -> list[tuple[float, float]]:
    """(sent_s, received_s) pairs from the listener's output lines."""
    out = []
    for line in lines:
        parts = line.split()
        if len(parts) == 2:
            try:
                out.append((float(parts[0]), float(parts[1])))
            except ValueError:
                continue
    return out


# -- the measurement --------------------------------------------------------------------------
def _start_joints(net, joints: int, logs: Path, env: dict) -> list:
    """``joints`` compositions of the twin in real time at 500 Hz in namespace b."""
    from ..tools.suite import find_executable

    procs = []
    for k in range(joints):
        log = open(logs / f'joint{k}.log', 'w')
        procs.append(net.run('b', [find_executable('pam-actuator'), 'bringup', '--composed',
                                   '--namespace', f'/joint{k}'],
                             env=env, stdout=log, stderr=subprocess.STDOUT,
                             start_new_session=True))
        log.close()
    return procs


def _wait_enabled(logs: Path, joints: int, procs) -> str | None:
    """Wait until every joint's bringup says it enabled the hardware; else why not."""
    end = time.monotonic() + STARTUP_TIMEOUT_S
    while time.monotonic() < end:
        texts = [(logs / f'joint{k}.log').read_text() for k in range(joints)]
        if all('hardware interface enabled' in t for t in texts):
            return None
        for k, p in enumerate(procs):
            if p.poll() is not None:
                return f'joint{k} exited ({p.returncode}): {texts[k].strip()[-200:]}'
        time.sleep(0.2)
    return f'the joints were not enabled within {STARTUP_TIMEOUT_S:g} s'


def _stop(procs, timeout_s: float = 10.0) -> None:
    """SIGINT each, then SIGKILL what is left after ``timeout_s``."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    end = time.monotonic() + timeout_s
    for p in procs:
        try:
            p.wait(timeout=max(0.1, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def crosshost_latency(seconds: float = 10.0, rate_hz: float = 100.0, joints: int = 2) -> dict:
    """The setpoint latency from namespace a to namespace b (see the module docs).

    Returns
    -------
    dict
        ``crosshost_setpoint_latency_p50_us``, ``..._p99_us``, ``crosshost_setpoints``
        (received / sent), ``crosshost_joints``, and ``errors`` (a list: why nothing was
        measured, e.g. where network namespaces are not available).
    """
    from ..tools.netns import NetnsPair, available

    reason = available()
    if reason is not None:
        return {'errors': [f'skipped: {reason}']}
    logs = Path(tempfile.mkdtemp(prefix='pam_actuator_crosshost_'))
    env = NetnsPair.dds_env(ROS_DOMAIN_ID=str(30 + os.getpid() % 60))
    me = [sys.executable, '-m', 'pam_actuator.bench.crosshost']
    procs: list = []
    with NetnsPair() as net:
        try:
            procs = _start_joints(net, joints, logs, env)
            why = _wait_enabled(logs, joints, procs)
            if why is not None:
                return {'errors': [why]}
            listener = net.run('b', me + ['listen', '--seconds',
                                          repr(seconds + STARTUP_TIMEOUT_S + 5.0)],
                               env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                               text=True, start_new_session=True)
            procs.append(listener)
            talker = net.run('a', me + ['talk', '--rate-hz', repr(rate_hz), '--seconds',
                                        repr(seconds), '--wait-s', repr(STARTUP_TIMEOUT_S)],
                             env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                             text=True, start_new_session=True)
            procs.append(talker)
            talked, _ = talker.communicate(timeout=seconds + STARTUP_TIMEOUT_S + 10.0)
            _stop([listener])
            heard = listener.stdout.read()
        finally:
            _stop(procs)
    sent = next((json.loads(line).get('sent') for line in talked.splitlines()
                 if line.startswith('{') and '"sent"' in line), None)
    if sent is None:
        return {'errors': [f'the probe publisher sent nothing: {talked.strip()[-200:]}']}
    latencies = [(r - s) * 1e6 for s, r in read_arrivals(heard.splitlines())]
    if not latencies:
        return {'errors': [f'no probe message arrived across the veth ({sent} sent)']}
    return {'crosshost_setpoint_latency_p50_us': statistics.median(latencies),
            'crosshost_setpoint_latency_p99_us': _percentile(latencies, 99.0),
            'crosshost_setpoints': f'{len(latencies)}/{sent}', 'crosshost_joints': joints,
            'errors': []}


def main(argv: list[str] | None = None) -> int:
    """``talk``, ``listen`` or (no subcommand) the measurement, printed as JSON."""
    p = argparse.ArgumentParser(prog='python -m pam_actuator.bench.crosshost',
                                description=__doc__.split('\n\n')[0])
    p.add_argument('role', nargs='?', choices=('talk', 'listen'))
    p.add_argument('--seconds', type=float, default=10.0)
    p.add_argument('--rate-hz', type=float, default=100.0)
    p.add_argument('--wait-s', type=float, default=STARTUP_TIMEOUT_S)
    p.add_argument('--joints', type=int, default=2)
    args = p.parse_args(argv)
    if args.role == 'talk':
        return talk(args.rate_hz, args.seconds, args.wait_s)
    if args.role == 'listen':
        return listen(args.seconds)
    print(json.dumps(crosshost_latency(args.seconds, args.rate_hz, args.joints)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
