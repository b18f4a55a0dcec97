"""rosbag2 bags with MCAP storage: writer, reader and recovery of damaged bags.

No rclpy import: the recorder node feeds :class:`BagWriter` with raw CDR bytes, and
``auv-etc report`` reads bags with :func:`open_bag` without starting ROS.

Layout written (what ``ros2 bag record -s mcap`` with zstd chunk compression writes):

- ``<dir>/metadata.yaml``: ``rosbag2_bagfile_information`` version 9, storage ``mcap``,
  ``offered_qos_profiles`` as YAML lists, ``type_description_hash`` (RIHS01) per topic,
  ``compression_format``/``compression_mode`` empty (compression is inside the MCAP chunks,
  as with rosbag2's MCAP storage presets).
- ``<dir>/<dir name>_0.mcap``: MCAP profile ``ros2``; one schema per type (encoding
  ``ros2msg``, the concatenated message definition), one channel per topic (encoding ``cdr``,
  metadata ``offered_qos_profiles`` and ``topic_type_hash``); zstd-compressed chunks with
  CRCs, message indexes (``message_index=False`` leaves them out), summary (schemas, channels, chunk indexes, statistics), summary
  offsets, footer; a ``rosbag2`` metadata record as rosbag2 writes it.

Schemas and channels are written to the file (outside chunks) as soon as a topic is added,
and every chunk is flushed to the OS when it closes, so a recorder killed at any instant
leaves a file whose every closed chunk is readable: :func:`open_bag` recovers it.

Log times are the stamps the caller passes (the recorder passes the header stamp: simulated
time); publish time is set equal to log time, as rosbag2 does.
"""
from __future__ import annotations

import json
import struct
import zlib
from array import array
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

import yaml
import zstandard

from auv_sim.scenario import AuvEtcError

MCAP_MAGIC = b'\x89MCAP0\r\n'
PROFILE = 'ros2'
LIBRARY = 'auv_etc-bag'
#: rosbag2 metadata.yaml version written.
METADATA_VERSION = 9

# MCAP opcodes
OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_ATTACHMENT = 0x09
OP_ATTACHMENT_INDEX = 0x0A
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F

_U8 = struct.Struct('<B')
_U16 = struct.Struct('<H')
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
_REC = struct.Struct('<BQ')                  # opcode, record length
_MSG = struct.Struct('<BQHIQQ')              # opcode, length, channel, sequence, log, publish
_MSG_BODY = struct.Struct('<HIQQ')
_CHUNK_HEAD = struct.Struct('<QQQI')         # start, end, uncompressed size, crc
_NS_MAX = 2**63 - 1

#: Name of this project's MCAP metadata records: per-topic payload bytes (``topic_bytes``,
#: written at close) and the run's scenario (``scenario``, the ``scenario_to_dict`` JSON,
#: written by the recorder when the bag is opened).
AUV_ETC_METADATA = 'auv_etc'
#: (name, key) of the record holding the scenario.
SCENARIO_METADATA = (AUV_ETC_METADATA, 'scenario')


class BagError(AuvEtcError):
    """A bag cannot be written or read: not a bag, empty, damaged beyond use, unknown type."""


# ---------------------------------------------------------------------------------------
# QoS
# ---------------------------------------------------------------------------------------

#: rmw's "infinite" duration as rosbag2 (Jazzy) writes it in metadata.yaml v9.
INFINITE = (9223372036, 854775807)


@dataclass(frozen=True)
class QosProfile:
    """An offered QoS profile, in rosbag2 v9 spelling (lower-case enum names).

    The default is the project's topic QoS (design.md): RELIABLE, VOLATILE, KEEP_LAST 1000.
    """

    history: str = 'keep_last'
    depth: int = 1000
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline: tuple[int, int] = INFINITE
    lifespan: tuple[int, int] = INFINITE
    liveliness: str = 'automatic'
    liveliness_lease_duration: tuple[int, int] = INFINITE
    avoid_ros_namespace_conventions: bool = False

    def to_dict(self) -> dict:
        return {
            'history': self.history,
            'depth': int(self.depth),
            'reliability': self.reliability,
            'durability': self.durability,
            'deadline': {'sec': int(self.deadline[0]), 'nsec': int(self.deadline[1])},
            'lifespan': {'sec': int(self.lifespan[0]), 'nsec': int(self.lifespan[1])},
            'liveliness': self.liveliness,
            'liveliness_lease_duration': {
                'sec': int(self.liveliness_lease_duration[0]),
                'nsec': int(self.liveliness_lease_duration[1]),
            },
            'avoid_ros_namespace_conventions': bool(self.avoid_ros_namespace_conventions),
        }

    @classmethod
    def from_dict(cls, item: dict) -> 'QosProfile':
        """From a v9 (names) or v8 (integers) dict; unknown enum values read as 'unknown'."""
        def enum(key, names):
            value = item.get(key, 'unknown')
            if isinstance(value, int):
                return names[value] if 0 <= value < len(names) else 'unknown'
            return str(value).lower()

        def dur(key):
            value = item.get(key) or {}
            return (int(value.get('sec', 0)), int(value.get('nsec', 0)))

        return cls(
            history=enum('history', ('system_default', 'keep_last', 'keep_all', 'unknown')),
            depth=int(item.get('depth', 0)),
            reliability=enum('reliability',
                             ('system_default', 'reliable', 'best_effort', 'unknown',
                              'best_available')),
            durability=enum('durability',
                            ('system_default', 'transient_local', 'volatile', 'unknown',
                             'best_available')),
            deadline=dur('deadline'),
            lifespan=dur('lifespan'),
            liveliness=enum('liveliness',
                            ('system_default', 'automatic', 'manual_by_node',
                             'manual_by_topic', 'unknown', 'best_available')),
            liveliness_lease_duration=dur('liveliness_lease_duration'),
            avoid_ros_namespace_conventions=bool(item.get('avoid_ros_namespace_conventions',
                                                          False)),
        )


