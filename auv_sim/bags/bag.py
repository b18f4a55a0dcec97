"""rosbag2 bags (MCAP storage) written and read through the ``mcap`` library; QoS and types
through ``rosbags``. No rclpy: the recorder feeds raw CDR, ``auv-etc report`` reads without ROS.

Written (what ``ros2 bag record -s mcap`` with zstd chunks writes): ``<dir>/metadata.yaml``
(``rosbag2_bagfile_information`` v9, QoS lists, RIHS01 type hashes) and ``<dir>/<dir>_0.mcap``
by ``mcap.writer.Writer``: profile ``ros2``, ``ros2msg`` schemas, ``cdr`` channels with
``offered_qos_profiles``/``topic_type_hash``, zstd chunks with CRCs, message indexes, summary,
the ``rosbag2`` metadata record, and ours, ``auv_etc`` (``topic_bytes``; ``scenario``). The
stream is unbuffered: a recorder killed at any instant leaves every closed chunk readable.

Read: schemas, channels, counts and metadata from the summary (mcap's ``SeekingReader``);
messages chunk by chunk from the chunk indexes (mcap's ``Chunk.read`` and decompression; the
records of a chunk by ``_chunk_messages``, the one reader of our own); a file without
summary (killed writer, cut file) by mcap's ``StreamReader`` up to the damage. Neither
library's message iterator serves a 400 s bag (800,000 messages) well here: the
``SeekingReader`` queue makes 160k messages/s, rosbags' ``Reader`` 380k/s for all topics but
it parses every message-index entry in Python to pick topics (``bench/bench_bag.py``).
"""
from __future__ import annotations

import json
import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator

import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, get_chunk_data_stream
from mcap.writer import CompressionType, IndexType, Writer
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                QosReliability, QosTime)
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos

from auv_sim.bags.typestore import typestore
from auv_sim.validation import AuvEtcError

MAGIC = b'\x89MCAP0\r\n'
#: This project's MCAP metadata record: ``topic_bytes`` (payload bytes per topic, at close)
#: and ``scenario`` (the ``scenario_to_dict`` JSON, written by the recorder at open).
AUV_ETC_METADATA = 'auv_etc'
#: (record, key) of the scenario in that record.
SCENARIO_METADATA = (AUV_ETC_METADATA, 'scenario')
#: ``log_time`` of that record: what a message's log time is. The graph's recorder writes
#: :data:`LOG_TIME_PUBLICATION` (the simulated time it was published at); bags recorded
#: before have no such key and log every message at its header stamp, so a delivery of
#: the acoustic link sits at its sample time there, not at its arrival.
LOG_TIME_METADATA = (AUV_ETC_METADATA, 'log_time')
#: The value of :data:`LOG_TIME_METADATA` in a bag whose log times are publication steps.
LOG_TIME_PUBLICATION = 'publication step'
#: Its value in a bag of a free-running graph (``auv-etc run --free``): each message is
#: logged at the time the recorder received it, on its ROS clock (sim time from ``/clock``),
#: as rosbag2 logs; the stamps stay in the messages.
LOG_TIME_RECEIVE = 'receive time'
#: rmw's "infinite" duration as rosbag2 (Jazzy) writes it in metadata.yaml v9.
INFINITE = (9223372036, 854775807)
_ENUMS = {'history': QosHistory, 'reliability': QosReliability,
          'durability': QosDurability, 'liveliness': QosLiveliness}
_TIMES = ('deadline', 'lifespan', 'liveliness_lease_duration')


class BagError(AuvEtcError):
    """A bag cannot be written or read: not a bag, empty, damaged beyond use, unknown type."""


@dataclass(frozen=True)
class QosProfile:
    """An offered QoS profile in rosbag2 v9 spelling (lower-case names); the default is the
    project's topic QoS (doc/explanation/design.md): RELIABLE, VOLATILE, KEEP_LAST 1000."""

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
        v = dict(self.__dict__)
        v.update({k: e[v[k].upper()] for k, e in _ENUMS.items()})
        v.update({k: QosTime(*v[k]) for k in _TIMES})
        return dump_qos_v9([Qos(**v)])[0]

    @classmethod
    def from_dict(cls, item: dict) -> 'QosProfile':
        """From a v9 (names) or v8 (integers) dict; unknown enum values read as 'unknown'."""
        try:
            v = parse_qos([item])[0]._asdict()
        except (KeyError, TypeError) as err:
            raise BagError(f'offered QoS profile without {err}: {item!r}') from err
        return cls(**{**v, **{k: v[k].name.lower() for k in _ENUMS},
                      **{k: tuple(v[k]) for k in _TIMES}})


