"""Repair of a bag its recorder did not finish (SIGKILL, a crash): ``engraver bag repair``.

What a killed recorder leaves: an mcap file without summary and footer (complete chunks,
perhaps one cut short) or a sqlite3 database whose last transaction is rolled back, and
the provisional metadata.yaml written at open (custom_data, no topics). The repair reads
every record that is complete, in file order (an mcap chunk cut short gives up the
messages it holds completely, when it is uncompressed, as rosbags writes it), and writes
a new complete bag with rosbags' Writer: the same connections (type, message
definition, serialization format, offered QoS), the same bytes and timestamps, and the
custom_data of the metadata.yaml found (the provisional marker dropped). Like
``ros2 bag reindex`` it rebuilds the summary and metadata.yaml, but it never changes the
damaged file: in place, the original storage file is kept as ``<file>.orig`` (and
metadata.yaml as ``metadata.yaml.orig``); with ``out`` the original is left as it is.

No rclpy here: plain files, rosbags and sqlite3.
"""

from __future__ import annotations

import shutil
import sqlite3
import struct
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import Writer, WriterError
from rosbags.rosbag2.metadata import parse_qos
from rosbags.rosbag2.storage_mcap import DECOMPRESSORS, get_qos

from ..contract import NS_PER_S
from .errors import BagError
from .metadata import BAG_VERSION, PROVISIONAL_KEY, STORAGES, read_metadata, typestore

__all__ = ['RepairError', 'RepairResult', 'repair_bag']

MCAP_MAGIC = b'\x89MCAP0\r\n'

# mcap record opcodes (https://mcap.dev/spec)
_FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK, _METADATA = 0x02, 0x03, 0x04, 0x05, 0x06, 0x0C
_DATA_END = 0x0F  # the summary section (schemas and channels again, indexes) follows


class RepairError(BagError):
    """A path that is not a bag, or a bag that cannot be repaired (the message names it)."""


@dataclass(frozen=True)
class RepairResult:
    """What a repair recovered.

    Attributes:
        bag_path: Folder of the repaired (complete) bag.
        storage: Storage plugin, ``mcap`` or ``sqlite3``.
        source: The damaged storage file that was read (renamed ``.orig`` in place).
        counts: Messages recovered per topic.
        last_ns: Timestamp of the last recovered message [ns] (0: none).
        dropped_bytes: Bytes of the mcap file after its last complete record (a record
            cut short by the kill); 0 for sqlite3, whose rollback is its own.
        custom_data: custom_data written into the repaired bag.
        kept: Files of the original kept beside the repaired bag (in place only).
    """

    bag_path: Path
    storage: str
    source: Path
    counts: dict[str, int] = field(default_factory=dict)
    last_ns: int = 0
    dropped_bytes: int = 0
    custom_data: dict[str, str] = field(default_factory=dict)
    kept: tuple[Path, ...] = ()

    @property
    def message_count(self) -> int:
        """Messages recovered, all topics."""
        return sum(self.counts.values())

    def describe(self) -> str:
        """Two lines: what was recovered and where, then the messages per topic."""
        kept = f'; original kept as {", ".join(p.name for p in self.kept)}' if self.kept else ''
        cut = f', {self.dropped_bytes} bytes of a cut record dropped' if self.dropped_bytes else ''
        topics = ', '.join(f'{t} {n}' for t, n in sorted(self.counts.items())) or 'no topics'
        return (f'repaired {self.bag_path} ({self.storage}): {self.message_count} messages, '
                f'last stamp {self.last_ns / NS_PER_S:.9f} s{cut}{kept}\n  {topics}')


@dataclass
class _Channel:
    """A connection read from the damaged storage."""

    topic: str
    msgtype: str
    msgdef: str
    rihs01: str
    serialization_format: str
    qos: list[Qos]