def dump_qos_profiles(profiles: Iterable[QosProfile]) -> str:
    """The YAML text of a profile list, as stored in the MCAP channel metadata."""
    items = [p.to_dict() for p in profiles]
    if not items:
        return ''
    return yaml.safe_dump(items, sort_keys=False, default_flow_style=False).strip()


def parse_qos_profiles(value) -> list[QosProfile]:
    """From a YAML list (v9 metadata.yaml), its text (MCAP channel metadata), or ''."""
    if value in (None, '', []):
        return []
    if isinstance(value, str):
        try:
            value = yaml.safe_load(value)
        except yaml.YAMLError as err:
            raise BagError(f'offered_qos_profiles is not YAML: {err}') from err
    if not isinstance(value, list):
        raise BagError(f'offered_qos_profiles is not a list: {value!r}')
    return [QosProfile.from_dict(item) for item in value if isinstance(item, dict)]


# ---------------------------------------------------------------------------------------
# Types
# ---------------------------------------------------------------------------------------

_TYPESTORE = None


def typestore():
    """rosbags' ROS 2 Jazzy typestore (standard messages), created once."""
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import Stores, get_typestore

        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def normalize_type(msgtype: str) -> str:
    """``nav_msgs/Odometry`` -> ``nav_msgs/msg/Odometry``; full names pass through."""
    parts = msgtype.strip().split('/')
    if len(parts) == 2 and all(parts):
        return f'{parts[0]}/msg/{parts[1]}'
    if len(parts) == 3 and all(parts):
        return msgtype.strip()
    raise BagError(f'not a ROS message type name: {msgtype!r}')


def message_definition(msgtype: str) -> tuple[str, str]:
    """(ros2msg definition text, RIHS01 hash) of a standard type.

    Raises
    ------
    BagError
        The type is not in the Jazzy typestore.
    """
    msgtype = normalize_type(msgtype)
    store = typestore()
    if msgtype not in store.fielddefs:
        raise BagError(f'unknown message type {msgtype!r} (not a standard ROS 2 Jazzy type)')
    text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return text, store.hash_rihs01(msgtype)


def header_stamp_ns(data) -> int:
    """Header stamp (or ``/clock``'s ``clock``) of a raw CDR message, in ns.

    Every topic of design.md starts with a ``builtin_interfaces/Time`` right after the
    4-byte encapsulation header (``std_msgs/Header.stamp`` or ``Clock.clock``).
    """
    if len(data) < 12:
        raise BagError(f'CDR message of {len(data)} bytes has no stamp')
    fmt = '<iI' if data[1] & 1 else '>iI'
    sec, nsec = struct.unpack_from(fmt, data, 4)
    return sec * 1_000_000_000 + nsec


# ---------------------------------------------------------------------------------------
# Writer
# ---------------------------------------------------------------------------------------

def _string(text: str) -> bytes:
    raw = text.encode()
    return _U32.pack(len(raw)) + raw


def _string_map(items: dict[str, str]) -> bytes:
    body = b''.join(_string(k) + _string(v) for k, v in items.items())
    return _U32.pack(len(body)) + body


def _record(opcode: int, body: bytes) -> bytes:
    return _REC.pack(opcode, len(body)) + body


@dataclass
class _Topic:
    channel_id: int
    name: str
    msgtype: str
    type_hash: str
    qos: list[QosProfile]
    schema_id: int
    count: int = 0
    bytes: int = 0


