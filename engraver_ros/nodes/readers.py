"""The other end of a node's topics: matched readers, publishers, acknowledgements."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from typing import Any, ClassVar

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

__all__ = [
    'ACK_WAIT_S',
    'HistoryRenewal',
    'ReadersGate',
    'has_publisher',
    'readers_matched',
    'subscriber_nodes',
    'wait_acknowledged',
]

#: Longest wait of a stopping node for its readers to acknowledge what it published [s]:
#: a lagging recorder (niced, behind by a second of a 1 kHz run) must get everything; the
#: wait ends as soon as every reader has it (readers that stop at the same moment never
#: acknowledge, and then it costs this long once).
ACK_WAIT_S = 5.0


def readers_matched(node: Node, publishers: Iterable[Any], at_least: int = 0) -> bool:
    """Whether each of ``publishers`` has matched ``at_least`` readers and every reader
    of its topic the graph knows of that its QoS can serve: what it publishes from now on
    reaches them all, history or not (eProsima/Fast-DDS#3822: a transient-local writer's
    history does not always reach a reader that matches late)."""
    for publisher in publishers:
        matched = publisher.get_subscription_count()
        if matched < at_least:
            return False
        offered = publisher.qos_profile
        try:
            known = sum(1 for info in node.get_subscriptions_info_by_topic(
                publisher.topic_name) if _serves(offered, info.qos_profile))
        except Exception:  # graph queries fail once the context is shut down
            return False
        if matched < known:
            return False
    return True


class ReadersGate:
    """Calls ``then()`` once, when each publisher has matched its readers
    (:func:`readers_matched` with its own minimum): at once if they have, else from a
    steady-clock timer polling every POLL_S. A writer that starts a stream keeps its
    first samples (or its start) behind it.

    Attributes:
        open: whether ``then()`` has run.
    """

    #: How often the readers are looked at until they have matched [s] (wall).
    POLL_S: ClassVar[float] = 0.02

    def __init__(self, node: Node, publishers: Sequence[tuple[Any, int]],
                 then: Callable[[], None]) -> None:
        """``publishers``: (publisher, the readers it must have matched at least)."""
        self.node, self.publishers, self.then = node, tuple(publishers), then
        self.open = False
        self._timer = node.create_timer(self.POLL_S, self.poll,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.poll()

    def poll(self) -> None:
        """Open, and call ``then()``, if every publisher has its readers."""
        if self.open or not all(readers_matched(self.node, (publisher,), at_least)
                                for publisher, at_least in self.publishers):
            return
        self.open = True
        self._timer.cancel()
        self.then()


class HistoryRenewal:
    """A transient-local reader that a node joining a running graph needs the history of,
    made anew while the node waits for that history in vain.

    Fast DDS does not always deliver a writer's history to a reader that matches late
    (eProsima/Fast-DDS#3822); a new reader is a new match, and gets the history again.
    :meth:`poll` is called from a wall-clock timer: after ``renew_s`` of waiting with a
    publisher on the topic, the reader is destroyed and made again (counted ``counter``).

    Attributes:
        reader: the subscription in use (None once :meth:`close` has run).
    """

    def __init__(self, node: Node, topic: str, make: Callable[[], Any], counter: str,
                 count: Callable[[str], None], renew_s: float) -> None:
        """``make()`` subscribes to ``topic``; ``count(counter)`` counts a renewal."""
        self.node, self.topic, self.make, self.counter = node, topic, make, counter
        self.count, self.renew_s = count, renew_s
        self.reader: Any = make()
        #: wall time since when the node has waited with a publisher on the topic [s]
        self.waiting_since: float | None = None

    def poll(self, now: float, waiting: bool) -> None:
        """Renew the reader if the node has been ``waiting`` (for its history, with
        nothing received) for ``renew_s`` of wall time ``now`` [s] with a publisher."""
        if self.reader is None or not waiting or self.node.count_publishers(self.topic) < 1:
            self.waiting_since = None
        elif self.waiting_since is None:
            self.waiting_since = now
        elif now - self.waiting_since >= self.renew_s:
            self.node.destroy_subscription(self.reader)
            self.reader = self.make()
            self.count(self.counter)
            self.waiting_since = now

    def close(self) -> None:
        """Destroy the reader (not from within its own callback)."""
        if self.reader is not None:
            self.node.destroy_subscription(self.reader)
            self.reader = None


def subscriber_nodes(node: Node, topic: str) -> int:
    """How many nodes of the graph (other than ``node``) subscribe to ``topic``."""
    try:
        infos = node.get_subscriptions_info_by_topic(node.resolve_topic_name(topic))
    except Exception:  # graph queries fail once the context is shut down
        return 0
    me = (node.get_namespace(), node.get_name())
    return len({(i.node_namespace, i.node_name) for i in infos} - {me})


def _serves(offered: QoSProfile, requested: QoSProfile) -> bool:
    """Whether a writer offering ``offered`` matches a reader requesting ``requested``."""
    if requested.durability == DurabilityPolicy.TRANSIENT_LOCAL \
            and offered.durability != DurabilityPolicy.TRANSIENT_LOCAL:
        return False
    return not (requested.reliability == ReliabilityPolicy.RELIABLE
                and offered.reliability != ReliabilityPolicy.RELIABLE)


def has_publisher(node: Node, topics: Iterable[str]) -> bool:
    """Whether any of ``topics`` has a publisher that may still send: a draining node's
    test for writers (False once the context is shut down, when graph queries fail).

    A publisher of a node spun by ``node``'s own executor (one process, ``bringup
    --composed``) does not count once its readers have acknowledged every sample it
    wrote: it has nothing left to resend, and what it may still publish comes from a
    callback that the drain's own spin serves.
    """
    try:
        names = {node.resolve_topic_name(topic) for topic in topics}
        settled = _settled_neighbours(node, names)
        return any((info.node_namespace, info.node_name) not in settled
                   for name in names for info in node.get_publishers_info_by_topic(name))
    except Exception:  # graph queries fail once the context is shut down
        return False


def _settled_neighbours(node: Node, topics: set[str]) -> set[tuple[str, str]]:
    """(namespace, name) of the other nodes on ``node``'s executor whose publishers on
    ``topics`` have every sample acknowledged by their readers now."""
    from rclpy.duration import Duration

    executor = node.executor
    settled = set()
    for other in executor.get_nodes() if executor is not None else ():
        if other is not node and all(publisher.wait_for_all_acked(Duration())
                                     for publisher in other.publishers
                                     if publisher.topic_name in topics):
            settled.add((other.get_namespace(), other.get_name()))
    return settled


def wait_acknowledged(node: Node, timeout_s: float = ACK_WAIT_S,
                      status: bool = False) -> list[str]:
    """Wait until the reliable readers have received what ``node`` published (bounded).

    A DDS writer that is destroyed drops the samples a reader has not acknowledged yet
    (a lagging recorder's): a stopping node waits for them first, so the recorder's
    drain finds them in its own queues. The data topics only, unless ``status``: then
    /diagnostics too, whose final sample carries what the node ran to the recorder (else a
    plant stopped while the recorder lags can leave the bag's last status short of its
    last steps). Reliable readers acknowledge on receipt, bringup's monitor included, whether
    or not they take the sample.
    A reader that does not take its samples (a KEEP_ALL queue full) or that stops at
    the same moment never acknowledges: hence the bound.

    Returns:
        The topics still unacknowledged after ``timeout_s`` in all.
    """
    from rclpy.duration import Duration

    deadline = time.monotonic() + timeout_s
    late = []
    for publisher in list(node.publishers):
        if publisher.topic_name in ('/rosout', '/parameter_events') or (
                publisher.topic_name == '/diagnostics' and not status):
            continue
        left = max(0.0, deadline - time.monotonic())
        if not publisher.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
            late.append(publisher.topic_name)
    return late