def parse_qos_profiles(value) -> list[QosProfile]:
    """From a YAML list (v9 metadata.yaml), its text (MCAP channel metadata), or ''."""
    try:
        value = yaml.safe_load(value) if isinstance(value, str) else value
    except yaml.YAMLError as err:
        raise BagError(f'offered_qos_profiles is not YAML: {err}') from err
    if not isinstance(value, (list, type(None))):
        raise BagError(f'offered_qos_profiles is not a list: {value!r}')
    return [QosProfile.from_dict(item) for item in value or () if isinstance(item, dict)]


def normalize_type(msgtype: str) -> str:
    """``nav_msgs/Odometry`` -> ``nav_msgs/msg/Odometry``; full names pass through."""
    parts = msgtype.strip().split('/')
    if len(parts) not in (2, 3) or not all(parts):
        raise BagError(f'not a ROS message type name: {msgtype!r}')
    return f'{parts[0]}/msg/{parts[1]}' if len(parts) == 2 else msgtype.strip()


def message_definition(msgtype: str) -> tuple[str, str]:
    """(ros2msg definition text, RIHS01 hash) of a standard Jazzy type (else BagError)."""
    msgtype, store = normalize_type(msgtype), typestore()
    if msgtype not in store.fielddefs:
        raise BagError(f'unknown message type {msgtype!r} (not a standard ROS 2 Jazzy type)')
    return store.generate_msgdef(msgtype, ros_version=2)[0], store.hash_rihs01(msgtype)


def header_stamp_ns(data) -> int:
    """Header stamp (or ``/clock``'s ``clock``) of raw CDR, ns: every topic of
    doc/explanation/design.md starts with a ``builtin_interfaces/Time`` right after the
    encapsulation header."""
    if len(data) < 12:
        raise BagError(f'CDR message of {len(data)} bytes has no stamp')
    sec, nsec = struct.unpack_from('<iI' if data[1] & 1 else '>iI', data, 4)
    return sec * 1_000_000_000 + nsec


# -- writing ------------------------------------------------------------------------------
class _Unbuffered:
    """The file as mcap's Writer sees it: every write (a chunk, a record) reaches the OS at
    once (mcap wraps a raw file in a BufferedWriter, which would hold small records back)."""

    def __init__(self, path: Path) -> None:
        self.fd, self.pos = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644), 0

    def write(self, data) -> int:
        view = memoryview(data)
        while view:
            view = view[os.write(self.fd, view):]
        self.pos += len(data)
        return len(data)

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:
        pass