class BagWriter:
    """Write a rosbag2 directory with one MCAP file (zstd chunks) and metadata.yaml v9.

    Usage::

        with BagWriter(path) as bag:
            odom = bag.add_topic('/leader/odom', 'nav_msgs/msg/Odometry')
            bag.write(odom, stamp_ns, cdr_bytes)

    Parameters
    ----------
    path : path-like
        The bag directory; it must not exist yet, or be an empty directory.
    chunk_size : int
        Uncompressed chunk size (bytes) at which a chunk is compressed and flushed.
    compression : {'zstd', ''}
        Chunk compression.
    compression_level : int
        zstd level.
    ros_distro : str
        Written to metadata.yaml.
    message_index : bool
        Write a Message Index record per channel after each chunk (16 bytes a message,
        a third of a formation bag). The MCAP spec makes them optional, and this module's
        reader and the mcap C++ reader do without them (they scan the chunks the chunk
        indexes list), but rosbags' reader counts a chunk's messages from its message
        indexes and skips chunks without them (it reads no message at all), and
        Foxglove's indexed reader (``@mcap/core`` ``ChunkCursor``) refuses a chunk index
        without message indexes. So the default, and the recorder, keep them.
    """

    def __init__(self, path, *, chunk_size: int = 4 * 2**20, compression: str = 'zstd',
                 compression_level: int = 3, ros_distro: str = 'jazzy',
                 message_index: bool = True) -> None:
        if compression not in ('zstd', ''):
            raise BagError(f'unsupported chunk compression {compression!r}: zstd or none')
        if chunk_size < 1024:
            raise BagError(f'chunk_size must be >= 1024 bytes, got {chunk_size}')
        self.path = Path(path)
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise BagError(f'{self.path} exists already and is not an empty directory')
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise BagError(f'cannot create bag directory {self.path}: {err}') from err
        self.mcap_path = self.path / f'{self.path.name}_0.mcap'
        self.metadata_path = self.path / 'metadata.yaml'
        self.chunk_size = int(chunk_size)
        self.compression = compression
        self.ros_distro = ros_distro
        self.message_index = bool(message_index)
        self._compressor = zstandard.ZstdCompressor(level=compression_level) if compression else None
        self._file = open(self.mcap_path, 'xb')
        self._file.write(MCAP_MAGIC)
        self._file.write(_record(OP_HEADER, _string(PROFILE) + _string(LIBRARY)))
        self._schema_records: list[bytes] = []
        self._schema_ids: dict[str, int] = {}
        self._channel_records: list[bytes] = []
        self._topics: dict[int, _Topic] = {}
        self._by_name: dict[str, int] = {}
        self._chunk_indexes: list[bytes] = []
        self._metadata_offsets: list[tuple[int, int, str]] = []
        self._start = _NS_MAX
        self._end = 0
        self._new_chunk()
        self._closed = False

    # -- topics -------------------------------------------------------------------------
    def add_topic(self, topic: str, msgtype: str, *,
                  offered_qos_profiles: Iterable[QosProfile] | None = None,
                  type_hash: str | None = None, msgdef: str | None = None) -> int:
        """Register a topic; returns the channel id to pass to :meth:`write`.

        ``msgdef`` (ros2msg text) and ``type_hash`` (RIHS01) default to the standard
        Jazzy definition; ``offered_qos_profiles`` to the project's topic QoS.

        Raises
        ------
        BagError
            Topic added twice, bag closed, or unknown type without ``msgdef``.
        """
        self._check_open()
        if not topic.startswith('/'):
            raise BagError(f'topic names are absolute: {topic!r}')
        if topic in self._by_name:
            raise BagError(f'topic {topic} added twice')
        msgtype = normalize_type(msgtype)
        if msgdef is None or type_hash is None:
            std_def, std_hash = message_definition(msgtype)
            msgdef = std_def if msgdef is None else msgdef
            type_hash = std_hash if type_hash is None else type_hash
        qos = [QosProfile()] if offered_qos_profiles is None else list(offered_qos_profiles)
        schema_id = self._schema_ids.get(msgtype)
        if schema_id is None:
            schema_id = len(self._schema_ids) + 1
            self._schema_ids[msgtype] = schema_id
            body = _U16.pack(schema_id) + _string(msgtype) + _string('ros2msg')
            raw = msgdef.encode()
            rec = _record(OP_SCHEMA, body + _U32.pack(len(raw)) + raw)
            self._schema_records.append(rec)
            self._file.write(rec)
        channel_id = len(self._topics) + 1
        meta = {'offered_qos_profiles': dump_qos_profiles(qos), 'topic_type_hash': type_hash}
        rec = _record(OP_CHANNEL, _U16.pack(channel_id) + _U16.pack(schema_id) + _string(topic)
                      + _string('cdr') + _string_map(meta))
        self._channel_records.append(rec)
        self._file.write(rec)
        self._file.flush()
        self._topics[channel_id] = _Topic(channel_id, topic, msgtype, type_hash, qos, schema_id)
        self._by_name[topic] = channel_id
        self._index[channel_id] = array('Q')
        return channel_id

    def channel(self, topic: str) -> int:
        """Channel id of an added topic."""
        try:
            return self._by_name[topic]
        except KeyError as err:
            raise BagError(f'topic {topic} was not added') from err

    def add_metadata(self, name: str, items: dict[str, str]) -> None:
        """Write an MCAP Metadata record now (and flush it to the OS).

        The MCAP spec allows Metadata records anywhere in the data section outside chunks;
        the pending chunk is still in memory, so the record lands before it, and a
        recorder killed later leaves it readable (:func:`open_bag` recovers it).
        ``items``: str -> str.
        """
        self._check_open()
        bad = {k: v for k, v in items.items() if not isinstance(k, str) or not isinstance(v, str)}
        if bad:
            raise BagError(f'metadata {name!r}: keys and values must be strings, got {bad!r}')
        offset = self._file.tell()
        rec = _record(OP_METADATA, _string(name) + _string_map(items))
        self._file.write(rec)
        self._file.flush()
        self._metadata_offsets.append((offset, len(rec), name))

    # -- messages -----------------------------------------------------------------------
    def _new_chunk(self) -> None:
        self._buf = bytearray()
        self._index: dict[int, array] = {cid: array('Q') for cid in getattr(self, '_topics', {})}
        self._chunk_start = _NS_MAX
        self._chunk_end = 0

    def write(self, channel_id: int, log_time: int, data) -> None:
        """Append one message (raw CDR bytes) with log time ``log_time`` ns (hot path)."""
        buf = self._buf
        try:
            topic = self._topics[channel_id]
        except KeyError as err:
            raise BagError(f'unknown channel id {channel_id}') from err
        if self.message_index:
            self._index[channel_id].extend((log_time, len(buf)))
        topic.count += 1
        size = len(data)
        topic.bytes += size
        buf += _MSG.pack(OP_MESSAGE, 22 + size, channel_id, 0, log_time, log_time)
        buf += data
        if log_time < self._chunk_start:
            self._chunk_start = log_time
        if log_time > self._chunk_end:
            self._chunk_end = log_time
        if len(buf) >= self.chunk_size:
            self.flush_chunk()

    def flush_chunk(self) -> None:
        """Compress and write the pending chunk and its message indexes; flush to the OS."""
        self._check_open()
        raw = bytes(self._buf)
        if not raw:
            return
        compressed = self._compressor.compress(raw) if self._compressor else raw
        body = (_CHUNK_HEAD.pack(self._chunk_start, self._chunk_end, len(raw),
                                 zlib.crc32(raw))
                + _string(self.compression) + _U64.pack(len(compressed)))
        f = self._file
        chunk_offset = f.tell()
        f.write(_REC.pack(OP_CHUNK, len(body) + len(compressed)))
        f.write(body)
        f.write(compressed)
        chunk_length = f.tell() - chunk_offset
        offsets = []
        for cid, entries in self._index.items():
            if not entries:
                continue
            offsets.append((cid, f.tell()))
            payload = entries.tobytes() if array('Q', [1]).tobytes()[0] == 1 else \
                b''.join(_U64.pack(v) for v in entries)
            f.write(_record(OP_MESSAGE_INDEX,
                            _U16.pack(cid) + _U32.pack(len(payload)) + payload))
        index_length = f.tell() - chunk_offset - chunk_length
        f.flush()
        offsets_map = b''.join(_U16.pack(c) + _U64.pack(o) for c, o in offsets)
        self._chunk_indexes.append(_record(
            OP_CHUNK_INDEX,
            _U64.pack(self._chunk_start) + _U64.pack(self._chunk_end)
            + _U64.pack(chunk_offset) + _U64.pack(chunk_length)
            + _U32.pack(len(offsets_map)) + offsets_map + _U64.pack(index_length)
            + _string(self.compression) + _U64.pack(len(compressed)) + _U64.pack(len(raw))))
        self._start = min(self._start, self._chunk_start)
        self._end = max(self._end, self._chunk_end)
        self._new_chunk()

    # -- close --------------------------------------------------------------------------
    @property
    def message_count(self) -> int:
        return sum(t.count for t in self._topics.values())

    def counts(self) -> dict[str, int]:
        """Messages written so far per topic."""
        return {t.name: t.count for t in self._topics.values()}

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f'bag {self.path} is closed')

    def _metadata(self) -> dict:
        count = self.message_count
        start = self._start if count else 0
        duration = (self._end - self._start) if count else 0
        topics = [{
            'topic_metadata': {
                'name': t.name,
                'type': t.msgtype,
                'serialization_format': 'cdr',
                'offered_qos_profiles': [q.to_dict() for q in t.qos],
                'type_description_hash': t.type_hash,
            },
            'message_count': t.count,
        } for t in self._topics.values()]
        return {
            'version': METADATA_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': count,
            'topics_with_message_count': topics,
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self.mcap_path.name],
            'files': [{
                'path': self.mcap_path.name,
                'starting_time': {'nanoseconds_since_epoch': start},
                'duration': {'nanoseconds': duration},
                'message_count': count,
            }],
            'custom_data': {},
            'ros_distro': self.ros_distro,
        }

    def close(self) -> Path:
        """Write the last chunk, summary, footer and metadata.yaml. Returns the bag dir."""
        if self._closed:
            return self.path
        self.flush_chunk()
        self._closed = True
        f = self._file
        meta = self._metadata()
        metadata_offsets = list(self._metadata_offsets)
        serialized = yaml.safe_dump(meta, sort_keys=False, default_flow_style=False)
        for name, items in (
                ('rosbag2', {'serialized_metadata': serialized, 'ROS_DISTRO': self.ros_distro}),
                (AUV_ETC_METADATA, {'topic_bytes': json.dumps(
                    {t.name: t.bytes for t in self._topics.values()})})):
            offset = f.tell()
            rec = _record(OP_METADATA, _string(name) + _string_map(items))
            f.write(rec)
            metadata_offsets.append((offset, len(rec), name))
        f.write(_record(OP_DATA_END, _U32.pack(0)))
        summary_start = f.tell()
        groups = []

        def group(opcode, recs):
            if recs:
                start = f.tell()
                for rec in recs:
                    f.write(rec)
                groups.append((opcode, start, f.tell() - start))

        group(OP_SCHEMA, self._schema_records)
        group(OP_CHANNEL, self._channel_records)
        group(OP_CHUNK_INDEX, self._chunk_indexes)
        group(OP_METADATA_INDEX, [
            _record(OP_METADATA_INDEX, _U64.pack(o) + _U64.pack(n) + _string(name))
            for o, n, name in metadata_offsets])
        counts = b''.join(_U16.pack(t.channel_id) + _U64.pack(t.count)
                          for t in self._topics.values())
        count = self.message_count
        group(OP_STATISTICS, [_record(
            OP_STATISTICS,
            _U64.pack(count) + _U16.pack(len(self._schema_records))
            + _U32.pack(len(self._channel_records)) + _U32.pack(0)
            + _U32.pack(len(metadata_offsets)) + _U32.pack(len(self._chunk_indexes))
            + _U64.pack(self._start if count else 0) + _U64.pack(self._end if count else 0)
            + _U32.pack(len(counts)) + counts)])
        summary_offset_start = f.tell()
        for opcode, start, length in groups:
            f.write(_record(OP_SUMMARY_OFFSET, _U8.pack(opcode) + _U64.pack(start)
                            + _U64.pack(length)))
        f.write(_record(OP_FOOTER, _U64.pack(summary_start) + _U64.pack(summary_offset_start)
                        + _U32.pack(0)))
        f.write(MCAP_MAGIC)
        f.close()
        tmp = self.metadata_path.with_suffix('.yaml.tmp')
        tmp.write_text(yaml.safe_dump({'rosbag2_bagfile_information': meta}, sort_keys=False,
                                      default_flow_style=False))
        tmp.replace(self.metadata_path)
        return self.path

    def abort(self) -> None:
        """Stop without summary or metadata (what a killed recorder leaves)."""
        if not self._closed:
            self._closed = True
            self._file.close()

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            # keep what was recorded: a bag closed on error is still a complete bag
            try:
                self.close()
            except Exception:  # noqa: BLE001 - the original error matters more
                self.abort()


