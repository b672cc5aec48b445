"""Reading a bag: its summary and one topic's messages, decoded."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2 import ReaderError

from .errors import BagError
from .metadata import check_bag_dir, read_metadata

__all__ = ['BagSummary', 'read_messages', 'read_summary']


@dataclass(frozen=True)
class BagSummary:
    """What a bag holds, from its metadata and index.

    Attributes:
        path: Folder of the bag.
        storage: Storage plugin (``mcap`` or ``sqlite3``).
        counts: Messages per topic.
        types: Message type per topic.
        custom_data: The metadata's custom_data.
        start_ns: Timestamp of the first message [ns].
        end_ns: Timestamp of the last message [ns].
        duration_ns: ``end_ns - start_ns`` [ns].
    """

    path: Path
    storage: str
    counts: dict[str, int] = field(default_factory=dict)
    types: dict[str, str] = field(default_factory=dict)
    custom_data: dict[str, str] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0
    duration_ns: int = 0

    @property
    def message_count(self) -> int:
        """Messages in the bag, all topics."""
        return sum(self.counts.values())


def read_summary(path: str | Path) -> BagSummary:
    """Summarize the bag at ``path``: topics, types, counts, time span and custom_data.

    Raises:
        BagError: The path is missing, is not a rosbag2 bag, cannot be read, or the bag
            holds no messages.
    """
    path = Path(path)
    check_bag_dir(path)
    try:
        with AnyReader([path]) as reader:
            topics = reader.topics
            counts = {name: info.msgcount for name, info in topics.items()}
            types = {name: info.msgtype or '' for name, info in topics.items()}
            total = reader.message_count
            start = reader.start_time if total else 0
            end = reader.end_time - 1 if total else 0  # rosbags' end is one past the last
    except (AnyReaderError, ReaderError, OSError, KeyError, ValueError) as err:
        raise BagError(f'{path} is not a readable bag: {err}') from err
    if total == 0:
        raise BagError(f'bag {path} is empty: it holds no messages')
    info = read_metadata(path)
    custom = info.get('custom_data') or {}
    return BagSummary(path=path, storage=str(info.get('storage_identifier', '')),
                      counts=counts, types=types,
                      custom_data={str(k): str(v) for k, v in dict(custom).items()},
                      start_ns=start, end_ns=end, duration_ns=end - start)


def read_messages(path: str | Path, topic: str) -> list[tuple[int, Any]]:
    """The messages of one topic of a bag, in time order, decoded.

    Args:
        path: Folder of the bag.
        topic: Topic name as stored (absolute); a relative name also matches '/' + name.

    Returns:
        (timestamp [ns], message) pairs; messages are rosbags' dataclasses with the same
        fields as the ROS messages.

    Raises:
        BagError: The path is not a readable bag, the topic is not in it, or a message
            cannot be decoded.
    """
    path = Path(path)
    check_bag_dir(path)
    try:
        with AnyReader([path]) as reader:
            names = {c.topic for c in reader.connections}
            name = topic if topic in names or topic.startswith('/') else f'/{topic}'
            connections = [c for c in reader.connections if c.topic == name]
            if not connections:
                raise BagError(f'bag {path} has no topic {topic} '
                               f'(topics: {", ".join(sorted(names))})')
            return [(timestamp, reader.deserialize(raw, connection.msgtype))
                    for connection, timestamp, raw in reader.messages(connections=connections)]
    except BagError:
        raise
    except (AnyReaderError, ReaderError, OSError, KeyError, ValueError) as err:
        raise BagError(f'{path}: cannot read {topic}: {err}') from err
