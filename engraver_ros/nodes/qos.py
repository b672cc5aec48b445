"""The graph's QoS profiles and run modes, and the reader events that report a QoS mismatch."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .diagnostics import Diagnostics

__all__ = [
    'DATA_QOS',
    'JOIN_QOS',
    'LIVE_DATA_QOS',
    'LIVE_QOS',
    'LIVE_TOPICS',
    'LOCKSTEP_QOS',
    'PUSH_QOS',
    'READER_DEPTH',
    'READER_QOS',
    'REALTIME_QOS',
    'REFERENCE_QOS',
    'control_qos',
    'qos_events',
]

#: Data streams: reliable, deep enough that a reader may lag seconds at 1 kHz and lose
#: nothing, and kept by the writer for readers that match late (a recorder whose discovery
#: of one writer finishes after the first samples still gets them).
DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Writers whose readers are all matched before the first sample (the writer waits for
#: them: ``wait_for_readers``): reliable and deep for resends to a reader that lags, but
#: volatile, so that a reader that comes later (``ros2 topic echo``) gets the current
#: samples, not seconds-old history. nc/status and the rod force commands.
LIVE_DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
#: The topics the graph writes with LIVE_DATA_QOS (their readers ask volatile).
LIVE_TOPICS = ('nc/status', 'rod_forces/command', 'rod_forces/received',
               'disturbance/received')

#: History depth of every reader: deep enough that a flood from another writer (10,000
#: samples in a second) cannot push the graph's own samples out of a reader that lags.
#: KEEP_LAST, not KEEP_ALL: rmw_fastrtps caps a KEEP_ALL reader at 5,000 samples and
#: refuses the rest, which then come only by slow reliable resends; here a recorder lost
#: the last quarter of two topics that way (ros2/rmw#385). Memory grows only as used.
READER_DEPTH = 100_000

#: Readers of the data and reference streams, transient local, to get what was published
#: before they matched.
READER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=READER_DEPTH,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Readers on the control path (controller's states, plant's commands): live data only.
LIVE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

#: The same readers in realtime: the latest sample only (an older one is of no use).
REALTIME_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)


#: Lockstep readers on the control path: live samples, a queue deep enough that a flood
#: from a second writer cannot push the plant's sample out (READER_DEPTH).
LOCKSTEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=READER_DEPTH,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)

#: A controller that joins (or rejoins) a running lockstep graph: the newest state the
#: plant published, from its writer's history (the plant waits for its answer).
JOIN_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def control_qos(mode: str) -> QoSProfile:
    """QoS of the control path's readers: every sample in lockstep, the latest in realtime."""
    return REALTIME_QOS if mode == 'realtime' else LOCKSTEP_QOS


#: The plant's reader of pushes from outside (disturbance/wrench): rclpy's default.
PUSH_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

#: References are produced ahead of the plant: keep them for late joiners too.
REFERENCE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)


#: What a publisher must change when a graph reader refuses its QoS, by policy.
_QOS_FIX = {
    'durability': 'publish it transient local (DurabilityPolicy.TRANSIENT_LOCAL, depth '
                  '10000), as the graph\'s own writer of this topic does',
    'reliability': 'publish it reliable (ReliabilityPolicy.RELIABLE)',
}


def qos_events(node: Node, topic: str, pending: Callable[[], bool] | None = None) -> Any:
    """Event callbacks of a subscription that report a QoS mismatch loudly: the node's
    Diagnostics (``node.diagnostics``, when it has one by then) counts
    ``incompatible_qos`` and goes to ERROR naming the topic and the policy, so that
    /diagnostics, the bag and bringup show it (rclpy alone only logs a warning). A writer
    that offers less than the reader asks (volatile against transient local, best effort
    against reliable) never delivers to it. ``pending()`` true: the node adapts to it
    (the recorder, to a topic's first publishers), nothing is reported."""
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.qos import QoSPolicyKind

    def on_incompatible(info: Any) -> None:
        if pending is not None and pending():
            return
        try:
            policy = QoSPolicyKind(info.last_policy_kind).name.lower()
        except ValueError:
            policy = str(info.last_policy_kind)
        diagnostics = getattr(node, 'diagnostics', None)
        if isinstance(diagnostics, Diagnostics):
            diagnostics.count('incompatible_qos')
            text = (f'incompatible QoS on {topic}: a publisher offers less {policy} than '
                    f'this reader requests; it is not received ({info.total_count} '
                    f'publisher(s) so far); {_QOS_FIX.get(policy, "match its QoS")}')
            diagnostics.set('ERROR', text)
            key = f'first incompatible_qos {topic}'
            if key not in diagnostics.values:  # bringup prints it at once
                diagnostics.values[key] = text
                diagnostics.publish()

    return SubscriptionEventCallbacks(incompatible_qos=on_incompatible)