def repair_bag(path: str | Path, out: str | Path | None = None) -> RepairResult:
    """Rebuild a complete bag from what a recorder wrote before it stopped.

    Args:
        path: Folder of the bag (its one ``.mcap`` or ``.db3`` file is read).
        out: Folder of the repaired bag, which must not exist; the original is then not
            touched. None: repair in place, the original storage file kept as
            ``<file>.orig`` and its metadata.yaml as ``metadata.yaml.orig``.

    Returns:
        What was recovered.

    Raises:
        RepairError: ``path`` is not a bag (no folder, no storage file, not mcap or
            sqlite3), in place a ``.orig`` file exists already, ``out`` exists, or the
            repaired bag cannot be written.
    """
    path = Path(path)
    source, storage = _storage_file(path)
    custom = _custom_data(path)
    in_place = out is None
    if in_place:
        kept = [source.with_name(source.name + '.orig')]
        if (path / 'metadata.yaml').exists():
            kept.append(path / 'metadata.yaml.orig')
        for p in kept:
            if p.exists():
                raise RepairError(f'{path}: {p.name} exists already (repaired before?); '
                                  f'repair into a new folder with --out DIR')
        work = Path(tempfile.mkdtemp(prefix=f'.{path.name}.repair-', dir=path.parent))
        target = work / path.name
    else:
        target = Path(out)  # type: ignore[arg-type]
        if target.exists():
            raise RepairError(f'{target} exists already: --out must name a new folder')
        work = None
    try:
        with tempfile.TemporaryDirectory(prefix='engraver_repair_') as scratch:
            if storage == 'mcap':
                records, dropped, stored_custom = _McapScan(source).run()
            else:
                records, dropped, stored_custom = _sqlite_records(source, Path(scratch)), 0, {}
            if not custom:
                custom = stored_custom
            counts, last_ns = _write_bag(target, storage, records, custom)
        if in_place:
            assert work is not None
            new_file = target / f'{target.name}.{"mcap" if storage == "mcap" else "db3"}'
            source.rename(kept[0])
            for suffix in ('-journal', '-wal', '-shm'):  # sqlite3's own files: keep the pair
                side = source.with_name(source.name + suffix)
                if side.exists():
                    side.rename(kept[0].with_name(kept[0].name + suffix))
            if len(kept) > 1:
                (path / 'metadata.yaml').rename(kept[1])
            new_file.rename(path / new_file.name)
            (target / 'metadata.yaml').rename(path / 'metadata.yaml')
            bag_path = path
        else:
            bag_path, kept = target, []
    except BaseException as err:
        if work is None and target.exists():
            shutil.rmtree(target, ignore_errors=True)  # no half-written bag at --out
        if isinstance(err, OSError):
            raise RepairError(f'{path}: cannot write the repaired bag: {err}') from err
        raise
    finally:
        if work is not None:
            shutil.rmtree(work, ignore_errors=True)
    return RepairResult(bag_path=bag_path, storage=storage, source=source, counts=counts,
                        last_ns=last_ns, dropped_bytes=dropped, custom_data=custom,
                        kept=tuple(kept))


def _storage_file(path: Path) -> tuple[Path, str]:
    """The bag's one storage file and its plugin; RepairError for a path that is no bag."""
    if not path.exists():
        raise RepairError(f'no bag at {path}: the path does not exist')
    if not path.is_dir():
        raise RepairError(f'{path} is not a bag: a rosbag2 bag is a folder')
    files = sorted(p for p in path.iterdir()
                   if p.suffix in ('.mcap', '.db3') and p.is_file())
    if len(files) != 1:
        found = ', '.join(p.name for p in files) if files else 'none'
        raise RepairError(f'{path} is not a bag of one storage file (.mcap or .db3 files: '
                          f'{found})')
    source = files[0]
    storage = 'mcap' if source.suffix == '.mcap' else 'sqlite3'
    with source.open('rb') as f:
        head = f.read(16)
    if storage == 'mcap' and not head.startswith(MCAP_MAGIC):
        raise RepairError(f'{source} is not an mcap file (no MCAP magic)')
    if storage == 'sqlite3' and not head.startswith(b'SQLite format 3\x00'):
        raise RepairError(f'{source} is not a sqlite3 database')
    return source, storage


def _custom_data(path: Path) -> dict[str, str]:
    """custom_data of the bag's metadata.yaml (provisional or final), marker dropped."""
    if not (path / 'metadata.yaml').is_file():
        return {}
    try:
        info = read_metadata(path)
    except BagError:
        return {}  # a metadata.yaml cut short: the storage may still hold custom_data
    custom = info.get('custom_data') or {}
    return {str(k): str(v) for k, v in dict(custom).items() if k != PROVISIONAL_KEY}


#: A record for the new bag: a connection (id, channel) or a message (id, stamp, bytes).
_Record = tuple[int, _Channel] | tuple[int, int, bytes]