# ---------------------------------------------------------------------------------------
# Reader
# ---------------------------------------------------------------------------------------

@dataclass
class TopicInfo:
    """One topic of a bag.

    ``bytes`` is the sum of the serialized payload sizes (CDR, as sent on the wire).
    """

    name: str
    msgtype: str
    count: int
    bytes: int | None
    offered_qos_profiles: list[QosProfile]
    type_hash: str
    msgdef: str
    channel_ids: list[int] = field(default_factory=list)


@dataclass
class _Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass
class _Channel:
    id: int
    schema_id: int
    topic: str
    encoding: str
    metadata: dict[str, str]


class _Cursor:
    __slots__ = ('data', 'pos')

    def __init__(self, data, pos=0):
        self.data = data
        self.pos = pos

    def u16(self):
        v = _U16.unpack_from(self.data, self.pos)[0]
        self.pos += 2
        return v

    def u32(self):
        v = _U32.unpack_from(self.data, self.pos)[0]
        self.pos += 4
        return v

    def u64(self):
        v = _U64.unpack_from(self.data, self.pos)[0]
        self.pos += 8
        return v

    def raw(self, n):
        if self.pos + n > len(self.data):
            raise BagError('record field runs past its record')
        v = self.data[self.pos:self.pos + n]
        self.pos += n
        return bytes(v)

    def bytes_(self):
        return self.raw(self.u32())

    def string(self):
        return self.bytes_().decode()

    def string_map(self):
        end = self.pos + 4 + _U32.unpack_from(self.data, self.pos)[0]
        self.pos += 4
        out = {}
        while self.pos < end:
            k = self.string()
            out[k] = self.string()
        return out