class BagWriter:
    """A rosbag2 directory with one MCAP file (zstd chunks) and metadata.yaml v9::

        with BagWriter(path) as bag:
            odom = bag.add_topic('/leader/odom', 'nav_msgs/msg/Odometry')
            bag.write(odom, stamp_ns, cdr_bytes)

    ``path``: a new or empty directory. ``chunk_size``: uncompressed bytes at which a chunk
    is compressed (zstd level 3, mcap's) and written. ``message_index``: Message Index records
    (16 bytes a message; rosbags' and Foxglove's indexed readers need them).
    """

    def __init__(self, path, *, chunk_size: int = 4 * 2**20, compression: str = 'zstd',
                 ros_distro: str = 'jazzy', message_index: bool = True) -> None:
        if compression not in ('zstd', ''):
            raise BagError(f'unsupported chunk compression {compression!r}: zstd or none')
        if chunk_size < 1024:
            raise BagError(f'chunk_size must be >= 1024 bytes, got {chunk_size}')
        self.path = Path(path)
        self.mcap_path = self.path / f'{self.path.name}_0.mcap'
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise BagError(f'{self.path} exists already and is not an empty directory')
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            self._stream = _Unbuffered(self.mcap_path)
        except OSError as err:
            raise BagError(f'cannot create bag {self.path}: {err}') from err
        self.ros_distro = ros_distro
        self._writer = Writer(
            self._stream, chunk_size=int(chunk_size),
            compression=CompressionType.ZSTD if compression else CompressionType.NONE,
            index_types=IndexType.ALL if message_index else IndexType.ALL & ~IndexType.MESSAGE)
        self._writer.start(profile='ros2', library='auv_etc (mcap)')
        self._schemas: dict[str, int] = {}
        self._topics: dict[int, dict] = {}
        self._span = [2**63 - 1, 0]
        self._closed = False

    def add_topic(self, topic: str, msgtype: str, *,
                  offered_qos_profiles: Iterable[QosProfile] | None = None,
                  type_hash: str | None = None, msgdef: str | None = None) -> int:
        """Register a topic; returns the channel id for :meth:`write`. ``msgdef`` (ros2msg)
        and ``type_hash`` (RIHS01) default to the standard Jazzy type's,
        ``offered_qos_profiles`` to the project's topic QoS."""
        self._check_open()
        if not topic.startswith('/'):
            raise BagError(f'topic names are absolute: {topic!r}')
        if any(t['name'] == topic for t in self._topics.values()):
            raise BagError(f'topic {topic} added twice')
        msgtype = normalize_type(msgtype)
        if msgdef is None or type_hash is None:
            std_def, std_hash = message_definition(msgtype)
            msgdef = std_def if msgdef is None else msgdef
            type_hash = std_hash if type_hash is None else type_hash
        qos = [QosProfile()] if offered_qos_profiles is None else list(offered_qos_profiles)
        if msgtype not in self._schemas:
            self._schemas[msgtype] = self._writer.register_schema(msgtype, 'ros2msg',
                                                                  msgdef.encode())
        cid = self._writer.register_channel(topic, 'cdr', self._schemas[msgtype], {
            'offered_qos_profiles': yaml.safe_dump([q.to_dict() for q in qos],
                                                   sort_keys=False).strip() if qos else '',
            'topic_type_hash': type_hash})
        self._topics[cid] = {'name': topic, 'type': msgtype, 'hash': type_hash, 'qos': qos,
                             'count': 0, 'bytes': 0}
        return cid

    def add_metadata(self, name: str, items: dict[str, str]) -> None:
        """An MCAP Metadata record, written now (outside the pending chunk: a recorder
        killed later leaves it readable). ``items``: str -> str."""
        self._check_open()
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in items.items()):
            raise BagError(f'metadata {name!r}: keys and values must be strings, got {items!r}')
        self._writer.add_metadata(name, dict(items))

    def write(self, channel_id: int, log_time: int, data) -> None:
        """One message (raw CDR) with log time = publish time ``log_time`` ns."""
        try:
            topic = self._topics[channel_id]
        except KeyError as err:
            raise BagError(f'unknown channel id {channel_id}') from err
        topic['count'] += 1
        topic['bytes'] += len(data)
        span = self._span
        if log_time < span[0]:
            span[0] = log_time
        if log_time > span[1]:
            span[1] = log_time
        self._writer.add_message(channel_id, log_time, data, log_time)

    @property
    def message_count(self) -> int:
        return sum(t['count'] for t in self._topics.values())

    def counts(self) -> dict[str, int]:
        """Messages written so far per topic."""
        return {t['name']: t['count'] for t in self._topics.values()}

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f'bag {self.path} is closed')

    def _metadata(self) -> dict:
        n = self.message_count
        start, duration = (self._span[0], self._span[1] - self._span[0]) if n else (0, 0)

        def span():     # fresh dicts each time: shared ones would become YAML anchors
            return {'duration': {'nanoseconds': duration},
                    'starting_time': {'nanoseconds_since_epoch': start}, 'message_count': n}

        topics = [{'topic_metadata': {
            'name': t['name'], 'type': t['type'], 'serialization_format': 'cdr',
            'offered_qos_profiles': [q.to_dict() for q in t['qos']],
            'type_description_hash': t['hash']}, 'message_count': t['count']}
            for t in self._topics.values()]
        return {'version': 9, 'storage_identifier': 'mcap', **span(),
                'topics_with_message_count': topics, 'compression_format': '',
                'compression_mode': '', 'relative_file_paths': [self.mcap_path.name],
                'files': [{'path': self.mcap_path.name, **span()}], 'custom_data': {},
                'ros_distro': self.ros_distro}

    def close(self) -> Path:
        """The last chunk, metadata records, summary, footer, then metadata.yaml."""
        if self._closed:
            return self.path
        meta = self._metadata()
        self._writer.add_metadata('rosbag2', {'serialized_metadata': yaml.safe_dump(
            meta, sort_keys=False), 'ROS_DISTRO': self.ros_distro})
        self._writer.add_metadata(AUV_ETC_METADATA, {'topic_bytes': json.dumps(
            {t['name']: t['bytes'] for t in self._topics.values()})})
        self._writer.finish()
        self.abort()
        tmp = self.path / 'metadata.yaml.tmp'
        tmp.write_text(yaml.safe_dump({'rosbag2_bagfile_information': meta}, sort_keys=False))
        tmp.replace(self.path / 'metadata.yaml')
        return self.path

    def abort(self) -> None:
        """Stop without summary or metadata (what a killed recorder leaves)."""
        if not self._closed:
            self._closed = True
            os.close(self._stream.fd)

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        try:            # a bag closed on error is still a complete bag
            self.close()
        except Exception:  # noqa: BLE001 - the original error matters more
            if exc_type is None:
                raise
            self.abort()