def _write_bag(target: Path, storage: str, records: Iterator[_Record],
               custom: dict[str, str]) -> tuple[dict[str, int], int]:
    """Write the records into a new bag at ``target``; return counts per topic, last stamp."""
    writer = Writer(target, version=BAG_VERSION, storage_plugin=STORAGES[storage])
    for key, value in custom.items():
        writer.set_custom_data(key, value)
    connections: dict[int, Connection] = {}
    topics: dict[int, str] = {}
    counts: dict[str, int] = {}
    last_ns = 0
    try:
        writer.open()
        for record in records:
            if len(record) == 2:
                cid, channel = record
                assert isinstance(channel, _Channel)
                connections[cid] = writer.add_connection(
                    channel.topic, channel.msgtype, msgdef=channel.msgdef,
                    rihs01=channel.rihs01, serialization_format=channel.serialization_format,
                    offered_qos_profiles=channel.qos)
                topics[cid] = channel.topic
                counts.setdefault(channel.topic, 0)
                continue
            cid, stamp, data = record
            if cid not in connections:
                raise RepairError(f'{target}: a message of channel {cid}, which has no '
                                  f'channel record before it')
            writer.write(connections[cid], stamp, data)
            counts[topics[cid]] += 1
            last_ns = max(last_ns, stamp)
        writer.close()
    except (WriterError, OSError, sqlite3.Error) as err:
        writer.abort()
        raise RepairError(f'{target}: cannot write the repaired bag: {err}') from err
    except BaseException:
        writer.abort()
        raise
    return counts, last_ns


def _rihs01(msgtype: str, where: Path) -> str:
    """The type hash of ``msgtype`` (mcap channels do not carry it): Jazzy's type store."""
    store = typestore()
    if msgtype not in store.types:
        raise RepairError(f'{where}: type {msgtype} is not a ROS 2 Jazzy type: its hash '
                          f'(type_description_hash) cannot be rebuilt')
    return str(store.hash_rihs01(msgtype))


