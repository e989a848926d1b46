"""MCAP files into numpy columns per topic, fast, and truncated files up to their last record.

Two paths, both ending in the same per-channel batches:

- a complete file: mcap's own :class:`~mcap.reader.SeekingReader` gives the summary (schemas,
  channels, chunk indexes with their message-index offsets) and the metadata; each wanted chunk
  is read and decompressed once and its messages are cut out by the offsets of its message
  indexes (parsed with numpy, one array per channel), with no Python work per record header;
- a truncated file (no footer or summary, e.g. after ``kill -9``): the records are walked in
  order, with mcap's record classes for the few large records, up to the last complete one;
  what follows is reported in a warning, not refused.

Decoding JSON message by message is what makes Python readers slow (about 3 µs per small
message with :func:`json.loads`, measured). A channel whose messages are flat objects of numbers
and strings (every topic the recorder writes) is decoded in batches of a few MB by pyarrow's
JSON reader instead (C++, columnar; pyarrow is installed with rerun-sdk), about 5x faster. A
batch that does not fit (a nested value, a changed type, a non-standard ``NaN`` token) falls
back to :func:`json.loads`, so the result is the same either way, only slower.
"""

from __future__ import annotations

import io
import json
import math
import struct
from collections import deque
from collections.abc import Callable, Iterable
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from replay.errors import LogReadError
from replay.flightlog import FloatArray

MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 1, 2, 3, 4, 5, 6
_OP_MESSAGE_INDEX, _OP_METADATA, _OP_DATA_END = 7, 0x0C, 0x0F
# Message record body: channel_id u16, sequence u32, log_time u64, publish_time u64, data.
_MSG_HEAD = struct.Struct("<HIQQ")
_REC_HEAD = struct.Struct("<BQ")

Progress = Callable[[float], None]


@dataclass
class Topic:
    """One topic's decoded messages: numeric fields as float64 columns (NaN for null/absent),
    other fields (strings, lists) in ``records`` as the JSON had them (row-aligned)."""

    name: str
    schema_name: str
    log_time_s: FloatArray
    columns: dict[str, FloatArray]
    records: list[dict[str, Any]] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.log_time_s.size)


@dataclass
class McapContent:
    """What :func:`read_mcap` found: topics, metadata records, and warnings about the file."""

    topics: dict[str, Topic]
    metadata: dict[str, dict[str, str]]
    warnings: list[str]
    truncated: bool
    message_counts: dict[str, int]


# --------------------------------------------------------------------------------------------
# Decoding one channel's batch of JSON messages


Block = tuple[list[str], np.ndarray, list[dict[str, Any]]]


class _BoundedPool:
    """One decoding thread, with at most ``depth`` batches in flight: the reader waits rather
    than holding the whole file's JSON in memory when parsing is the slower side."""

    def __init__(self, pool: Executor, depth: int = 2) -> None:
        self.pool = pool
        self.depth = depth
        self.inflight: deque[Future[Block]] = deque()

    def submit(self, fn: Callable[[list[bytes]], Block], messages: list[bytes]) -> Future[Block]:
        while len(self.inflight) >= self.depth:
            self.inflight.popleft().result()
        fut = self.pool.submit(fn, messages)
        self.inflight.append(fut)
        return fut