def _parse_schema(body) -> _Schema:
    c = _Cursor(body)
    return _Schema(c.u16(), c.string(), c.string(), c.bytes_())


def _parse_channel(body) -> _Channel:
    c = _Cursor(body)
    return _Channel(c.u16(), c.u16(), c.string(), c.string(), c.string_map())


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == '':
        return data
    if compression == 'zstd':
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == 'lz4':
        import lz4.frame

        return lz4.frame.decompress(data)
    raise BagError(f'unsupported MCAP chunk compression {compression!r}')


def _chunk_data(body, *, check_crc: bool) -> bytes:
    """Decompressed records of a Chunk record body (after its opcode and length).

    The indexed path (reading only the records of the wanted topics) skips the CRC, which
    would cost a full pass over every decompressed chunk; the linear scan checks it.
    """
    c = _Cursor(body)
    _start, _end, size, crc = _CHUNK_HEAD.unpack_from(body)
    c.pos = _CHUNK_HEAD.size
    compression = c.string()
    clen = c.u64()
    if c.pos + clen > len(body):
        raise BagError('chunk data runs past its record')
    raw = _decompress(compression, body[c.pos:c.pos + clen], size)
    if len(raw) != size:
        raise BagError(f'chunk size {len(raw)} != {size}')
    if check_crc and crc and zlib.crc32(raw) != crc:
        raise BagError('chunk CRC mismatch')
    return raw


