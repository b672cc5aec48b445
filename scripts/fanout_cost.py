"""CPU per message of one rclpy writer and K reader processes: bursts against paced.

A measurement of the platform behind docs/graph.md ("Issue 11"), not part of the package:
on this virtual machine a message costs its writer and each reader several times more
CPU when the processes idle between messages (each one a wake-up) than in a burst.

    . scripts/env.sh
    python3 scripts/fanout_cost.py [READERS] [COUNT]

Prints, for bursts (back to back) and paced at 1 kHz (a 0.5 ms sleep between messages,
its own CPU subtracted), the writer's CPU per publish [us] (thread time) and each reader
process's CPU per message [us] (all its threads, /proc). Raw CDR bytes both ways, reliable
transient-local writer of depth 10000, readers as the graph's (KEEP_LAST 100000).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

from engraver_ros.launcher.dds import graph_env

TOPIC = 'engraver_fanout'


def _qos(depth: int) -> object:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _process_cpu_s(pid: int) -> float:
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def reader() -> None:
    """Take every message (raw) until terminated, as a node of the graph does."""
    import rclpy
    from rclpy.experimental.events_executor import EventsExecutor
    from rclpy.task import Future
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node(f'fanout_reader_{os.getpid()}')
    node.create_subscription(JointState, TOPIC, lambda _raw: None, _qos(100_000), raw=True)
    executor = EventsExecutor()
    executor.add_node(node)
    never = Future()  # type: ignore[no-untyped-call]
    try:
        while True:
            executor.spin_until_future_complete(never, timeout_sec=0.1)
    except BaseException:
        pass


def writer(readers: list[int], count: int) -> dict[str, object]:
    """Publish ``count`` messages back to back, then ``count`` paced; the CPU figures."""
    import rclpy
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node('fanout_writer')
    pub = node.create_publisher(JointState, TOPIC, _qos(10_000))
    deadline = time.monotonic() + 30.0
    while pub.get_subscription_count() < len(readers) and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)
    msg = JointState(name=['gantry_x', 'gantry_y', 'rod_1', 'rod_2', 'rod_3'],
                     position=[0.1] * 5, velocity=[0.2] * 5, effort=[0.3] * 5)
    data = serialize_message(msg)
    out: dict[str, object] = {'readers': len(readers), 'messages': count}
    for label, pause_s in (('burst', 0.0), ('paced_1khz', 0.0005)):
        base = 0.0
        if pause_s:
            start = time.thread_time()
            for _ in range(count):
                time.sleep(pause_s)
            base = (time.thread_time() - start) / count
        before = [_process_cpu_s(p) for p in readers]
        start = time.thread_time()
        for _ in range(count):
            pub.publish(data)
            if pause_s:
                time.sleep(pause_s)
        used = (time.thread_time() - start) / count - base
        time.sleep(1.0)  # the readers take the last ones
        after = [_process_cpu_s(p) for p in readers]
        out[f'{label}_writer_us_per_message'] = round(used * 1e6, 1)
        out[f'{label}_reader_us_per_message'] = [round((b - a) / count * 1e6, 1)
                                                 for a, b in zip(before, after, strict=True)]
        if pause_s:
            out['paced_sleep_alone_us'] = round(base * 1e6, 1)
    node.destroy_node()
    rclpy.try_shutdown()
    return out


def main() -> int:
    """Start the readers, measure, stop them."""
    if sys.argv[1:2] == ['reader']:
        reader()
        return 0
    k = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    count = int(sys.argv[2]) if len(sys.argv) > 2 else 3000
    env = graph_env()  # as bringup's nodes
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.update(env)
    procs = [subprocess.Popen([sys.executable, __file__, 'reader'], env=env) for _ in range(k)]
    try:
        print(json.dumps(writer([p.pid for p in procs], count), indent=1))
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait()
    return 0


if __name__ == '__main__':
    sys.exit(main())