class _Channel:
    """Accumulates one channel's messages and decodes them in batches of a few MB.

    Batches are decoded on ``pool`` (pyarrow releases the GIL while it parses, so parsing
    overlaps with reading and decompressing the next chunks); results keep their order.
    """

    BATCH_BYTES = 4 << 20

    def __init__(
        self, topic: str, schema_name: str, keep_text: bool, pool: _BoundedPool | None = None
    ) -> None:
        self.topic = topic
        self.schema_name = schema_name
        self.keep_text = keep_text
        self.pool = pool
        self.types: dict[str, str] | None = None
        self.learned = False
        self.times: list[FloatArray] = []
        self.blocks: list[Future[Block] | Block] = []
        self.pending: list[bytes] = []
        self.pending_bytes = 0
        self.count = 0

    def add(self, log_time_ns: np.ndarray, messages: list[bytes]) -> None:
        if not messages:
            return
        self.count += len(messages)
        self.times.append(log_time_ns.astype(np.float64) * 1e-9)
        if not self.learned:
            self.types = _field_types(messages[0])
            self.learned = True
        self.pending.extend(messages)
        self.pending_bytes += sum(map(len, messages))
        if self.pending_bytes >= self.BATCH_BYTES:
            self.flush()

    def flush(self) -> None:
        if not self.pending:
            return
        messages, self.pending, self.pending_bytes = self.pending, [], 0
        if self.pool is not None:
            self.blocks.append(self.pool.submit(self._decode, messages))
        else:
            self.blocks.append(self._decode(messages))

    def _decode(self, messages: list[bytes]) -> Block:
        if self.types is not None:
            fast = _decode_arrow(messages, self.types, self.keep_text)
            if fast is not None:
                return fast
        return self._slow(messages)

    def _slow(self, messages: list[bytes]) -> Block:
        objs: list[Any]
        try:
            objs = json.loads(b"[" + b",".join(messages) + b"]")
        except ValueError:
            objs = []
            for m in messages:
                try:
                    objs.append(json.loads(m))
                except ValueError:
                    objs.append({})
        keys: dict[str, None] = {}
        for o in objs:
            if isinstance(o, dict):
                keys.update(dict.fromkeys(o))
        numeric = [
            key
            for key in keys
            if all(
                not isinstance(o, dict) or o.get(key) is None or _is_number(o.get(key))
                for o in objs
            )
        ]
        cols = np.array(
            [
                [_as_float(o.get(key)) if isinstance(o, dict) else math.nan for key in numeric]
                for o in objs
            ],
            dtype=np.float64,
        ).reshape(len(objs), len(numeric))
        records: list[dict[str, Any]] = []
        if self.keep_text:
            other = [key for key in keys if key not in numeric]
            records = [
                {key: o.get(key) for key in other} if isinstance(o, dict) else {} for o in objs
            ]
        return numeric, cols, records

    def topic_result(self) -> Topic:
        self.flush()
        t = np.concatenate(self.times) if self.times else np.zeros(0)
        done = [b.result() if isinstance(b, Future) else b for b in self.blocks]
        self.blocks = []
        names: dict[str, None] = {}
        records: list[dict[str, Any]] = []
        for keys, _, recs in done:
            names.update(dict.fromkeys(keys))
            records.extend(recs)
        columns: dict[str, FloatArray] = {}
        for name in names:
            parts = []
            for keys, block, _ in done:
                if name in keys:
                    parts.append(block[:, keys.index(name)])
                else:
                    parts.append(np.full(block.shape[0], np.nan))
            columns[name] = np.concatenate(parts) if parts else np.zeros(0)
        return Topic(self.topic, self.schema_name, t, columns, records)


def _field_types(first: bytes) -> dict[str, str] | None:
    """``{field: "number" | "string"}`` of a flat message, or None for anything nested."""
    try:
        obj = json.loads(first)
    except ValueError:
        return None
    if not isinstance(obj, dict):
        return None
    types: dict[str, str] = {}
    for k, v in obj.items():
        if v is None or (_is_number(v) and not isinstance(v, bool)):
            types[k] = "number"
        elif isinstance(v, str):
            types[k] = "string"
        else:
            return None
    return types


def _decode_arrow(
    messages: list[bytes], types: dict[str, str], keep_text: bool
) -> tuple[list[str], np.ndarray, list[dict[str, Any]]] | None:
    """Decode a batch of flat JSON objects with pyarrow's JSON reader (C++, columnar).

    Returns the numeric field names, their ``(n, k)`` values and (with ``keep_text``) the
    string fields per row; None when the batch does not fit (a nested value, a field of another
    type, a non-standard ``NaN`` token), for the slow path.
    """
    try:
        import pyarrow as pa  # type: ignore[import-untyped]
        import pyarrow.json as pj  # type: ignore[import-untyped]
    except ImportError:
        return None
    arrow_type = {"number": pa.float64(), "string": pa.string()}
    schema = pa.schema([(k, arrow_type[t]) for k, t in types.items()])
    try:
        table = pj.read_json(
            pa.BufferReader(b"\n".join(messages)),
            read_options=pj.ReadOptions(use_threads=False, block_size=8 << 20),
            parse_options=pj.ParseOptions(
                explicit_schema=schema, unexpected_field_behavior="infer"
            ),
        )
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError, pa.ArrowTypeError):
        return None
    if table.num_rows != len(messages):
        return None
    numeric: list[str] = []
    text: list[str] = []
    for name in table.column_names:
        t = table.column(name).type
        if pa.types.is_floating(t) or pa.types.is_integer(t) or pa.types.is_null(t):
            numeric.append(name)
        elif pa.types.is_string(t):
            text.append(name)
        else:
            return None
    out = np.empty((table.num_rows, len(numeric)))
    for j, name in enumerate(numeric):
        col = table.column(name).to_numpy(zero_copy_only=False)
        out[:, j] = col.astype(np.float64, copy=False)
    records: list[dict[str, Any]] = []
    if keep_text and text:
        values = [table.column(name).to_pylist() for name in text]
        records = [dict(zip(text, row, strict=True)) for row in zip(*values, strict=True)]
    elif keep_text:
        records = [{} for _ in range(table.num_rows)]
    return numeric, out, records


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float)