class _McapFile:
    """One MCAP file: summary when present, else a recovery scan up to the damage."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.schemas: dict[int, _Schema] = {}
        self.channels: dict[int, _Channel] = {}
        self.counts: dict[int, int] = {}
        self.bytes: dict[str, int] | None = None
        self.metadata: list[tuple[str, dict[str, str]]] = []   # MCAP Metadata records
        self.complete = False
        self.damage: str | None = None
        self.chunks: list[tuple[int, int]] | None = None   # (offset, length) of good chunks
        self._chunk_mi: dict[int, tuple[dict[int, int], int]] = {}  # chunk -> (mi offsets, len)
        self.data_end = 0
        self.start_ns = None
        self.end_ns = None
        try:
            self._f = open(path, 'rb')
        except OSError as err:
            raise BagError(f'cannot open {path}: {err.strerror}') from err
        self.size = path.stat().st_size
        head = self._f.read(8)
        if len(head) == 0:
            raise BagError(f'{path} is empty (0 bytes): not a bag')
        if head != MCAP_MAGIC:
            raise BagError(f'{path} is not an MCAP file (bad magic)')
        if not self._read_summary():
            self._scan()

    def close(self):
        self._f.close()

    def _pread(self, offset, n):
        self._f.seek(offset)
        return self._f.read(n)

    def _read_summary(self) -> bool:
        if self.size < 8 + 9 + 29 + 8:
            return False
        tail = self._pread(self.size - 37, 37)
        if tail[-8:] != MCAP_MAGIC or tail[0] != OP_FOOTER:
            return False
        summary_start, _summary_offset, _crc = struct.unpack_from('<QQI', tail, 9)
        if summary_start == 0 or summary_start >= self.size - 37:
            return False
        data = self._pread(summary_start, self.size - 37 - summary_start)
        pos = 0
        chunks = []
        stats = None
        metadata_index = []
        while pos + 9 <= len(data):
            op, n = _REC.unpack_from(data, pos)
            body = data[pos + 9:pos + 9 + n]
            pos += 9 + n
            if op == OP_SCHEMA:
                s = _parse_schema(body)
                self.schemas[s.id] = s
            elif op == OP_CHANNEL:
                ch = _parse_channel(body)
                self.channels[ch.id] = ch
            elif op == OP_CHUNK_INDEX:
                c = _Cursor(body)
                c.u64()
                c.u64()
                offset = c.u64()
                length = c.u64()
                chunks.append((offset, length))
                # message-index offsets per channel: lets messages(channel_ids) skip the
                # chunks without those channels and jump straight to their records
                mi = {}
                for _ in range(c.u32() // 10):
                    cid = c.u16()
                    mi[cid] = c.u64()
                self._chunk_mi[offset] = (mi, c.u64())
            elif op == OP_STATISTICS:
                c = _Cursor(body)
                total = c.u64()
                c.u16()
                c.u32()
                c.u32()
                c.u32()
                c.u32()
                start, end = c.u64(), c.u64()
                m = c.u32()
                counts = {}
                for _ in range(m // 10):
                    cid = c.u16()
                    counts[cid] = c.u64()
                stats = (total, start, end, counts)
            elif op == OP_METADATA_INDEX:
                c = _Cursor(body)
                metadata_index.append((c.u64(), c.u64(), c.string()))
        if stats is None:
            return False    # no statistics: scan for counts (still a complete file)
        self.counts = dict(stats[3])
        if stats[0]:
            self.start_ns, self.end_ns = stats[1], stats[2]
        self.chunks = sorted(chunks)
        self.data_end = summary_start
        self.complete = True
        for offset, length, _name in sorted(metadata_index):
            rec = self._pread(offset, length)
            if len(rec) < 9 or rec[0] != OP_METADATA:
                continue
            try:
                c = _Cursor(rec, 9)
                self.metadata.append((c.string(), c.string_map()))
            except (BagError, struct.error, UnicodeDecodeError):
                continue    # a bad metadata record costs only itself
        for name, items in self.metadata:
            if name == AUV_ETC_METADATA and 'topic_bytes' in items:
                try:
                    self.bytes = {str(k): int(v) for k, v in
                                  json.loads(items['topic_bytes']).items()}
                except (ValueError, AttributeError):
                    self.bytes = None
        return True

    def _scan(self) -> None:
        """Walk records from the start; stop at the first incomplete or corrupt one."""
        f = self._f
        f.seek(8)
        pos = 8
        counts: dict[int, int] = {}
        sizes: dict[int, int] = {}
        chunks = []
        start, end = _NS_MAX, -1
        complete = False
        damage = None
        header_seen = False
        while True:
            head = f.read(9)
            if len(head) == 0:
                damage = f'file ends at byte {pos} without MCAP footer'
                break
            if len(head) < 9:
                if head == MCAP_MAGIC[:len(head)]:
                    damage = f'file ends at byte {pos} inside the closing magic'
                else:
                    damage = f'truncated record header at byte {pos}'
                break
            op, n = _REC.unpack(head)
            if not header_seen and op != OP_HEADER:
                raise BagError(f'{self.path}: MCAP header record missing')
            if op == OP_FOOTER:
                complete = f.read(n + 8)[-8:] == MCAP_MAGIC
                if not complete:
                    damage = f'truncated footer at byte {pos}'
                break
            if pos + 9 + n > self.size:
                damage = f'record (opcode 0x{op:02x}) at byte {pos} truncated'
                break
            body = f.read(n)
            try:
                if op == OP_HEADER:
                    header_seen = True
                    profile = _Cursor(body).string()
                    if profile != PROFILE:
                        raise BagError(f'{self.path}: MCAP profile {profile!r}, not ros2')
                elif op == OP_SCHEMA:
                    s = _parse_schema(body)
                    self.schemas[s.id] = s
                elif op == OP_CHANNEL:
                    ch = _parse_channel(body)
                    self.channels[ch.id] = ch
                elif op == OP_MESSAGE:
                    cid, _, t, _ = _MSG_BODY.unpack_from(body)
                    counts[cid] = counts.get(cid, 0) + 1
                    sizes[cid] = sizes.get(cid, 0) + n - 22
                    start, end = min(start, t), max(end, t)
                elif op == OP_CHUNK:
                    for cid, t, data in self._chunk_records(body):
                        if cid is None:
                            continue
                        counts[cid] = counts.get(cid, 0) + 1
                        sizes[cid] = sizes.get(cid, 0) + len(data)
                        start, end = min(start, t), max(end, t)
                    chunks.append((pos, 9 + n))
                elif op == OP_METADATA:
                    c = _Cursor(body)
                    self.metadata.append((c.string(), c.string_map()))
                elif op == OP_DATA_END:
                    pass
            except BagError as err:
                if op == OP_HEADER:
                    raise
                damage = f'record (opcode 0x{op:02x}) at byte {pos} corrupt: {err}'
                break
            except (struct.error, zstandard.ZstdError, UnicodeDecodeError) as err:
                damage = f'record (opcode 0x{op:02x}) at byte {pos} corrupt: {err}'
                break
            pos += 9 + n
        self.data_end = pos
        self.counts = counts
        names = {cid: ch.topic for cid, ch in self.channels.items()}
        self.bytes = {}
        for cid, b in sizes.items():
            self.bytes[names.get(cid, str(cid))] = self.bytes.get(names.get(cid, str(cid)), 0) + b
        self.chunks = None          # messages() rescans up to data_end
        self.complete = complete
        self.damage = None if complete else damage
        if end >= 0:
            self.start_ns, self.end_ns = start, end

    def _chunk_records(self, body, channel_ids=None, only_messages=False):
        """Yield (channel id, log time, data) of the messages in a chunk body.

        Schema and channel records inside a chunk are registered on the way.
        """
        raw = _chunk_data(body, check_crc=True)
        size = len(raw)
        pos = 0
        mv = memoryview(raw)
        unpack_rec = _REC.unpack_from
        unpack_msg = _MSG_BODY.unpack_from
        while pos < size:
            op, n = unpack_rec(raw, pos)
            b = pos + 9
            pos = b + n
            if pos > size:
                raise BagError('record runs past the end of its chunk')
            if op == OP_MESSAGE:
                cid, _, t, _ = unpack_msg(raw, b)
                if channel_ids is None or cid in channel_ids:
                    yield cid, t, mv[b + 22:pos]
            elif op == OP_SCHEMA:
                s = _parse_schema(raw[b:pos])
                self.schemas[s.id] = s
            elif op == OP_CHANNEL:
                ch = _parse_channel(raw[b:pos])
                self.channels[ch.id] = ch

    def messages(self, channel_ids=None) -> Iterator[tuple[int, int, memoryview]]:
        """(channel id, log time, data) in file order, up to the damage if any."""
        f = self._f
        if self.chunks is not None:
            for offset, length in self.chunks:
                if channel_ids is not None and offset in self._chunk_mi:
                    picked = self._indexed_offsets(offset, length, channel_ids)
                    if picked is not None:
                        if picked:
                            yield from self._indexed_records(offset, length, picked)
                        continue
                rec = self._pread(offset, length)
                yield from self._chunk_records(memoryview(rec)[9:], channel_ids)
            # unchunked messages of a complete file: rare; scan them as well
            if not self.chunks:
                yield from self._scan_messages(channel_ids)
            return
        yield from self._scan_messages(channel_ids)

    def _indexed_offsets(self, offset, length, channel_ids):
        """Sorted record offsets (in the decompressed chunk) of the wanted channels, from
        the chunk's message indexes; ``None`` when the index is unusable (then scan)."""
        mi, mi_length = self._chunk_mi[offset]
        if not mi:
            # no message indexes (optional in MCAP: BagWriter(message_index=False), the
            # mcap writers' noMessageIndex): which channels the chunk holds is unknown
            return None
        wanted = [cid for cid in channel_ids if cid in mi]
        if not wanted:
            return []
        base = offset + length
        region = self._pread(base, mi_length)
        picked = array('Q')
        for cid in wanted:
            p = mi[cid] - base
            if p < 0 or p + 15 > len(region):
                return None
            op, _n = _REC.unpack_from(region, p)
            if op != OP_MESSAGE_INDEX or _U16.unpack_from(region, p + 9)[0] != cid:
                return None
            size = _U32.unpack_from(region, p + 11)[0]
            if p + 15 + size > len(region) or size % 16:
                return None
            entries = struct.unpack_from(f'<{size // 8}Q', region, p + 15)
            picked.extend(entries[1::2])
        return sorted(picked)

    def _indexed_records(self, offset, length, picked):
        """(channel id, log time, data) of the records at ``picked`` offsets of a chunk."""
        body = memoryview(self._pread(offset, length))[9:]
        raw = _chunk_data(body, check_crc=False)
        size = len(raw)
        mv = memoryview(raw)
        unpack_rec = _REC.unpack_from
        unpack_msg = _MSG_BODY.unpack_from
        for o in picked:
            if o + 31 > size:
                raise BagError('message index points past the end of its chunk')
            op, n = unpack_rec(raw, o)
            if op != OP_MESSAGE or o + 9 + n > size:
                raise BagError('message index does not point at a message record')
            cid, _, t, _ = unpack_msg(raw, o + 9)
            yield cid, t, mv[o + 31:o + 9 + n]

    def _scan_messages(self, channel_ids):
        f = self._f
        pos = 8
        while pos + 9 <= self.data_end:
            f.seek(pos)
            op, n = _REC.unpack(f.read(9))
            if op == OP_FOOTER or pos + 9 + n > self.data_end:
                return
            if op == OP_MESSAGE:
                body = f.read(n)
                cid, _, t, _ = _MSG_BODY.unpack_from(body)
                if channel_ids is None or cid in channel_ids:
                    yield cid, t, memoryview(body)[22:]
            elif op == OP_CHUNK:
                body = f.read(n)
                try:
                    yield from self._chunk_records(memoryview(body), channel_ids)
                except (BagError, zstandard.ZstdError, struct.error):
                    return
            pos += 9 + n


