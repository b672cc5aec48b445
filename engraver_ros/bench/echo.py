"""The platform's floor for the graph: a JointState echo between two rclpy processes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from typing import Any

from ..launcher.dds import graph_env

__all__ = ['measure_echo']

#: Topics of the echo (on a private domain: see measure_echo).
PING, PONG = 'engraver_echo/ping', 'engraver_echo/pong'
#: This module, as the two processes run it.
ECHO_MODULE = 'engraver_ros.bench.echo'


def _setup(name: str) -> tuple[Any, Any, Any]:
    """rclpy initialized, a node, its EventsExecutor and a future that never completes."""
    import rclpy
    from rclpy.experimental.events_executor import EventsExecutor
    from rclpy.task import Future

    rclpy.init()
    node = rclpy.create_node(name, start_parameter_services=False)
    executor = EventsExecutor()
    executor.add_node(node)
    return node, executor, Future()  # type: ignore[no-untyped-call]


def _pong(duration_s: float) -> None:
    """Echo every ping back at once, for ``duration_s`` [s] of wall time or until no ping
    came for a second after the first; print this process's CPU time from the first ping
    to the last [s] (every thread: DDS's too) as JSON."""
    import rclpy
    from sensor_msgs.msg import JointState

    from ..nodes.qos import LIVE_QOS
    node, executor, never = _setup('engraver_echo_pong')
    pub = node.create_publisher(JointState, PONG, LIVE_QOS)
    cpu: list[float] = []  # at the first ping, and after the latest echo
    heard = [0.0]

    def echo(msg: JointState) -> None:
        if not cpu:
            cpu.append(_own_cpu_s())
        pub.publish(msg)
        heard[0] = time.monotonic()
        cpu[1:] = [_own_cpu_s()]

    node.create_subscription(JointState, PING, echo, LIVE_QOS)
    end = time.monotonic() + duration_s
    try:
        while rclpy.ok() and time.monotonic() < end:
            executor.spin_until_future_complete(never, timeout_sec=0.2)
            if len(cpu) == 2 and time.monotonic() - heard[0] > 1.0:
                break
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(json.dumps({'pong_cpu_s': cpu[-1] - cpu[0] if cpu else 0.0}), flush=True)


def _ping(count: int, rate_hz: float | None) -> tuple[list[float], float]:
    """Round trips [s] of ``count`` pings, one per period (``rate_hz``) or back to back,
    and this process's CPU time over them [s] (every thread: DDS's too)."""
    import rclpy
    from sensor_msgs.msg import JointState

    from ..nodes.messages import joint_state
    from ..nodes.qos import LIVE_QOS
    node, executor, never = _setup('engraver_echo_ping')
    pub = node.create_publisher(JointState, PING, LIVE_QOS)
    back: list[float] = []
    node.create_subscription(JointState, PONG, lambda _m: back.append(time.perf_counter()),
                             LIVE_QOS)
    try:
        deadline = time.monotonic() + 20.0
        while pub.get_subscription_count() < 1 or node.count_publishers(PONG) < 1:
            if time.monotonic() > deadline:
                raise RuntimeError('echo: the pong process did not match within 20 s')
            executor.spin_once(timeout_sec=0.05)
        time.sleep(0.5)  # let both ends finish matching
        msg = joint_state(0, (0.4, 0.4, 0.4), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        rtt: list[float] = []
        cpu0 = _own_cpu_s()
        tick = time.perf_counter()
        for _ in range(count):
            if rate_hz is not None:  # idle until the next period, as the realtime plant
                tick += 1.0 / rate_hz
                while (rest := tick - time.perf_counter()) > 0.0:
                    executor.spin_until_future_complete(never, timeout_sec=rest)
            n = len(back)
            sent = time.perf_counter()
            pub.publish(msg)
            end = sent + 1.0
            while len(back) == n and time.perf_counter() < end:
                executor.spin_once(timeout_sec=0.01)
            if len(back) > n:
                rtt.append(back[-1] - sent)
        return rtt, _own_cpu_s() - cpu0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def measure_echo(count: int = 3000, rate_hz: float | None = 1000.0) -> dict[str, float]:
    """Round-trip time of a JointState through a second rclpy process and back.

    The least any two-process control loop of this graph can take on this machine: the
    pong process republishes each message at once (EventsExecutor, the graph's QoS,
    synchronous publication as bringup sets it). ``rate_hz`` paces the pings as the
    realtime plant's ticks (each process idles between them); None sends them back to
    back, as in lockstep. Both ends are separate processes started here.

    Returns:
        Round trips done and their p50, p99 and max [ms], and the CPU time per round
        trip [us] of both processes and of the pong alone (all their threads, over the
        pings; the pong takes and publishes one message as a node of the graph does).

    Raises:
        RuntimeError: the two processes did not match or no round trip completed.
    """
    env = graph_env()  # as bringup's nodes
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    pong = subprocess.Popen([sys.executable, '-m', ECHO_MODULE, 'pong'], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        ping = subprocess.run([sys.executable, '-m', ECHO_MODULE, 'ping', str(count),
                               str(rate_hz or 0.0)], env=env, capture_output=True, text=True,
                              timeout=60.0 + 0.01 * count)
        if ping.returncode == 0:  # the pong ends a second after the last ping
            pong_out, _ = pong.communicate(timeout=15.0)
    finally:
        if pong.poll() is None:
            pong.terminate()
            pong.wait(timeout=10.0)
    if ping.returncode != 0:
        raise RuntimeError(f'echo: {ping.stderr.strip().splitlines()[-1:] or ping.returncode}')
    out: dict[str, float] = json.loads(ping.stdout)
    trips = max(out['round_trips'], 1.0)
    pong_cpu_s = float(json.loads(pong_out.strip().splitlines()[-1])['pong_cpu_s'])
    out['cpu_us_per_round_trip'] = (out.pop('ping_cpu_s') + pong_cpu_s) / trips * 1e6
    out['pong_cpu_us_per_round_trip'] = pong_cpu_s / trips * 1e6
    return out


def _own_cpu_s() -> float:
    """This process's CPU time, user and system, all threads [s]."""
    t = os.times()
    return t.user + t.system


def _summary(rtt_s: list[float]) -> dict[str, float]:
    import numpy as np
    if not rtt_s:
        raise RuntimeError('echo: no round trip completed')
    rtt = np.array(rtt_s) * 1e3
    return {'round_trips': float(rtt.size), 'rtt_p50_ms': float(np.percentile(rtt, 50)),
            'rtt_p99_ms': float(np.percentile(rtt, 99)), 'rtt_max_ms': float(rtt.max())}


if __name__ == '__main__':
    if sys.argv[1:2] == ['pong']:
        _pong(120.0)
    elif sys.argv[1:2] == ['ping'] and len(sys.argv) == 4:
        rate = float(sys.argv[3])
        trips, cpu_s = _ping(int(sys.argv[2]), rate if rate > 0 else None)
        print(json.dumps({**_summary(trips), 'ping_cpu_s': cpu_s}))
    else:
        sys.exit(f'usage: python -m {ECHO_MODULE} pong | ping COUNT RATE_HZ (0: back to back)')
