"""Fast, damage-tolerant index of a rosbag2 MCAP bag: topics, types, QoS, counts, bytes, times.

Used by ``auv-etc report`` and ``auv-etc replay``; no rclpy, no message decoding. Two paths:

- **complete bag** (MCAP footer and summary present): schemas, channels and chunk indexes come
  from the summary; per-message log times from the message indexes; per-message sizes from
  the record headers inside each chunk (one decompression per chunk, sizes gathered with
  numpy), so a 400 s run is indexed in well under a second.
- **damaged bag** (recorder killed: no summary or footer, maybe no metadata.yaml): a linear
  walk through the records, chunk by chunk, that stops at the first truncated or corrupt
  record; everything before it is kept and :attr:`BagIndex.complete` is False.

A rosbag2 directory (``metadata.yaml`` + ``*.mcap``, possibly split into several files) or a
single ``.mcap`` file are accepted.
"""
from __future__ import annotations

import heapq
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np

from auv_sim.scenario import AuvEtcError

MAGIC = b'\x89MCAP0\r\n'

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_DATA_END = 7, 8, 15
#: opcode + length + channel_id + sequence + log_time + publish_time
MESSAGE_OVERHEAD = 1 + 8 + 2 + 4 + 8 + 8


class BagInputError(AuvEtcError):
    """The path is not a readable rosbag2 MCAP bag (or has nothing usable in it)."""


@dataclass
class TopicStats:
    """One topic of a bag (all its channels merged)."""

    topic: str
    msgtype: str
    msgdef: str = ''
    msgdef_encoding: str = ''
    serialization: str = 'cdr'
    qos_yaml: list = field(default_factory=list)  # raw offered_qos_profiles entries
    count: int = 0
    bytes: int = 0
    first_ns: int | None = None
    last_ns: int | None = None
    channel_ids: list = field(default_factory=list)  # (file index, channel id)


@dataclass
class _FileIndex:
    path: Path
    complete: bool
    channels: dict  # id -> (topic, schema_id, encoding, metadata)
    schemas: dict  # id -> (name, encoding, data)
    log_times: dict  # channel id -> list of np arrays
    sizes: dict  # channel id -> list of np arrays (payload bytes)
    damage: str | None = None
    damage_offset: int | None = None
    chunk_offsets: list = field(default_factory=list)  # (chunk start offset) readable chunks
    unchunked: bool = False
    data_end: int | None = None  # linear walk: where the readable records end