class Bag:
    """A bag opened for reading (see :func:`open_bag`).

    Attributes
    ----------
    path : Path
        What was opened (directory or ``.mcap``).
    files : list of Path
        The MCAP files, in order.
    topics : dict of str to TopicInfo
    complete : bool
        Every file has its MCAP summary and footer (and the directory its metadata.yaml).
    recovered : bool
        The bag was incomplete and was read by scanning up to the damage.
    damage : str or None
        Where reading stopped, for an incomplete bag.
    has_metadata : bool
        metadata.yaml was found.
    """

    def __init__(self, path: Path, files: list[Path], metadata: dict | None) -> None:
        self.path = path
        self.files = files
        self.metadata = metadata
        self.has_metadata = metadata is not None
        self._mcaps = []
        try:
            for p in files:
                self._mcaps.append(_McapFile(p))
        except BaseException:
            self.close()
            raise
        self.complete = all(m.complete for m in self._mcaps) and (
            self.has_metadata or path.is_file())
        damages = [f'{m.path.name}: {m.damage}' for m in self._mcaps if m.damage]
        self.damage = '; '.join(damages) or (None if self.complete else 'metadata.yaml missing')
        self.recovered = any(not m.complete for m in self._mcaps)
        self.topics: dict[str, TopicInfo] = {}
        meta_topics = {}
        if metadata:
            for item in metadata.get('topics_with_message_count') or []:
                tm = item.get('topic_metadata') or {}
                if 'name' in tm:
                    meta_topics[tm['name']] = tm
        self._channel_topic: list[dict[int, str]] = []
        for m in self._mcaps:
            ctopic = {}
            for cid, ch in m.channels.items():
                schema = m.schemas.get(ch.schema_id)
                msgtype = schema.name if schema else meta_topics.get(ch.topic, {}).get('type', '')
                info = self.topics.get(ch.topic)
                if info is None:
                    qos_src = ch.metadata.get('offered_qos_profiles')
                    if not qos_src and ch.topic in meta_topics:
                        qos_src = meta_topics[ch.topic].get('offered_qos_profiles')
                    info = TopicInfo(
                        name=ch.topic, msgtype=msgtype, count=0, bytes=0,
                        offered_qos_profiles=parse_qos_profiles(qos_src),
                        type_hash=ch.metadata.get('topic_type_hash')
                        or meta_topics.get(ch.topic, {}).get('type_description_hash', ''),
                        msgdef=schema.data.decode(errors='replace') if schema else '')
                    self.topics[ch.topic] = info
                info.count += m.counts.get(cid, 0)
                info.channel_ids.append(cid)
                ctopic[cid] = ch.topic
            self._channel_topic.append(ctopic)
            if m.bytes is None:
                for t in ctopic.values():
                    self.topics[t].bytes = None
            else:
                for t in set(ctopic.values()):
                    if self.topics[t].bytes is not None:
                        self.topics[t].bytes += m.bytes.get(t, 0)
        starts = [m.start_ns for m in self._mcaps if m.start_ns is not None]
        ends = [m.end_ns for m in self._mcaps if m.end_ns is not None]
        self.start_ns = min(starts) if starts else None
        self.end_ns = max(ends) if ends else None

    # -- summary ------------------------------------------------------------------------
    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    def counts(self) -> dict[str, int]:
        return {name: t.count for name, t in self.topics.items()}

    def topic_bytes(self) -> dict[str, int]:
        """Payload bytes per topic; scans the bag once if the summary does not hold them."""
        if any(t.bytes is None for t in self.topics.values()):
            sizes = {name: 0 for name in self.topics}
            for topic, _, data in self.messages():
                sizes[topic] += len(data)
            for name, b in sizes.items():
                self.topics[name].bytes = b
        return {name: t.bytes for name, t in self.topics.items()}

    def mcap_metadata(self, name: str) -> dict[str, str]:
        """The items of the MCAP Metadata records called ``name`` (all files, in file
        order, later keys over earlier ones); ``{}`` when there is none. A recovered bag
        has the records written before the damage."""
        out: dict[str, str] = {}
        for m in self._mcaps:
            for rec_name, items in m.metadata:
                if rec_name == name:
                    out.update(items)
        return out

    # -- messages -----------------------------------------------------------------------
    def _select(self, topics) -> list[set[int] | None]:
        if topics is None:
            return [None] * len(self._mcaps)
        if isinstance(topics, str):
            topics = [topics]
        wanted = set(topics)
        missing = wanted - set(self.topics)
        if missing:
            raise BagError(f'{self.path}: no topic {", ".join(sorted(missing))} in the bag '
                           f'(has {", ".join(sorted(self.topics)) or "none"})')
        return [{cid for cid, t in ct.items() if t in wanted} for ct in self._channel_topic]

    def messages(self, topics=None) -> Iterator[tuple[str, int, memoryview]]:
        """Raw messages ``(topic, log time ns, CDR bytes)`` in file order.

        File order is arrival order at the recorder: per topic it is publication order.
        ``topics``: a name or an iterable of names (default: all). Incomplete bags yield
        every message up to the damage.
        """
        for m, ctopic, cids in zip(self._mcaps, self._channel_topic, self._select(topics)):
            if cids is not None and not cids:
                continue
            for cid, t, data in m.messages(cids):
                topic = ctopic.get(cid)
                if topic is None:       # channel defined inside a chunk we just read
                    ch = m.channels.get(cid)
                    if ch is None or ch.topic not in self.topics:
                        continue
                    topic = ch.topic
                yield topic, t, data

    def decoder(self, topic: str):
        """A function raw CDR -> message object (rosbags typestore) for ``topic``."""
        try:
            msgtype = self.topics[topic].msgtype
        except KeyError as err:
            raise BagError(f'{self.path}: no topic {topic} in the bag') from err
        return make_decoder(msgtype, self.topics[topic].msgdef)

    def decoded(self, topics=None) -> Iterator[tuple[str, int, object]]:
        """``(topic, log time ns, message)`` decoded with rosbags' typestore."""
        decoders = {}
        for topic, t, data in self.messages(topics):
            dec = decoders.get(topic)
            if dec is None:
                dec = decoders[topic] = self.decoder(topic)
            yield topic, t, dec(data)

    def close(self) -> None:
        for m in self._mcaps:
            m.close()
        self._mcaps = []

    def __enter__(self) -> 'Bag':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def describe(self) -> str:
        """A short human-readable status line (complete, or recovered with the count)."""
        if self.complete:
            return f'{self.path}: complete, {self.message_count} messages'
        return (f'{self.path}: INCOMPLETE bag (recorder stopped without closing it); '
                f'recovered {self.message_count} messages up to the damage ({self.damage})')


