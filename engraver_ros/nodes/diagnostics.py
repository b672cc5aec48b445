"""A node's counters, values and status, published on /diagnostics."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any, ClassVar

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from ..contract import stamp_ns
from .stamps import to_time

__all__ = ['Diagnostics']


class Diagnostics:
    """Counters and values of one node, published on /diagnostics as one DiagnosticStatus."""

    #: Shortest wall time between two log lines of throttled status messages [s].
    LOG_PERIOD_S: ClassVar[float] = 1.0
    #: Shortest wall time between two log lines of refusals of one counter [s].
    REFUSAL_LOG_S: ClassVar[float] = 1.0

    LEVELS: ClassVar[dict[str, int]] = {'OK': DiagnosticStatus.OK, 'WARN': DiagnosticStatus.WARN,
              'ERROR': DiagnosticStatus.ERROR, 'STALE': DiagnosticStatus.STALE}

    def __init__(self, node: Node, period_s: float = 0.5,
                 refresh: Callable[[], None] | None = None) -> None:
        """Publish every ``period_s`` (wall); ``refresh`` updates the values just before."""
        self.node = node
        self.refresh = refresh
        self.name = f'engraver_ros: {node.get_fully_qualified_name()}'
        self.level = 'OK'
        self.message = 'starting'
        self.counters: dict[str, int] = {}
        self.values: dict[str, str] = {}
        self.publisher = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # wall (steady) time: a status must go on when sim time stops (end of a run)
        self.timer = node.create_timer(period_s, self.publish,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.stamp = 0
        self._logged_at = -math.inf
        #: counter -> wall time [s] its refusal was last logged
        self.refusals: dict[str, float] = {}
        #: the topic and message being received (set by subscribe_decoded), for the
        #: explanation of a refusal
        self.receiving: tuple[str, Any] = ('', None)

    def count(self, key: str, n: int = 1) -> None:
        """Add ``n`` to counter ``key``."""
        self.counters[key] = self.counters.get(key, 0) + n

    def set(self, level: str, message: str, throttle: bool = False) -> None:
        """Set the status level (OK, WARN, ERROR, STALE) and message, and log a change.

        A change of level or message is logged when it happens; ``throttle``: a message
        that names the step or a wait's length, new at every step, is logged at most once
        per LOG_PERIOD_S at the same level.
        """
        now = time.monotonic()
        if level != self.level or (message != self.message and (
                not throttle or now - self._logged_at >= self.LOG_PERIOD_S)):
            self._logged_at = now
            # rclpy's logger wants one severity per call site: one call per level.
            log = self.node.get_logger()
            if level == 'ERROR':
                log.error(message)
            elif level in ('WARN', 'STALE'):
                log.warning(message)
            else:
                log.info(message)
        self.level, self.message = level, message

    def drop(self, reason: str, err: Exception) -> None:
        """Count a refused message under ``dropped_<reason>`` (with a BadMessage's own
        reason appended) and explain it: the first of each counter at once, as an ERROR
        line and in the values on /diagnostics (``first <counter>``: topic, its
        publishers, stamp and why), published now; later ones at most once per
        REFUSAL_LOG_S, with their count. What is refused changes nothing else."""
        own = getattr(err, 'reason', '')
        key = f'dropped_{reason}_{own}' if own else f'dropped_{reason}'
        self.count(key)
        now = time.monotonic()
        log = self.node.get_logger()
        if key not in self.refusals:
            text = self._describe_refusal(err)
            self.refusals[key] = now
            self.values[f'first {key}'] = text
            log.error(f'refused {text} (counted as {key})')
            self.publish()
        elif now - self.refusals[key] >= self.REFUSAL_LOG_S:
            self.refusals[key] = now
            log.warning(f'{self.counters[key]} messages refused so far ({key}); the latest: '
                        f'{err}')

    def _describe_refusal(self, err: Exception) -> str:
        """The topic being received, who publishes it, the message's stamp, and why."""
        topic, msg = self.receiving
        if not topic:
            return str(err)
        try:
            nodes = sorted({f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                            for i in self.node.get_publishers_info_by_topic(
                                self.node.resolve_topic_name(topic))})
        except Exception:  # graph queries fail once the context is shut down
            nodes = []
        source = (f'from {nodes[0]}' if len(nodes) == 1 else
                  f'from one of {", ".join(nodes)}' if nodes else 'from a publisher no '
                  'longer on the graph')
        header = getattr(msg, 'header', None)
        stamp = getattr(header, 'stamp', None) or getattr(msg, 'clock', None)
        when = ('' if stamp is None else
                f' stamped {stamp_ns(stamp) * 1e-9:.4f} s ({stamp_ns(stamp)} ns)')
        return f'{topic} {source}{when}: {err}'

    def publish(self) -> None:
        """Publish the status now (also called by the node's timer)."""
        if self.refresh is not None:
            self.refresh()
        status = DiagnosticStatus(level=self.LEVELS[self.level], name=self.name,
                                  message=self.message,
                                  hardware_id=self.node.get_name())
        items = {**{k: str(v) for k, v in sorted(self.counters.items())}, **self.values}
        status.values = [KeyValue(key=k, value=v) for k, v in items.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = to_time(self.stamp)
        self.publisher.publish(msg)