class _McapScan:
    """Sequential reader of an mcap file that stops at the first incomplete record."""

    def __init__(self, source: Path) -> None:
        self.source = source
        self.data = source.read_bytes()
        self.schemas: dict[int, tuple[str, str]] = {}  # id -> (type name, definition)
        self.custom: dict[str, str] = {}
        self.end = len(MCAP_MAGIC)  # offset just past the last complete top-level record
        self.channels: set[int] = set()

    def run(self) -> tuple[Iterator[_Record], int, dict[str, str]]:
        """The records (read eagerly, so the dropped tail and custom_data are known)."""
        records = list(self._top())
        return iter(records), len(self.data) - self.end, self.custom

    def _top(self) -> Iterator[_Record]:
        data, pos = self.data, len(MCAP_MAGIC)
        while pos + 9 <= len(data):
            op, size = data[pos], struct.unpack_from('<Q', data, pos + 1)[0]
            body = pos + 9
            if body + size > len(data):
                if op == _CHUNK:  # cut short: keep its complete messages
                    yield from self._chunk(memoryview(data)[body:], partial=True)
                return
            if op in (_FOOTER, _DATA_END):
                self.end = len(data)  # the rest is the summary: nothing lost
                return
            if op == _CHUNK:
                yield from self._chunk(memoryview(data)[body:body + size], partial=False)
            else:
                yield from self._record(op, memoryview(data)[body:body + size])
            pos = self.end = body + size

    def _chunk(self, rec: memoryview, partial: bool) -> Iterator[_Record]:
        """The records of one chunk (of a chunk cut short: those complete, uncompressed)."""
        try:
            uncompressed, = struct.unpack_from('<Q', rec, 16)
            name_len, = struct.unpack_from('<I', rec, 28)
            compression = bytes(rec[32:32 + name_len]).decode()
            start = 32 + name_len + 8
            size, = struct.unpack_from('<Q', rec, start - 8)
        except struct.error:
            return  # not even the chunk's header is there
        if partial and compression:
            return  # a compressed chunk cut short holds nothing readable
        if compression not in DECOMPRESSORS:
            raise RepairError(f'{self.source}: unsupported chunk compression {compression!r}')
        inner = bytes(rec[start:start + size])
        if compression:
            inner = DECOMPRESSORS[compression](inner, uncompressed)
        pos = 0
        while pos + 9 <= len(inner):
            op, rsize = inner[pos], struct.unpack_from('<Q', inner, pos + 1)[0]
            if pos + 9 + rsize > len(inner):
                return
            yield from self._record(op, memoryview(inner)[pos + 9:pos + 9 + rsize])
            pos += 9 + rsize

    def _record(self, op: int, rec: memoryview) -> Iterator[_Record]:
        if op == _MESSAGE:
            cid, = struct.unpack_from('<H', rec, 0)
            stamp, = struct.unpack_from('<Q', rec, 6)
            yield (cid, stamp, bytes(rec[22:]))
        elif op == _SCHEMA:
            sid, = struct.unpack_from('<H', rec, 0)
            name, pos = _string(rec, 2)
            _, pos = _string(rec, pos)  # encoding: ros2msg or ros2idl, told by the text
            text, _ = _string(rec, pos)
            self.schemas[sid] = (name, text)
        elif op == _CHANNEL:
            cid, sid = struct.unpack_from('<HH', rec, 0)
            topic, pos = _string(rec, 4)
            encoding, pos = _string(rec, pos)
            meta_len, = struct.unpack_from('<I', rec, pos)
            qos = get_qos(bytes(rec[pos + 4:pos + 4 + meta_len]))
            if cid in self.channels:
                return  # rosbags writes each channel once; a repeat would be the same
            self.channels.add(cid)
            if sid not in self.schemas:
                raise RepairError(f'{self.source}: channel {topic} names schema {sid}, '
                                  f'which has no record before it')
            msgtype, msgdef = self.schemas[sid]
            yield (cid, _Channel(topic, msgtype, msgdef, _rihs01(msgtype, self.source),
                                 encoding, qos))
        elif op == _METADATA:  # rosbag2's serialized metadata, written by close()
            name, pos = _string(rec, 0)
            if name == 'rosbag2':
                self._metadata_custom(rec, pos)

    def _metadata_custom(self, rec: memoryview, pos: int) -> None:
        """custom_data of rosbag2's metadata record (a complete file's)."""
        from ruamel.yaml import YAML

        end = pos + 4 + struct.unpack_from('<I', rec, pos)[0]
        pos += 4
        while pos < end:
            key, pos = _string(rec, pos)
            value, pos = _string(rec, pos)
            if key == 'serialized_metadata':
                info = YAML(typ='safe').load(value) or {}
                custom = info.get('custom_data') or {}
                self.custom = {str(k): str(v) for k, v in dict(custom).items()}


def _string(rec: memoryview, pos: int) -> tuple[str, int]:
    """An mcap string (uint32 length, UTF-8 bytes) at ``pos``, and the offset after it."""
    n, = struct.unpack_from('<I', rec, pos)
    return bytes(rec[pos + 4:pos + 4 + n]).decode(), pos + 4 + n


def _sqlite_records(source: Path, scratch: Path) -> Iterator[_Record]:
    """The connections and messages of a rosbag2 sqlite3 database, in insertion order.

    The database is read from a copy (with its -journal or -wal), so sqlite's recovery
    (the rollback of a transaction left open by the kill) never touches the original.
    """
    copy = scratch / source.name
    shutil.copyfile(source, copy)
    for suffix in ('-journal', '-wal'):
        side = source.with_name(source.name + suffix)
        if side.exists():
            shutil.copyfile(side, copy.with_name(copy.name + suffix))
    records: list[_Record] = []
    try:
        conn = sqlite3.connect(copy)
        try:
            definitions = {row[0]: row[1] for row in conn.execute(
                'SELECT topic_type, encoded_message_definition FROM message_definitions')}
            for cid, topic, msgtype, fmt, qos, rihs01 in conn.execute(
                    'SELECT id, name, type, serialization_format, offered_qos_profiles, '
                    'type_description_hash FROM topics ORDER BY id'):
                if msgtype not in definitions:
                    raise RepairError(f'{source}: topic {topic} has no message definition')
                records.append((cid, _Channel(topic, msgtype, definitions[msgtype],
                                              rihs01 or _rihs01(msgtype, source), fmt,
                                              parse_qos(qos))))
            records.extend(conn.execute(
                'SELECT topic_id, timestamp, data FROM messages ORDER BY id'))
        finally:
            conn.close()
    except sqlite3.Error as err:
        raise RepairError(f'{source}: not a readable rosbag2 sqlite3 database: {err}') from err
    return iter(records)