def make_decoder(msgtype: str, msgdef: str = ''):
    """raw CDR -> message object for ``msgtype``; non-standard types from ``msgdef``.

    Raises
    ------
    BagError
        The type is neither a standard Jazzy type nor defined by ``msgdef``.
    """
    store = typestore()
    try:
        msgtype = normalize_type(msgtype)
    except BagError as err:
        raise BagError(f'unknown message type {msgtype!r}') from err
    if msgtype not in store.fielddefs:
        if not msgdef:
            raise BagError(f'unknown message type {msgtype!r}: not a standard ROS 2 type and '
                           f'the bag holds no definition for it')
        from rosbags.typesys import get_types_from_msg
        from rosbags.typesys import TypesysError

        try:
            store.register(get_types_from_msg(msgdef, msgtype))
        except (TypesysError, ValueError) as err:
            raise BagError(f'unknown message type {msgtype!r}: its definition does not '
                           f'parse ({err})') from err
    deserialize = store.deserialize_cdr

    def decode(data):
        return deserialize(bytes(data), msgtype)

    return decode


def open_bag(path) -> Bag:
    """Open a rosbag2 directory (MCAP storage) or a single ``.mcap`` file for reading.

    A bag without MCAP summary/footer or without metadata.yaml (recorder killed) is
    recovered: every complete record up to the damage is read, ``bag.complete`` is False,
    ``bag.damage`` says where reading stopped.

    Raises
    ------
    BagError
        Path missing, not a bag, empty directory, unsupported storage.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such file or directory')
    if path.is_file():
        if path.name == 'metadata.yaml':
            return open_bag(path.parent)
        return Bag(path, [path], None)
    if not path.is_dir():
        raise BagError(f'{path}: not a file or directory')
    entries = list(path.iterdir())
    if not entries:
        raise BagError(f'{path}: empty directory, not a bag')
    metadata = None
    meta_path = path / 'metadata.yaml'
    if meta_path.is_file():
        try:
            loaded = yaml.safe_load(meta_path.read_text())
        except (OSError, yaml.YAMLError) as err:
            raise BagError(f'{meta_path}: unreadable metadata ({err})') from err
        if not isinstance(loaded, dict) or not isinstance(
                loaded.get('rosbag2_bagfile_information'), dict):
            raise BagError(f'{meta_path}: not rosbag2 metadata')
        metadata = loaded['rosbag2_bagfile_information']
        storage = metadata.get('storage_identifier', '')
        if storage != 'mcap':
            raise BagError(f'{path}: storage {storage!r} is not supported (MCAP bags only)')
        if metadata.get('compression_mode') not in (None, '', 'none', 'NONE'):
            raise BagError(f'{path}: file/message compression '
                           f'{metadata.get("compression_mode")!r} is not supported '
                           f'(MCAP chunk compression is)')
        files = [path / rel for rel in metadata.get('relative_file_paths') or []]
        missing = [f for f in files if not f.is_file()]
        if missing:
            raise BagError(f'{path}: files listed in metadata.yaml are missing: '
                           f'{", ".join(str(m.name) for m in missing)}')
        if not files:
            raise BagError(f'{path}: metadata.yaml lists no files')
    else:
        files = sorted(p for p in entries if p.suffix == '.mcap' and p.is_file())
        if not files:
            raise BagError(f'{path}: not a bag (no metadata.yaml, no .mcap file)')
    return Bag(path, files, metadata)