@dataclass
class BagIndex:
    """What :func:`index_bag` found. ``complete`` is False when the bag was damaged."""

    path: Path
    files: list
    metadata: dict | None
    topics: dict[str, TopicStats]
    complete: bool
    problems: list[str]
    _files: list = field(default_factory=list, repr=False)
    _times: dict = field(default_factory=dict, repr=False)

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    @property
    def total_bytes(self) -> int:
        return sum(t.bytes for t in self.topics.values())

    @property
    def start_ns(self) -> int | None:
        firsts = [t.first_ns for t in self.topics.values() if t.first_ns is not None]
        return min(firsts) if firsts else None

    @property
    def end_ns(self) -> int | None:
        lasts = [t.last_ns for t in self.topics.values() if t.last_ns is not None]
        return max(lasts) if lasts else None

    @property
    def size_on_disk(self) -> int:
        return sum(p.stat().st_size for p in self.files if p.exists())

    def log_times(self, topic: str) -> np.ndarray:
        """Sorted log times (ns, int64) of every message on ``topic`` (empty if absent)."""
        if topic not in self._times:
            parts = []
            stats = self.topics.get(topic)
            for fidx, cid in (stats.channel_ids if stats else []):
                parts += self._files[fidx].log_times.get(cid, [])
            arr = np.concatenate(parts).astype(np.int64) if parts else np.zeros(0, np.int64)
            arr.sort(kind='stable')
            self._times[topic] = arr
        return self._times[topic]

    def messages(
        self,
        topics: set[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log_time_ns, serialized data) in log-time order (file order among equals).

        ``start_ns`` inclusive, ``end_ns`` inclusive. Only what the index found readable.
        """
        for fidx, findex in enumerate(self._files):
            wanted = {
                cid: ch[0]
                for cid, ch in findex.channels.items()
                if topics is None or ch[0] in topics
            }
            if not wanted:
                continue
            yield from _iter_file_messages(findex, wanted, start_ns, end_ns)

    def last_message(self, topic: str) -> tuple[int, bytes] | None:
        """The last message (log time, data) of ``topic``: decodes only the chunk holding it."""
        times = self.log_times(topic)
        if times.size == 0:
            return None
        last = int(times[-1])
        found = None
        for _, log_ns, data in self.messages({topic}, start_ns=last, end_ns=last):
            found = (log_ns, data)
        return found


# --------------------------------------------------------------------------- raw parsing

def _u16(buf, off):
    return struct.unpack_from('<H', buf, off)[0]


def _u32(buf, off):
    return struct.unpack_from('<I', buf, off)[0]


def _u64(buf, off):
    return struct.unpack_from('<Q', buf, off)[0]


def _str(buf, off):
    n = _u32(buf, off)
    end = off + 4 + n
    if end > len(buf):
        raise ValueError('string past end of record')
    return bytes(buf[off + 4:end]).decode('utf-8'), end


def _bytes(buf, off):
    n = _u32(buf, off)
    end = off + 4 + n
    if end > len(buf):
        raise ValueError('bytes past end of record')
    return bytes(buf[off + 4:end]), end


def _map(buf, off):
    n = _u32(buf, off)
    end = off + 4 + n
    pos = off + 4
    out = {}
    while pos < end:
        key, pos = _str(buf, pos)
        val, pos = _str(buf, pos)
        out[key] = val
    return out, end


def _parse_schema(content):
    sid = _u16(content, 0)
    name, pos = _str(content, 2)
    enc, pos = _str(content, pos)
    data, _ = _bytes(content, pos)
    return sid, (name, enc, data)


def _parse_channel(content):
    cid = _u16(content, 0)
    schema_id = _u16(content, 2)
    topic, pos = _str(content, 4)
    enc, pos = _str(content, pos)
    meta, _ = _map(content, pos)
    return cid, (topic, schema_id, enc, meta)


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == '':
        return data
    if compression == 'zstd':
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == 'lz4':
        import lz4.frame

        return lz4.frame.decompress(data)
    raise ValueError(f'unsupported chunk compression {compression!r}')


def _chunk_records(raw: bytes, offset: int):
    """Decompressed records of the Chunk record whose content starts at ``offset`` in raw."""
    uncompressed_size = _u64(raw, offset + 16)
    compression, pos = _str(raw, offset + 28)
    rec_len = _u64(raw, pos)
    start = pos + 8
    if start + rec_len > len(raw):
        raise ValueError('chunk data past end of file')
    try:
        out = _decompress(compression, raw[start:start + rec_len], uncompressed_size)
    except ValueError:
        raise
    except Exception as err:  # noqa: BLE001 - zstd/lz4 raise their own error types
        raise ValueError(f'chunk does not decompress ({err})') from err
    if len(out) != uncompressed_size:
        raise ValueError('chunk decompressed to the wrong size')
    return out


def _walk(buf, on_record, start=0, end=None):
    """Call on_record(op, content_start, content_end) for each complete record; return the
    offset where walking stopped and an error text (None when it ended cleanly)."""
    end = len(buf) if end is None else end
    pos = start
    while pos < end:
        if pos + 9 > end:
            return pos, f'truncated record header at byte {pos}'
        op = buf[pos]
        length = _u64(buf, pos + 1)
        cstart = pos + 9
        cend = cstart + length
        if cend > end:
            return pos, f'record (opcode {op:#x}) at byte {pos} runs past the end of the data'
        on_record(op, cstart, cend)
        pos = cend
    return pos, None


# --------------------------------------------------------------------------- per-file index

def _index_file(path: Path) -> _FileIndex:
    try:
        with open(path, 'rb') as fh:
            raw = fh.read()
    except OSError as err:
        raise BagInputError(f'{path}: cannot read: {err.strerror}') from err
    if len(raw) < len(MAGIC) or raw[:len(MAGIC)] != MAGIC:
        raise BagInputError(f'{path}: not an MCAP file (bad magic)')
    fast = _index_with_summary(path, raw)
    if fast is not None:
        return fast
    linear = _index_linear(path, raw)
    if linear.damage is None:
        linear.damage = ('no valid MCAP summary or footer (the file was cut off after its data '
                         'section); every data record was readable')
        linear.complete = False
    return linear


def _footer(raw: bytes):
    """(summary_start, summary_offset_start) if the file ends with a valid footer."""
    tail = 8 + 9 + 20
    if len(raw) < len(MAGIC) + tail or raw[-8:] != MAGIC:
        return None
    fpos = len(raw) - tail
    if raw[fpos] != OP_FOOTER or _u64(raw, fpos + 1) != 20:
        return None
    summary_start = _u64(raw, fpos + 9)
    summary_offset_start = _u64(raw, fpos + 17)
    if summary_start == 0 or summary_start > fpos:
        return None
    return summary_start, summary_offset_start


def _index_with_summary(path: Path, raw: bytes) -> _FileIndex | None:
    footer = _footer(raw)
    if footer is None:
        return None
    summary_start, _ = footer
    fpos = len(raw) - (8 + 9 + 20)
    schemas, channels, chunk_indexes = {}, {}, []

    def on_summary(op, cs, ce):
        content = memoryview(raw)[cs:ce]
        if op == OP_SCHEMA:
            sid, val = _parse_schema(content)
            schemas[sid] = val
        elif op == OP_CHANNEL:
            cid, val = _parse_channel(content)
            channels[cid] = val
        elif op == OP_CHUNK_INDEX:
            chunk_indexes.append(cs)

    try:
        _, err = _walk(raw, on_summary, summary_start, fpos)
    except (ValueError, struct.error):
        return None
    if err is not None or not channels:
        return None
    findex = _FileIndex(path, True, channels, schemas, {}, {})
    if not chunk_indexes:
        # summary but unchunked messages: the linear walk reads them, still complete
        linear = _index_linear(path, raw)
        linear.complete = linear.damage is None
        return linear
    try:
        for cs in chunk_indexes:
            chunk_start = _u64(raw, cs + 16)
            offsets_map_len = _u32(raw, cs + 32)
            mi_offsets = []
            pos = cs + 36
            for _ in range(offsets_map_len // 10):
                mi_offsets.append(_u64(raw, pos + 2))
                pos += 10
            records = _chunk_records(raw, chunk_start + 9)
            rec_arr = np.frombuffer(records, dtype=np.uint8)
            findex.chunk_offsets.append(chunk_start)
            for mio in mi_offsets:
                if raw[mio] != OP_MESSAGE_INDEX:
                    raise ValueError('message index offset does not point at a message index')
                cid = _u16(raw, mio + 9)
                n = _u32(raw, mio + 11) // 16
                pairs = np.frombuffer(raw, dtype='<u8', count=2 * n, offset=mio + 15)
                pairs = pairs.reshape(n, 2)
                offs = pairs[:, 1].astype(np.int64)
                # record length (u64 little endian) right after each record's opcode byte
                gather = rec_arr[(offs + 1)[:, None] + np.arange(8)]
                lengths = gather.copy().view('<u8').reshape(-1).astype(np.int64)
                findex.log_times.setdefault(cid, []).append(pairs[:, 0].astype(np.int64))
                findex.sizes.setdefault(cid, []).append(lengths - (MESSAGE_OVERHEAD - 9))
    except (ValueError, struct.error, IndexError) as err:
        findex_linear = _index_linear(path, raw)
        findex_linear.damage = findex_linear.damage or f'index unusable ({err})'
        return findex_linear
    return findex


def _index_linear(path: Path, raw: bytes) -> _FileIndex:
    """Walk the records from the start; stop at the first truncated or corrupt one."""
    findex = _FileIndex(path, False, {}, {}, {}, {})
    times: dict = {}
    sizes: dict = {}

    def scan(buf, start, end, tmp_times, tmp_sizes):
        pos = start
        while pos < end:
            if pos + 9 > end:
                raise ValueError('truncated record inside a chunk')
            op = buf[pos]
            length = _u64(buf, pos + 1)
            cs, ce = pos + 9, pos + 9 + length
            if ce > end:
                raise ValueError('record runs past the end of its chunk')
            if op == OP_MESSAGE:
                cid = _u16(buf, cs)
                tmp_times.setdefault(cid, []).append(_u64(buf, cs + 6))
                tmp_sizes.setdefault(cid, []).append(ce - cs - (MESSAGE_OVERHEAD - 9))
            elif op == OP_SCHEMA:
                sid, val = _parse_schema(memoryview(buf)[cs:ce])
                findex.schemas[sid] = val
            elif op == OP_CHANNEL:
                cid, val = _parse_channel(memoryview(buf)[cs:ce])
                findex.channels[cid] = val
            pos = ce

    pos = len(MAGIC)
    damage = None
    while True:
        if pos == len(raw):
            damage = 'no data-end record, summary or footer (the recording was not closed)'
            break
        if pos + 9 > len(raw):
            damage = f'file ends inside a record header at byte {pos}'
            break
        op = raw[pos]
        length = _u64(raw, pos + 1)
        cs, ce = pos + 9, pos + 9 + length
        if ce > len(raw):
            damage = (f'record (opcode {op:#04x}) at byte {pos} is cut off: '
                      f'{ce - len(raw)} of its {length} bytes are missing')
            break
        try:
            if op == OP_CHUNK:
                records = _chunk_records(raw, cs)
                tmp_t: dict = {}
                tmp_s: dict = {}
                scan(records, 0, len(records), tmp_t, tmp_s)
                findex.chunk_offsets.append(pos)
            elif op in (OP_MESSAGE, OP_SCHEMA, OP_CHANNEL):
                tmp_t, tmp_s = {}, {}
                scan(raw, pos, ce, tmp_t, tmp_s)
                if op == OP_MESSAGE:
                    findex.unchunked = True
            else:
                tmp_t, tmp_s = {}, {}
        except (ValueError, struct.error, UnicodeDecodeError) as exc:
            damage = f'corrupt record (opcode {op:#04x}) at byte {pos}: {exc}'
            break
        # a chunk counts all or nothing: commit only once it parsed completely
        for cid, vals in tmp_t.items():
            times.setdefault(cid, []).extend(vals)
            sizes.setdefault(cid, []).extend(tmp_s[cid])
        if op in (OP_DATA_END, OP_FOOTER):
            break
        pos = ce
    findex.damage = damage
    findex.damage_offset = pos if damage else None
    findex.data_end = pos
    findex.complete = damage is None
    findex.log_times = {k: [np.asarray(v, dtype=np.int64)] for k, v in times.items()}
    findex.sizes = {k: [np.asarray(v, dtype=np.int64)] for k, v in sizes.items()}
    return findex


def _iter_file_messages(findex: _FileIndex, wanted: dict, start_ns, end_ns):
    """Messages of one file in log-time order, merging chunks whose time ranges overlap."""
    with open(findex.path, 'rb') as fh:
        raw = fh.read()
    lo = -1 if start_ns is None else start_ns
    hi = 2**63 if end_ns is None else end_ns

    def chunk_messages(records, base_key, start=0, stop=None):
        out = []

        def handler(op, cs, ce):
            if op == OP_MESSAGE:
                cid = _u16(records, cs)
                if cid in wanted:
                    log_ns = _u64(records, cs + 6)
                    if lo <= log_ns <= hi:
                        out.append((log_ns, base_key, cs, wanted[cid], bytes(records[cs + 22:ce])))
        _walk(records, handler, start, stop)
        return out

    sources = []
    for i, off in enumerate(findex.chunk_offsets):
        start_t = _u64(raw, off + 9)
        end_t = _u64(raw, off + 17)
        if end_t < lo or start_t > hi:
            continue
        sources.append((start_t, i, off))
    if findex.unchunked:
        top = chunk_messages(raw, -1, len(MAGIC), findex.data_end or len(raw))
        top.sort(key=lambda m: (m[0], m[2]))
        for log_ns, _, _, topic, data in top:
            yield topic, log_ns, data
        return
    sources.sort()
    heap: list = []
    si = 0
    while si < len(sources) or heap:
        # load every chunk that may hold a message earlier than the heap's head
        while si < len(sources) and (not heap or sources[si][0] <= heap[0][0]):
            _, i, off = sources[si]
            for item in chunk_messages(_chunk_records(raw, off + 9), i):
                heapq.heappush(heap, item)
            si += 1
        if heap:
            log_ns, _, _, topic, data = heapq.heappop(heap)
            yield topic, log_ns, data


# --------------------------------------------------------------------------- bag level

def _resolve_files(path: Path) -> tuple[list[Path], dict | None, list[str]]:
    problems: list[str] = []
    if not path.exists():
        raise BagInputError(f'{path}: no such file or directory')
    if path.is_file():
        if path.name == 'metadata.yaml':
            return _resolve_files(path.parent)
        return [path], None, problems
    if not path.is_dir():
        raise BagInputError(f'{path}: not a file or directory')
    metadata = None
    meta_path = path / 'metadata.yaml'
    files: list[Path] = []
    if meta_path.is_file():
        import yaml

        try:
            doc = yaml.safe_load(meta_path.read_text())
            metadata = doc['rosbag2_bagfile_information']
        except (yaml.YAMLError, KeyError, TypeError) as err:
            problems.append(f'metadata.yaml unreadable ({err.__class__.__name__}); ignored')
            metadata = None
        if metadata is not None:
            storage = metadata.get('storage_identifier', 'mcap')
            if storage != 'mcap':
                raise BagInputError(
                    f'{path}: rosbag2 bag with {storage!r} storage; only MCAP bags are supported '
                    '(convert with rosbags-convert or ros2 bag convert)'
                )
            for rel in metadata.get('relative_file_paths') or []:
                candidate = path / rel
                if candidate.is_file():
                    files.append(candidate)
                else:
                    problems.append(f'{rel} listed in metadata.yaml is missing')
    else:
        problems.append('no metadata.yaml (the recorder did not close the bag)')
    if not files:
        files = sorted(p for p in path.glob('*.mcap') if p.is_file())
    if not files:
        others = sorted(p.name for p in path.iterdir())
        if not others:
            raise BagInputError(f'{path}: empty directory, not a bag')
        if any(n.endswith('.db3') for n in others):
            raise BagInputError(f'{path}: SQLite3 rosbag2 bag; only MCAP bags are supported')
        raise BagInputError(f'{path}: no .mcap file in this directory, not a rosbag2 MCAP bag')
    return files, metadata, problems


def index_bag(path: str | os.PathLike) -> BagIndex:
    """Index a bag (directory or ``.mcap`` file); raises :class:`BagInputError`."""
    path = Path(path)
    files, metadata, problems = _resolve_files(path)
    indexes = [_index_file(f) for f in files]
    topics: dict[str, TopicStats] = {}
    complete = True
    for fidx, findex in enumerate(indexes):
        if not findex.complete:
            complete = False
            problems.append(f'{findex.path.name}: {findex.damage}')
        for cid, (topic, schema_id, enc, meta) in sorted(findex.channels.items()):
            schema = findex.schemas.get(schema_id)
            msgtype = schema[0] if schema else ''
            stats = topics.get(topic)
            if stats is None:
                stats = topics[topic] = TopicStats(topic, msgtype, serialization=enc)
                if schema:
                    stats.msgdef = schema[2].decode('utf-8', 'replace')
                    stats.msgdef_encoding = schema[1]
            qos = meta.get('offered_qos_profiles')
            if qos:
                stats.qos_yaml.extend(_parse_qos_yaml(qos))
            stats.channel_ids.append((fidx, cid))
            for arr in findex.log_times.get(cid, []):
                if arr.size:
                    stats.count += int(arr.size)
                    first, last = int(arr.min()), int(arr.max())
                    stats.first_ns = first if stats.first_ns is None else min(stats.first_ns, first)
                    stats.last_ns = last if stats.last_ns is None else max(stats.last_ns, last)
            for arr in findex.sizes.get(cid, []):
                stats.bytes += int(arr.sum())
    if metadata is not None:
        for entry in metadata.get('topics_with_message_count') or []:
            meta_topic = entry.get('topic_metadata', {})
            stats = topics.get(meta_topic.get('name'))
            if stats is not None and not stats.qos_yaml:
                stats.qos_yaml.extend(_parse_qos_yaml(meta_topic.get('offered_qos_profiles')))
    return BagIndex(path, files, metadata, topics, complete, problems, _files=indexes)


def _parse_qos_yaml(value) -> list:
    if not value:
        return []
    if isinstance(value, list):
        return value
    import yaml

    try:
        loaded = yaml.safe_load(value)
    except yaml.YAMLError:
        return []
    return loaded if isinstance(loaded, list) else []