def _as_float(v: Any) -> float:
    return float(v) if isinstance(v, int | float) else math.nan


# --------------------------------------------------------------------------------------------
# Cutting messages out of a decompressed chunk


def _decompress(path: Path, compression: str, data: bytes, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        return bytes(_zstd().decompress(data, max_output_size=size))
    if compression == "lz4":
        import lz4.frame  # type: ignore[import-untyped]

        return bytes(lz4.frame.decompress(data))
    raise LogReadError(path, f"unsupported chunk compression {compression!r}")


_ZSTD: list[Any] = []


def _zstd() -> Any:
    """One decompressor for the whole file (making one per chunk costs more than the chunk)."""
    import zstandard

    if not _ZSTD:
        _ZSTD.append(zstandard.ZstdDecompressor())
    return _ZSTD[0]


def _cut(buf: bytes, offsets: np.ndarray) -> tuple[np.ndarray, list[bytes]]:
    """Log times and data of the message records starting at ``offsets`` in ``buf``."""
    u8 = np.frombuffer(buf, dtype=np.uint8)
    offs = np.sort(offsets.astype(np.int64))
    lengths = u8[offs[:, None] + 1 + np.arange(8)].copy().view("<u8").ravel().astype(np.int64)
    times = u8[offs[:, None] + 15 + np.arange(8)].copy().view("<u8").ravel()
    starts = (offs + 31).tolist()
    ends = (offs + 9 + lengths).tolist()
    return times, [buf[s:e] for s, e in zip(starts, ends, strict=True)]


def _walk_records(buf: bytes) -> Iterable[tuple[int, int, int]]:
    """``(opcode, body_start, body_end)`` of each complete record in ``buf``."""
    off, size = 0, len(buf)
    while off + 9 <= size:
        op, length = _REC_HEAD.unpack_from(buf, off)
        end = off + 9 + length
        if end > size:
            return
        yield op, off + 9, end
        off = end


# --------------------------------------------------------------------------------------------
# Reading a file


class _Reader:
    def __init__(
        self, path: Path, topics: set[str] | None, skip: set[str], text_topics: set[str] | None
    ) -> None:
        self.path = path
        self.topics = topics
        self.skip = skip
        self.text_topics = text_topics
        self.schemas: dict[int, str] = {}
        self.channels: dict[int, _Channel | None] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.warnings: list[str] = []
        self.counts: dict[str, int] = {}
        self.topic_of: dict[int, str] = {}
        self.pool: _BoundedPool | None = None

    def decompress(self, compression: str, data: bytes, size: int) -> bytes:
        return _decompress(self.path, compression, data, size)

    def channel(self, cid: int, topic: str, schema_id: int, encoding: str) -> None:
        if cid in self.channels:
            return
        wanted = (
            (self.topics is None or topic in self.topics)
            and topic not in self.skip
            and encoding == "json"
        )
        keep_text = self.text_topics is None or topic in self.text_topics
        schema = self.schemas.get(schema_id, "")
        self.channels[cid] = _Channel(topic, schema, keep_text, self.pool) if wanted else None
        self.topic_of[cid] = topic
        self.counts.setdefault(topic, 0)

    def messages(self, cid: int, times: np.ndarray, data: list[bytes]) -> None:
        ch = self.channels.get(cid)
        if ch is None:
            topic = self.topic_of.get(cid)
            if topic is not None:
                self.counts[topic] += len(data)
            return
        ch.add(times, data)

    def result(self, truncated: bool) -> McapContent:
        topics = {c.topic: c.topic_result() for c in self.channels.values() if c is not None}
        for t in topics.values():
            self.counts[t.name] = len(t)
        return McapContent(topics, self.metadata, self.warnings, truncated, self.counts)


_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression length


def _chunk_records(
    path: Path, body: bytes, decompress: Callable[[str, bytes, int], bytes]
) -> bytes:
    """The uncompressed records of a Chunk record's body (layout of the MCAP specification)."""
    _, _, size, _, clen = _CHUNK_HEAD.unpack_from(body, 0)
    pos = _CHUNK_HEAD.size
    compression = body[pos : pos + clen].decode()
    pos += clen
    (dlen,) = struct.unpack_from("<Q", body, pos)
    pos += 8
    return decompress(compression, body[pos : pos + dlen], size)


def _split_messages(buf: bytes, offs: np.ndarray) -> list[bytes] | None:
    """The data of every message record in ``buf`` (records at ``offs``, sorted), or None when
    ``buf`` holds other records too. Each 31-byte record header is overwritten with a newline
    and spaces, then one C-level ``split`` cuts the messages apart: JSON never holds a raw
    newline, and leading spaces are whitespace to a JSON parser."""
    u8 = np.frombuffer(buf, dtype=np.uint8)
    lengths = u8[offs[:, None] + 1 + np.arange(8)].copy().view("<u8").ravel().astype(np.int64)
    ends = offs + 9 + lengths
    if offs[0] != 0 or ends[-1] != len(buf) or not np.array_equal(offs[1:], ends[:-1]):
        return None
    if not (u8[offs] == _OP_MESSAGE).all():
        return None
    work = u8.copy()
    work[(offs[:, None] + np.arange(31)).ravel()] = np.tile(_HEADER_BLANK, offs.size)
    return work.tobytes().split(b"\n")[1:]


_HEADER_BLANK = np.frombuffer(b"\n" + b" " * 30, dtype=np.uint8)


def _read_indexed(f: BinaryIO, r: _Reader, progress: Progress | None) -> bool:
    """The fast path; False when the file has no usable summary (then nothing was consumed)."""
    from operator import itemgetter

    from mcap.exceptions import McapError
    from mcap.reader import SeekingReader

    try:
        reader = SeekingReader(f)
        summary = reader.get_summary()
        metadata = list(reader.iter_metadata()) if summary is not None else []
    except (McapError, EOFError, struct.error, ValueError, KeyError):
        return False
    if summary is None or not summary.chunk_indexes:
        return False
    for sid, schema in summary.schemas.items():
        r.schemas[sid] = schema.name
    for cid, ch in summary.channels.items():
        r.channel(cid, ch.topic, ch.schema_id, ch.message_encoding)
    for m in metadata:
        r.metadata[m.name] = dict(m.metadata)
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    for k, ci in enumerate(chunks):
        f.seek(ci.chunk_start_offset)
        raw = f.read(ci.chunk_length + ci.message_index_length)
        if len(raw) != ci.chunk_length + ci.message_index_length:
            raise LogReadError(r.path, f"chunk at byte {ci.chunk_start_offset} is cut short")
        # Message indexes follow their chunk: per channel, (log_time, offset) pairs.
        ids, times, offsets = [], [], []
        for op, start, end in _walk_records(raw[ci.chunk_length :]):
            if op != _OP_MESSAGE_INDEX:
                continue
            base = ci.chunk_length + start
            (cid,) = struct.unpack_from("<H", raw, base)
            entries = np.frombuffer(raw, dtype="<u8", count=(end - start - 6) // 8, offset=base + 6)
            entries = entries.reshape(-1, 2)
            ids.append(np.full(entries.shape[0], cid, dtype=np.int64))
            times.append(entries[:, 0])
            offsets.append(entries[:, 1].astype(np.int64))
        if not ids:
            continue
        cid_all, t_all, off_all = (np.concatenate(x) for x in (ids, times, offsets))
        order = np.argsort(off_all, kind="stable")
        cid_all, t_all, off_all = cid_all[order], t_all[order], off_all[order]
        wanted = [c for c in np.unique(cid_all).tolist() if r.channels.get(c) is not None]
        for c in set(np.unique(cid_all).tolist()) - set(wanted):
            topic = r.topic_of.get(c)
            if topic is not None:
                r.counts[topic] = r.counts.get(topic, 0) + int((cid_all == c).sum())
        if not wanted:
            continue
        buf = _chunk_records(r.path, raw[9 : ci.chunk_length], r.decompress)
        parts = _split_messages(buf, off_all)
        for c in wanted:
            sel = np.nonzero(cid_all == c)[0]
            if parts is not None:
                picked = itemgetter(*sel.tolist())(parts)
                data = [picked] if sel.size == 1 else list(picked)
            else:
                _, data = _cut(buf, off_all[sel])
            r.messages(c, t_all[sel], data)
        if progress is not None:
            progress((k + 1) / len(chunks))
    return True


def _read_sequential(f: BinaryIO, r: _Reader, size: int, progress: Progress | None) -> bool:
    """Walk every record in order; returns True when the file ended before its footer."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Chunk, Metadata, Schema

    def record(op: int, body: bytes) -> None:
        if op == _OP_SCHEMA:
            s = Schema.read(ReadDataStream(io.BytesIO(body)))
            r.schemas[s.id] = s.name
        elif op == _OP_CHANNEL:
            c = Channel.read(ReadDataStream(io.BytesIO(body)))
            r.channel(c.id, c.topic, c.schema_id, c.message_encoding)
        elif op == _OP_METADATA:
            m = Metadata.read(ReadDataStream(io.BytesIO(body)))
            r.metadata[m.name] = dict(m.metadata)

    def messages_in(buf: bytes) -> None:
        per: dict[int, tuple[list[int], list[bytes]]] = {}
        for op, start, end in _walk_records(buf):
            if op == _OP_MESSAGE:
                cid, _, log_time, _ = _MSG_HEAD.unpack_from(buf, start)
                times, data = per.setdefault(cid, ([], []))
                times.append(log_time)
                data.append(buf[start + _MSG_HEAD.size : end])
            elif op in (_OP_SCHEMA, _OP_CHANNEL):
                record(op, buf[start:end])
        for cid, (times, data) in per.items():
            if cid not in r.channels:
                r.warnings.append(f"messages on channel {cid} before its definition: skipped")
                continue
            r.messages(cid, np.array(times, dtype=np.uint64), data)

    f.seek(len(MAGIC))
    pos = len(MAGIC)
    last_complete = pos
    while True:
        head = f.read(9)
        if len(head) < 9:
            break
        op, length = _REC_HEAD.unpack(head)
        if length > size - pos - 9:
            break
        body = f.read(length)
        pos += 9 + length
        last_complete = pos
        if op == _OP_CHUNK:
            chunk = Chunk.read(ReadDataStream(io.BytesIO(body)))
            messages_in(_decompress(r.path, chunk.compression, chunk.data, chunk.uncompressed_size))
        elif op == _OP_MESSAGE:
            messages_in(head + body)
        elif op in (_OP_DATA_END, _OP_FOOTER):
            return False
        else:
            record(op, body)
        if progress is not None:
            progress(pos / size)
    lost = size - last_complete
    r.warnings.append(
        f"{r.path}: truncated MCAP (no footer); read up to byte {last_complete} of {size}, "
        f"the last {lost} bytes are an incomplete record and were skipped"
    )
    return True


def read_mcap(
    path: Path | str,
    topics: Iterable[str] | None = None,
    *,
    skip_topics: Iterable[str] = (),
    text_topics: Iterable[str] | None = None,
    progress: Progress | None = None,
) -> McapContent:
    """Decode the JSON channels of an MCAP file (only ``topics`` if given, never
    ``skip_topics``, whose messages are only counted) into columns.

    ``text_topics`` limits which topics keep their non-numeric fields (e.g. event texts);
    None keeps them for all. A truncated file is read up to its last complete record and
    says so in ``warnings``; a file that is not MCAP at all raises :class:`LogReadError`.
    """
    p = Path(path)
    want = set(topics) if topics is not None else None
    texts = set(text_topics) if text_topics is not None else None
    try:
        f = p.open("rb")
    except OSError as exc:
        raise LogReadError(p, f"cannot open: {exc.strerror}") from None
    with f:
        size = p.stat().st_size
        if f.read(len(MAGIC)) != MAGIC:
            raise LogReadError(p, "not an MCAP file (bad magic bytes)")
        f.seek(0)
        skip = set(skip_topics)
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="replay-json") as pool:
            r = _Reader(p, want, skip, texts)
            r.pool = _BoundedPool(pool)
            if _read_indexed(f, r, progress):
                return r.result(truncated=False)
            r = _Reader(p, want, skip, texts)
            r.pool = _BoundedPool(pool)
            truncated = _read_sequential(f, r, size, progress)
            return r.result(truncated=truncated)
