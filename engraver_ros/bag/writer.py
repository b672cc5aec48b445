"""Writing a bag from raw CDR bytes (the recorder's side)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import Writer, WriterError

from ..contract import typestore_of
from .errors import BagError
from .metadata import BAG_VERSION, STORAGES, write_provisional_metadata

__all__ = ['BagWriter']


class BagWriter:
    """A rosbag2 bag (metadata version 9) being written from raw CDR bytes.

    Connections are added on the first message of each topic, with the message definition
    of ROS 2 Jazzy's type store, so tools read the bag without the message packages.
    """

    def __init__(self, path: str | Path, storage: str = 'mcap',
                 custom_data: Mapping[str, str] | None = None,
                 flush_period_ns: int | None = None) -> None:
        """Create the bag folder and open it for writing.

        A provisional metadata.yaml (the custom_data and the PROVISIONAL_KEY marker, no
        topics) is written at once, so that a bag whose writer never closes it is known
        as unfinished and ``engraver bag repair`` recovers its custom_data; close()
        replaces it with the real one.

        Args:
            path: Folder of the new bag; it must not exist (its parents are created).
            storage: Storage plugin, ``mcap`` or ``sqlite3``.
            custom_data: Key-value pairs stored in the bag's metadata.
            flush_period_ns: Crash safety: the longest span of message timestamps [ns]
                kept unflushed (mcap: the open chunk in memory; sqlite3: the open
                transaction). A write whose timestamp is this far past the oldest
                unflushed one flushes (flush()). None: only rosbags' own chunking (1 MiB)
                and close().

        Raises:
            ValueError: ``storage`` is not a known storage plugin, or ``flush_period_ns``
                is not positive.
            BagError: ``path`` exists already or cannot be created.
        """
        if storage not in STORAGES:
            raise ValueError(f'storage must be one of {", ".join(STORAGES)}, got {storage!r}')
        if flush_period_ns is not None and flush_period_ns <= 0:
            raise ValueError(f'flush_period_ns must be > 0, got {flush_period_ns}')
        self.path = Path(path)
        self.storage = storage
        self.flush_period_ns = flush_period_ns
        #: flushes done so far (chunks closed or transactions committed by flush())
        self.flushes = 0
        self._pending_since_ns: int | None = None  # oldest unflushed timestamp
        self._connections: dict[str, Connection] = {}
        self._counts: dict[str, int] = {}
        self._closed = False
        self._custom: dict[str, str] = dict(custom_data or {})
        try:
            self._writer = Writer(self.path, version=BAG_VERSION,
                                  storage_plugin=STORAGES[storage])
            for key, value in (custom_data or {}).items():
                self._writer.set_custom_data(key, value)
            self._writer.open()
            write_provisional_metadata(self.path, storage, self._storage_file().name,
                                       self._custom)
        except (WriterError, OSError) as err:
            raise BagError(f'cannot create bag {self.path}: {err}') from err
        storage_writer = self._writer.storage
        needed = ('chunk', 'close_chunk', 'bio') if storage == 'mcap' else ('conn',)
        if not all(hasattr(storage_writer, name) for name in needed):
            # flush() uses these attributes of rosbags 0.11's storage writers
            self._writer.abort()
            raise BagError(f'cannot create bag {self.path}: this rosbags '
                           f'({type(storage_writer).__module__}) has no '
                           f'{", ".join(needed)} to flush with')

    def _storage_file(self) -> Path:
        """The storage file rosbags writes (``<folder name>.mcap`` or ``.db3``)."""
        return self.path / f'{self.path.name}.{"mcap" if self.storage == "mcap" else "db3"}'

    def set_custom_data(self, key: str, value: str) -> None:
        """Set one key-value pair of the metadata's custom_data (written by close()).

        Raises:
            BagError: ``value`` is not a string, or the bag is closed.
        """
        if self._closed:
            raise BagError(f'bag {self.path} is closed')
        try:
            self._writer.set_custom_data(key, value)
        except WriterError as err:
            raise BagError(f'bag {self.path}: custom_data {key!r}: {err}') from err
        self._custom[key] = value

    def write_provisional(self) -> None:
        """Rewrite the provisional metadata.yaml with the custom_data set so far, so that
        a bag whose writer never closes it is repaired with them.

        Raises:
            BagError: The bag is closed, or the file cannot be written.
        """
        if self._closed:
            raise BagError(f'bag {self.path} is closed')
        try:
            write_provisional_metadata(self.path, self.storage, self._storage_file().name,
                                       self._custom)
        except OSError as err:
            raise BagError(f'bag {self.path}: cannot write metadata.yaml: {err}') from err

    def write(self, topic: str, msgtype: str, timestamp_ns: int, raw: bytes,
              offered_qos: Sequence[Qos] = ()) -> None:
        """Write one message as it was received.

        Args:
            topic: Topic name as it is stored (rosbag2 stores absolute names).
            msgtype: Message type, for example ``sensor_msgs/msg/JointState``.
            timestamp_ns: Receive time of the message [ns].
            raw: The message's serialized CDR bytes.
            offered_qos: QoS of the topic's publishers, recorded with the topic on its
                first message (optional).

        Raises:
            BagError: The bag is closed, the topic was written with another type, the type
                is unknown, or the storage fails.
        """
        if self._closed:
            raise BagError(f'bag {self.path} is closed')
        connection = self._connections.get(topic)
        try:
            if connection is None:
                connection = self._writer.add_connection(
                    topic, msgtype, typestore=typestore_of(msgtype),
                    offered_qos_profiles=list(offered_qos))
                self._connections[topic] = connection
                self._counts[topic] = 0
            elif connection.msgtype != msgtype:
                raise BagError(f'bag {self.path}: topic {topic} has type '
                               f'{connection.msgtype}, not {msgtype}')
            self._writer.write(connection, timestamp_ns, raw)
        except BagError:
            raise
        except Exception as err:
            # rosbags raises WriterError, KeyError/TypesysError (unknown type), OSError, ...
            raise BagError(f'bag {self.path}: cannot write {topic} ({msgtype}): '
                           f'{err}') from err
        self._counts[topic] += 1
        if self._pending_since_ns is None:
            self._pending_since_ns = timestamp_ns
        elif (self.flush_period_ns is not None
              and timestamp_ns - self._pending_since_ns >= self.flush_period_ns):
            self.flush()

    @property
    def pending(self) -> bool:
        """Whether messages were written since the last flush (they would be lost with
        the process)."""
        return self._pending_since_ns is not None

    def flush(self) -> None:
        """Put every message written so far into the file, where a killed process leaves it.

        mcap: the open chunk is closed (rosbags' McapWriter.close_chunk, as it does itself
        at 1 MiB) and the file object flushed to the OS; a killed writer leaves complete
        chunks and no summary, which ``engraver bag repair`` rebuilds. sqlite3: the open
        transaction is committed. No os.fsync: this survives the process, not the machine.

        Raises:
            BagError: The bag is closed or the storage fails.
        """
        if self._closed:
            raise BagError(f'bag {self.path} is closed')
        storage: Any = self._writer.storage
        try:
            if self.storage == 'mcap':
                if storage.chunk.msgs:  # a chunk of schemas and channels alone waits
                    storage.close_chunk()
                storage.bio.flush()
            else:
                storage.conn.commit()
        except Exception as err:  # OSError, sqlite3.Error
            raise BagError(f'bag {self.path}: cannot flush: {err}') from err
        self._pending_since_ns = None
        self.flushes += 1

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return dict(self._counts)

    @property
    def closed(self) -> bool:
        """Whether close() has run."""
        return self._closed

    def close(self) -> None:
        """Finish the storage file and write metadata.yaml; later calls do nothing.

        Raises:
            BagError: The storage or the metadata cannot be written.
        """
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.close()
        except Exception as err:
            raise BagError(f'cannot finalize bag {self.path}: {err}') from err