# -- reading ------------------------------------------------------------------------------
@dataclass
class TopicInfo:
    """One topic of a bag; ``bytes``: the sum of its CDR payload sizes (as on the wire)."""

    name: str
    msgtype: str
    count: int
    bytes: int | None
    offered_qos_profiles: list[QosProfile]
    type_hash: str
    msgdef: str


class _McapFile:
    """One MCAP file: its summary, or what mcap's StreamReader recovers up to the damage."""

    def __init__(self, path: Path) -> None:
        self.path, self.counts, self.metadata, self.damage = path, {}, [], None
        self.span, self.chunks = [], []
        try:
            with open(path, 'rb') as f:
                head = f.read(8)
                summary = self._summary(f) if head == MAGIC else None
        except OSError as err:
            raise BagError(f'{path}: cannot read ({err})') from err
        if head != MAGIC:
            raise BagError(f'{path}: {"not" if head else "empty file, not"} an MCAP file')
        self.complete = summary is not None
        if summary is None:
            self.schemas, self.channels = {}, {}
            for rec in self.records():
                if isinstance(rec, Message):
                    self.counts[rec.channel_id] = self.counts.get(rec.channel_id, 0) + 1
                    self.span = [min(self.span[:1] + [rec.log_time]), rec.log_time]
                elif isinstance(rec, Metadata):
                    self.metadata.append((rec.name, rec.metadata))
            self.damage = self.damage or 'no summary (the writer did not finish)'

    def _summary(self, f):
        try:
            f.seek(0)
            reader = make_reader(f)
            summary = reader.get_summary()
            stats = summary.statistics if summary else None
            if stats is None:
                return None
            self.metadata = [(m.name, m.metadata) for m in reader.iter_metadata()]
        except (McapError, ValueError, struct.error):
            return None
        self.schemas, self.channels = summary.schemas, summary.channels
        self.chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
        self.counts = dict(stats.channel_message_counts)
        if stats.message_count:
            self.span = [stats.message_start_time, stats.message_end_time]
        return summary

    def records(self) -> Iterator:
        """Every record (chunks opened, CRCs checked) up to the end or the damage, which
        ``damage`` then names; schemas and channels are learnt on the way."""
        with open(self.path, 'rb') as f:
            records = StreamReader(f, validate_crcs=True).records
            while True:
                try:
                    rec = next(records)
                except StopIteration:
                    return
                except Exception as err:  # noqa: BLE001 - any failure ends the recovery
                    what = 'truncated' if isinstance(err, EndOfFile) else 'corrupt'
                    self.damage = f'{what} at byte {f.tell()} ({type(err).__name__}: {err})'
                    return
                if isinstance(rec, (Schema, Channel)):
                    (self.schemas if isinstance(rec, Schema) else self.channels)[rec.id] = rec
                yield rec

    def messages(self, cids) -> Iterator[tuple[int, int, bytes]]:
        if not self.complete:
            for rec in self.records():
                if isinstance(rec, Message) and (cids is None or rec.channel_id in cids):
                    yield rec.channel_id, rec.log_time, rec.data
            return
        with open(self.path, 'rb') as f:     # chunk by chunk, from the chunk indexes
            for ci in self.chunks:
                if cids is not None and ci.message_index_offsets and \
                        cids.isdisjoint(ci.message_index_offsets):
                    continue
                f.seek(ci.chunk_start_offset + 9)       # after opcode and record length
                data, size = get_chunk_data_stream(Chunk.read(ReadDataStream(f)))
                yield from _chunk_messages(data.read(size), cids)


