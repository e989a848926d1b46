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
from collections.abc import Callable, Iterable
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


class _Channel:
    """Accumulates one channel's messages and decodes them in batches of a few MB."""

    BATCH_BYTES = 4 << 20

    def __init__(self, topic: str, schema_name: str, keep_text: bool) -> None:
        self.topic = topic
        self.schema_name = schema_name
        self.keep_text = keep_text
        self.types: dict[str, str] | None = None
        self.times: list[FloatArray] = []
        self.blocks: list[tuple[list[str], np.ndarray]] = []
        self.records: list[dict[str, Any]] = []
        self.pending: list[bytes] = []
        self.pending_bytes = 0
        self.count = 0

    def add(self, log_time_ns: np.ndarray, messages: list[bytes]) -> None:
        if not messages:
            return
        self.count += len(messages)
        self.times.append(log_time_ns.astype(np.float64) * 1e-9)
        if self.types is None and not self.blocks and not self.pending:
            self.types = _field_types(messages[0])
        self.pending.extend(messages)
        self.pending_bytes += sum(map(len, messages))
        if self.pending_bytes >= self.BATCH_BYTES:
            self.flush()

    def flush(self) -> None:
        if not self.pending:
            return
        messages, self.pending, self.pending_bytes = self.pending, [], 0
        if self.types is not None:
            fast = _decode_arrow(messages, self.types, self.keep_text)
            if fast is not None:
                names, values, records = fast
                self.blocks.append((names, values))
                self.records.extend(records)
                return
        self._slow(messages)

    def _slow(self, messages: list[bytes]) -> None:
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
        self.blocks.append((numeric, cols))
        if self.keep_text:
            other = [key for key in keys if key not in numeric]
            self.records.extend(
                {key: o.get(key) for key in other} if isinstance(o, dict) else {} for o in objs
            )

    def topic_result(self) -> Topic:
        self.flush()
        t = np.concatenate(self.times) if self.times else np.zeros(0)
        names: dict[str, None] = {}
        for keys, _ in self.blocks:
            names.update(dict.fromkeys(keys))
        columns: dict[str, FloatArray] = {}
        for name in names:
            parts = []
            for keys, block in self.blocks:
                if name in keys:
                    parts.append(block[:, keys.index(name)])
                else:
                    parts.append(np.full(block.shape[0], np.nan))
            columns[name] = np.concatenate(parts) if parts else np.zeros(0)
        self.blocks = []
        return Topic(self.topic, self.schema_name, t, columns, self.records)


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
        import zstandard

        return bytes(zstandard.ZstdDecompressor().decompress(data, max_output_size=size))
    if compression == "lz4":
        import lz4.frame  # type: ignore[import-untyped]

        return bytes(lz4.frame.decompress(data))
    raise LogReadError(path, f"unsupported chunk compression {compression!r}")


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
        self.channels[cid] = _Channel(topic, schema, keep_text) if wanted else None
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


def _read_indexed(f: BinaryIO, r: _Reader, progress: Progress | None) -> bool:
    """The fast path; False when the file has no usable summary (then nothing was consumed)."""
    from mcap.data_stream import ReadDataStream
    from mcap.exceptions import McapError
    from mcap.reader import SeekingReader
    from mcap.records import Chunk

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
    wanted = {cid for cid, c in r.channels.items() if c is not None}
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    for k, ci in enumerate(chunks):
        todo = {cid: off for cid, off in ci.message_index_offsets.items() if cid in wanted}
        skipped = {cid for cid in ci.message_index_offsets if cid not in wanted}
        if todo:
            f.seek(ci.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(f))
            buf = _decompress(r.path, chunk.compression, chunk.data, chunk.uncompressed_size)
            for cid, off in sorted(todo.items(), key=lambda kv: kv[1]):
                f.seek(off)
                op, length = _REC_HEAD.unpack(f.read(9))
                body = f.read(length)
                if op != _OP_MESSAGE_INDEX or len(body) != length:
                    raise LogReadError(r.path, f"bad message index at byte {off}")
                entries = np.frombuffer(body, dtype="<u8", offset=6).reshape(-1, 2)
                if entries.size:
                    times, data = _cut(buf, entries[:, 1])
                    r.messages(cid, times, data)
        for cid in skipped:
            # Counted from the index alone: these channels are not decoded.
            f.seek(ci.message_index_offsets[cid])
            _, length = _REC_HEAD.unpack(f.read(9))
            topic = summary.channels[cid].topic
            r.counts[topic] = r.counts.get(topic, 0) + max(0, (length - 6) // 16)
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
        r = _Reader(p, want, skip, texts)
        if _read_indexed(f, r, progress):
            return r.result(truncated=False)
        r = _Reader(p, want, skip, texts)
        truncated = _read_sequential(f, r, size, progress)
        return r.result(truncated=truncated)
