"""A test client of the Foxglove WebSocket protocol (the `websockets` package): it connects,
subscribes, reads the binary frames and sends requests, as the Foxglove app does."""

from __future__ import annotations

import json
import socket
import struct
import threading
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

from engraver_ros.bridge import PROTOCOL

#: Binary opcodes, server to client and client to server.
MESSAGE_DATA, TIME = 0x01, 0x02
CLIENT_MESSAGE_DATA = 0x01


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


def wait_for(condition: Callable[[], bool], timeout_s: float = 60.0) -> bool:
    """Poll ``condition`` every 20 ms until true or ``timeout_s`` [s] of wall time."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.02)
    return condition()


class FoxgloveClient:
    """One connection; a thread reads every frame into the attributes below until
    :meth:`stop_reading` (``stuck=True``: its socket's receive buffer and its queue small,
    so that a client that stops reading soon holds the server's frames back)."""

    def __init__(self, port: int, stuck: bool = False, timeout_s: float = 90.0) -> None:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                sock = socket.create_connection(('127.0.0.1', port), timeout=5.0)
                if stuck:
                    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
                self.ws: ClientConnection = connect(
                    f'ws://127.0.0.1:{port}', sock=sock, subprotocols=[PROTOCOL],
                    compression=None, max_queue=1 if stuck else 100_000,
                    open_timeout=10.0, close_timeout=0.2 if stuck else 10.0,
                ).__enter__()  # as a context manager, closed by close()
                break
            except (OSError, TimeoutError):
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        self.lock = threading.Lock()
        self.server_info: dict[str, Any] = {}
        self.channels: dict[int, dict[str, Any]] = {}  # channel id -> advertisement now
        self.advertised: dict[int, dict[str, Any]] = {}  # every advertisement seen
        self.subscriptions: dict[int, int] = {}  # subscription id -> channel id
        self.messages: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
        self.times: list[int] = []
        self.statuses: list[dict[str, Any]] = []
        self.parameters: dict[str | None, list[dict[str, Any]]] = defaultdict(list)
        self.closed = False
        self._next = 1
        self._stuck = threading.Event()
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        try:
            for frame in self.ws:
                if self._stuck.is_set():
                    return  # never reads again: the frames stay in the socket
                self._handle(frame)
        except ConnectionClosed:
            pass
        self.closed = True

    def stop_reading(self) -> None:
        """Read nothing more (a viewer that hangs)."""
        self._stuck.set()

    def _handle(self, frame: str | bytes) -> None:
        with self.lock:
            if isinstance(frame, bytes):
                if frame[0] == MESSAGE_DATA:
                    sub, log_time = struct.unpack_from('<IQ', frame, 1)
                    topic = self.advertised[self.subscriptions[sub]]['topic']
                    self.messages[topic].append((log_time, frame[13:]))
                elif frame[0] == TIME:
                    self.times.append(struct.unpack_from('<Q', frame, 1)[0])
                return
            msg = json.loads(frame)
            op = msg['op']
            if op == 'serverInfo':
                self.server_info = msg
            elif op == 'advertise':
                for channel in msg['channels']:
                    self.channels[channel['id']] = self.advertised[channel['id']] = channel
            elif op == 'unadvertise':
                for cid in msg['channelIds']:
                    self.channels.pop(cid, None)
            elif op == 'status':
                self.statuses.append(msg)
            elif op == 'parameterValues':
                self.parameters[msg.get('id')].append(msg)

    def send(self, **msg: Any) -> None:
        self.ws.send(json.dumps(msg))

    def channel(self, topic: str) -> dict[str, Any] | None:
        """The advertisement of ``topic`` (the latest, also once withdrawn)."""
        with self.lock:
            return next((c for c in reversed(self.advertised.values())
                         if c['topic'] == topic), None)

    def subscribe(self, *topics: str) -> None:
        subs = []
        for topic in topics:
            channel = self.channel(topic)
            assert channel is not None, f'{topic} not advertised: {self.topics()}'
            self.subscriptions[self._next] = channel['id']
            subs.append({'id': self._next, 'channelId': channel['id']})
            self._next += 1
        self.send(op='subscribe', subscriptions=subs)

    def topics(self) -> list[str]:
        with self.lock:
            return sorted(c['topic'] for c in self.channels.values())

    def request_parameters(self, op: str, request_id: str, **fields: Any) -> dict[str, Any]:
        """Send a getParameters or setParameters; return its answer (parameterValues)."""
        self.send(op=op, id=request_id, **fields)
        assert wait_for(lambda: bool(self.parameters.get(request_id)), 60.0), request_id
        return self.parameters[request_id][0]

    def advertise(self, channel_id: int, topic: str, schema_name: str) -> None:
        self.send(op='advertise', channels=[{'id': channel_id, 'topic': topic,
                                             'encoding': 'cdr', 'schemaName': schema_name}])

    def publish(self, channel_id: int, raw: bytes) -> None:
        self.ws.send(bytes([CLIENT_MESSAGE_DATA]) + struct.pack('<I', channel_id) + raw)

    def error_statuses(self) -> list[str]:
        with self.lock:
            return [s['message'] for s in self.statuses if s['level'] == 2]

    def close(self) -> None:
        self.ws.__exit__(None, None, None)