_RECORD = struct.Struct('<BQ')                  # opcode, length
_MESSAGE = struct.Struct('<BQHIQ')              # ... channel id, sequence, log time


def _chunk_messages(data: bytes, cids) -> Iterator[tuple[int, int, bytes]]:
    """(channel id, log time, CDR) of the messages of ``cids`` in decompressed chunk data,
    one ``struct`` call a record. mcap's ``breakup_chunk`` makes a Message object of every
    record (3 us each: 74 % of ``auv-etc report`` of a 400 s formation bag, 800,000
    messages, of which the report needs 360,000: 6.5 s against 4.3 s before, same machine
    and hour); the rest of the file (summary, chunk records, decompression) is mcap's."""
    pos, end = 0, len(data)
    record, message = _RECORD.unpack_from, _MESSAGE.unpack_from
    while pos < end:
        op, length = record(data, pos)
        if op == 0x05:
            cid, log = message(data, pos)[2:5:2]
            if cids is None or cid in cids:
                yield cid, log, data[pos + 31:pos + 9 + length]
        pos += 9 + length


class Bag:
    """A bag opened by :func:`open_bag`: ``path``, ``files`` (MCAP), ``topics`` (name ->
    TopicInfo), ``complete`` (every file has its summary, the directory its metadata.yaml),
    ``recovered`` (read up to the damage), ``damage``, ``has_metadata``, ``start_ns``,
    ``end_ns``."""

    def __init__(self, path: Path, files: list[Path], metadata: dict | None) -> None:
        self.path, self.files, self.metadata = path, files, metadata
        self.has_metadata = metadata is not None
        self._mcaps = [_McapFile(p) for p in files]
        self.complete = all(m.complete for m in self._mcaps) and (
            self.has_metadata or path.is_file())
        damages = [f'{m.path.name}: {m.damage}' for m in self._mcaps if m.damage]
        self.damage = '; '.join(damages) or (None if self.complete else 'metadata.yaml missing')
        self.recovered = not all(m.complete for m in self._mcaps)
        listed = {tm['name']: tm for item in (metadata or {}).get('topics_with_message_count')
                  or () if 'name' in (tm := item.get('topic_metadata') or {})}
        sizes = self.mcap_metadata(AUV_ETC_METADATA).get('topic_bytes')
        sizes = None if self.recovered or not sizes else json.loads(sizes)
        self.topics: dict[str, TopicInfo] = {}
        for m in self._mcaps:
            for cid, ch in m.channels.items():
                tm, schema = listed.get(ch.topic, {}), m.schemas.get(ch.schema_id)
                info = self.topics.setdefault(ch.topic, TopicInfo(
                    ch.topic, schema.name if schema else tm.get('type', ''), 0,
                    None if sizes is None else sizes.get(ch.topic, 0),
                    parse_qos_profiles(ch.metadata.get('offered_qos_profiles')
                                       or tm.get('offered_qos_profiles')),
                    ch.metadata.get('topic_type_hash') or tm.get('type_description_hash', ''),
                    schema.data.decode(errors='replace') if schema else ''))
                info.count += m.counts.get(cid, 0)
        spans = [m.span for m in self._mcaps if m.span]
        self.start_ns = min((s[0] for s in spans), default=None)
        self.end_ns = max((s[1] for s in spans), default=None)

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    def counts(self) -> dict[str, int]:
        return {name: t.count for name, t in self.topics.items()}

    def topic_bytes(self) -> dict[str, int]:
        """Payload bytes per topic; scans the bag once if the summary does not hold them."""
        if any(t.bytes is None for t in self.topics.values()):
            for t in self.topics.values():
                t.bytes = 0
            for topic, _, data in self.messages():
                self.topics[topic].bytes += len(data)
        return {name: t.bytes for name, t in self.topics.items()}

    def mcap_metadata(self, name: str) -> dict[str, str]:
        """The items of the MCAP Metadata records called ``name`` (all files, later keys
        over earlier ones; a recovered bag has those written before the damage)."""
        return {k: v for m in self._mcaps for n, items in m.metadata if n == name
                for k, v in items.items()}

    def messages(self, topics=None) -> Iterator[tuple[str, int, bytes]]:
        """Raw messages ``(topic, log time ns, CDR bytes)`` in file order (per topic:
        publication order); ``topics``: a name or names (default all). A damaged bag
        yields every message up to the damage."""
        wanted = None if topics is None else {topics} if isinstance(topics, str) else set(topics)
        missing = (wanted or set()) - set(self.topics)
        if missing:
            raise BagError(f'{self.path}: no topic {", ".join(sorted(missing))} in the bag '
                           f'(has {", ".join(sorted(self.topics)) or "none"})')
        for m in self._mcaps if wanted is None or wanted else ():
            cids = None if wanted is None else {c for c, ch in m.channels.items()
                                                if ch.topic in wanted}
            for cid, t, data in m.messages(cids):
                yield m.channels[cid].topic, t, data

    def decoder(self, topic: str):
        """raw CDR -> message object (rosbags' typestore) for ``topic``; non-standard types
        from the bag's definition (BagError when there is none)."""
        from rosbags.typesys import TypesysError, get_types_from_msg

        if topic not in self.topics:
            raise BagError(f'{self.path}: no topic {topic} in the bag')
        info, store = self.topics[topic], typestore()
        try:
            msgtype = normalize_type(info.msgtype)
            if msgtype not in store.fielddefs:
                if not info.msgdef.strip():
                    raise BagError('no definition')
                store.register(get_types_from_msg(info.msgdef, msgtype))
        except (BagError, TypesysError, ValueError) as err:
            raise BagError(f'unknown message type {info.msgtype!r}: not a standard ROS 2 type '
                           f'and the bag holds no usable definition ({err})') from err
        return lambda data: store.deserialize_cdr(bytes(data), msgtype)

    def decoded(self, topics=None) -> Iterator[tuple[str, int, object]]:
        """``(topic, log time ns, message)`` decoded with rosbags' typestore."""
        decoders: dict = {}
        for topic, t, data in self.messages(topics):
            yield topic, t, (decoders.get(topic) or decoders.setdefault(
                topic, self.decoder(topic)))(data)

    def close(self) -> None:
        self._mcaps = []

    def __enter__(self) -> 'Bag':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def describe(self) -> str:
        """A short status line: complete, or recovered with the count."""
        if self.complete:
            return f'{self.path}: complete, {self.message_count} messages'
        return (f'{self.path}: INCOMPLETE bag (recorder stopped without closing it); '
                f'recovered {self.message_count} messages up to the damage ({self.damage})')


