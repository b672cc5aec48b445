"""What the bridge lets a client do: the address it listens on, the topics a client may
publish, the send buffer per client and the SDK's reports of slow clients (no rclpy)."""

from __future__ import annotations

import logging
import re
import threading
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

__all__ = [
    'DEFAULT_BACKLOG',
    'DEFAULT_CLIENT_TOPICS',
    'LOCAL_HOST',
    'ClientTopics',
    'SdkEvents',
    'host_warning',
]

#: The address the bridge listens on unless told otherwise: this machine only.
LOCAL_HOST = '127.0.0.1'
#: The topics a client may publish by default: a push at the tool tip, as by hand.
DEFAULT_CLIENT_TOPICS = ('disturbance/wrench',)
#: Messages buffered per client before the oldest data message is dropped (the SDK's
#: default; its control queue, time and status among it, is as long, and a client that
#: lets it fill is disconnected).
DEFAULT_BACKLOG = 1024


def host_warning(host: str) -> str | None:
    """The warning to print for listening on ``host``, or None for 127.0.0.1."""
    if host == LOCAL_HOST:
        return None
    return (f'the Foxglove bridge listens on {host}, not {LOCAL_HOST}: any machine that '
            'reaches this address can watch the run, set the nodes\' parameters and publish '
            'on the client topics (there is no authentication)')


@dataclass(frozen=True)
class ClientTopics:
    """The allow-list of client publishing: resolved topic name -> its message type."""

    types: Mapping[str, str]

    @classmethod
    def of(cls, topics: Sequence[str], resolve: Mapping[str, str],
           known: Mapping[str, str]) -> ClientTopics:
        """The allow-list of ``topics`` (graph names), each resolved by ``resolve`` and
        typed by ``known`` (the graph's topic table).

        Raises:
            ValueError: a topic is not one of the graph's, or is one the graph's own nodes
                write on the control path (a client must never stand in for them).
        """
        unknown = [t for t in topics if t not in known]
        if unknown:
            raise ValueError(f'client topics: {", ".join(unknown)} not a topic of the graph '
                             f'(known: {", ".join(known)})')
        forbidden = [t for t in topics if t in _GRAPH_WRITTEN]
        if forbidden:
            raise ValueError(f'client topics: {", ".join(forbidden)} written by the graph '
                             'itself (a client may publish pushes, not states, commands, '
                             'references, sim time or the graph\'s reports)')
        return cls({resolve[t]: known[t] for t in topics})

    def refusal(self, topic: str, encoding: str, schema_name: str) -> str | None:
        """Why a client's channel (resolved topic, message encoding, schema name) is
        refused, or None when it may publish."""
        allowed = ', '.join(self.types) or 'none'
        if topic not in self.types:
            return (f'client publishing on {topic} refused: not on the bridge\'s allow-list '
                    f'(client_topics: {allowed})')
        if encoding != 'cdr':
            return (f'client publishing on {topic} refused: encoding {encoding!r}, the '
                    'bridge takes cdr only (the app publishes cdr when the server offers '
                    'only cdr)')
        if schema_name != self.types[topic]:
            return (f'client publishing on {topic} refused: schema {schema_name!r}, the '
                    f'topic is {self.types[topic]}')
        return None


#: Topics only the graph's nodes write: never on a client allow-list.
_GRAPH_WRITTEN = frozenset({
    '/clock', 'tip/reference', 'joint_reference', 'joint_states', 'rod_forces/command',
    'rod_forces/received', 'tip/state', 'disturbance/applied', 'disturbance/received',
    'cutting/force', 'nc/status',
    '/diagnostics', '/parameter_events', '/rosout'})

#: The SDK's log line when a client's send buffer is full (its oldest data message goes).
_FULL = re.compile(r'outbox for client (\S+) full')
#: The SDK's log lines of a client coming and going.
_JOINED = re.compile(r'Registered client (\S+)')
_LEFT = re.compile(r'Unregistered client (\S+)')


class SdkEvents(logging.Handler):
    """The Foxglove SDK's own log (Python logging, from its threads), counted and kept
    for the node to report: clients joining and leaving, send buffers running full.

    The SDK drops a slow client's oldest data messages itself and says so now and then
    (``outbox for client ... full``), not once per message and not how many: the count
    here is of those reports. Records are kept (at most ``keep``) until :meth:`take`.
    """

    def __init__(self, keep: int = 1000) -> None:
        super().__init__(logging.INFO)
        self._lock_events = threading.Lock()
        self._records: deque[tuple[str, str]] = deque(maxlen=keep)
        #: counters: outbox_full_events, clients_joined, clients_left, sdk_warnings
        self.counts = {'outbox_full_events': 0, 'clients_joined': 0, 'clients_left': 0,
                       'sdk_warnings': 0}
        #: clients connected now (their address)
        self.clients: set[str] = set()

    def emit(self, record: logging.LogRecord) -> None:
        """Count and keep one SDK record (called on the SDK's threads)."""
        text = record.getMessage()
        with self._lock_events:
            if (m := _FULL.search(text)) is not None:
                self.counts['outbox_full_events'] += 1
                level = 'WARN'
                text = (f'client {m.group(1)} does not keep up: its send buffer is full and '
                        'its oldest data messages are dropped (for it alone; the run is '
                        'not affected)')
            elif (m := _LEFT.search(text)) is not None:
                self.counts['clients_left'] += 1
                self.clients.discard(m.group(1))
                level = 'INFO'
            elif (m := _JOINED.search(text)) is not None:
                self.counts['clients_joined'] += 1
                self.clients.add(m.group(1))
                level = 'INFO'
            elif record.levelno >= logging.WARNING:
                self.counts['sdk_warnings'] += 1
                level = 'ERROR' if record.levelno >= logging.ERROR else 'WARN'
            else:
                return
            self._records.append((level, f'foxglove: {text}'))

    def take(self) -> list[tuple[str, str]]:
        """The records (level, text) since the last call, oldest first."""
        with self._lock_events:
            out = list(self._records)
            self._records.clear()
        return out

    def install(self) -> None:
        """Receive the SDK's log (logger ``foxglove``), and start the SDK's logging, at
        INFO, without a handler on the root logger (nothing printed twice)."""
        import foxglove

        for name in ('foxglove', 'foxglove_py'):  # the SDK's and its Python binding's
            logger = logging.getLogger(name)
            logger.addHandler(self)
            logger.setLevel(logging.INFO)
            logger.propagate = False
        root = logging.getLogger()
        if not root.handlers:  # set_log_level would otherwise add one that prints all
            root.addHandler(logging.NullHandler())
        foxglove.set_log_level('INFO')

    def uninstall(self) -> None:
        """Stop receiving the SDK's log."""
        for name in ('foxglove', 'foxglove_py'):
            logging.getLogger(name).removeHandler(self)