def open_bag(path) -> Bag:
    """Open a rosbag2 directory (MCAP storage) or a single ``.mcap`` file. A bag without
    MCAP summary or metadata.yaml (recorder killed) is recovered up to the damage
    (``bag.complete`` False, ``bag.damage`` says where). BagError: missing, not a bag."""
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such file or directory')
    if path.is_file():
        return open_bag(path.parent) if path.name == 'metadata.yaml' else Bag(path, [path], None)
    entries = list(path.iterdir())
    if not entries:
        raise BagError(f'{path}: empty directory, not a bag')
    meta_path = path / 'metadata.yaml'
    if not meta_path.is_file():
        files = sorted(p for p in entries if p.suffix == '.mcap' and p.is_file())
        if not files:
            raise BagError(f'{path}: not a bag (no metadata.yaml, no .mcap file)')
        return Bag(path, files, None)
    try:
        meta = (yaml.safe_load(meta_path.read_text()) or {})['rosbag2_bagfile_information']
        storage, mode = meta.get('storage_identifier', ''), meta.get('compression_mode')
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError) as err:
        raise BagError(f'{meta_path}: unreadable or not rosbag2 metadata ({err})') from err
    if storage != 'mcap':
        raise BagError(f'{path}: storage {storage!r} is not supported (MCAP bags only)')
    if mode not in (None, '', 'none', 'NONE'):
        raise BagError(f'{path}: file/message compression {mode!r} is not supported (MCAP '
                       f'chunk compression is)')
    files = [path / rel for rel in meta.get('relative_file_paths') or []]
    missing = [f.name for f in files if not f.is_file()]
    if not files or missing:
        raise BagError(f'{path}: metadata.yaml lists no files' if not files else
                       f'{path}: files listed in metadata.yaml are missing: '
                       f'{", ".join(missing)}')
    return Bag(path, files, meta)
