"""MCAP files into numpy columns per topic, fast, and truncated files up to their last record.

One sequential walk over the file's records serves complete and truncated files alike (no
summary needed; a file cut by ``kill -9`` is read up to its last complete record, and what
follows is reported in a warning, not refused). Schema, Channel and Metadata records are parsed
with mcap's record classes. The recorder writes small chunks (a fraction of a second each), so
the work per chunk is kept to C-level calls and done for batches of chunks at once: each chunk
is decompressed, the message indexes that follow it (parsed with numpy) give every message's
channel, time and offset, every 31-byte message header is overwritten with a newline and spaces
and one ``bytes.split`` cuts the messages apart (JSON never holds a raw newline). A chunk that
also holds Schema or Channel records, or has no complete indexes (the last one of a cut file),
is walked record by record instead. Decoding the JSON is :mod:`replay.mcap_decode`'s job.
"""

from __future__ import annotations

import io
import struct
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from operator import itemgetter
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from replay.errors import LogReadError
from replay.mcap_decode import BoundedPool, ChannelDecoder, Topic

MAGIC = b"\x89MCAP0\r\n"
_OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 2, 3, 4, 5, 6
_OP_MESSAGE_INDEX, _OP_METADATA, _OP_DATA_END = 7, 0x0C, 0x0F
_REC_HEAD = struct.Struct("<BQ")
# Message record body: channel_id u16, sequence u32, log_time u64, publish_time u64, data.
_MSG_HEAD = struct.Struct("<HIQQ")
# Chunk record body: start, end, uncompressed size, uncompressed crc, compression length.
_CHUNK_HEAD = struct.Struct("<QQQII")
_HEADER_BLANK = np.frombuffer(b"\n" + b" " * 30, dtype=np.uint8)
_BLANKS = np.tile(_HEADER_BLANK, 4096)  # enough for any chunk the recorder writes; else tiled
BATCH_CHUNKS = 64

Progress = Callable[[float], None]

__all__ = ["McapContent", "Topic", "read_mcap"]


@dataclass
class McapContent:
    """What :func:`read_mcap` found: topics, metadata records, and warnings about the file."""

    topics: dict[str, Topic]
    metadata: dict[str, dict[str, str]]
    warnings: list[str]
    truncated: bool
    message_counts: dict[str, int]


class _Decompressor:
    """One zstd context for the whole file (making one per chunk costs more than the chunk)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.zstd: Any = None

    def __call__(self, compression: str, data: bytes, size: int) -> bytes:
        if compression == "":
            return data
        if compression == "zstd":
            if self.zstd is None:
                import zstandard

                self.zstd = zstandard.ZstdDecompressor()
            return bytes(self.zstd.decompress(data, max_output_size=size))
        if compression == "lz4":
            import lz4.frame  # type: ignore[import-untyped]

            return bytes(lz4.frame.decompress(data))
        raise LogReadError(self.path, f"unsupported chunk compression {compression!r}")


@dataclass
class _Chunk:
    body: bytes
    ids: list[np.ndarray]
    times: list[np.ndarray]
    offsets: list[np.ndarray]


class _Reader:
    """The walk's state: channels by id, their decoders, metadata, warnings, counts."""

    def __init__(
        self,
        path: Path,
        topics: set[str] | None,
        skip: set[str],
        text_topics: set[str] | None,
        pool: BoundedPool,
    ) -> None:
        self.path = path
        self.topics = topics
        self.skip = skip
        self.text_topics = text_topics
        self.pool = pool
        self.decompress = _Decompressor(path)
        self.schemas: dict[int, str] = {}
        self.decoders: dict[int, ChannelDecoder | None] = {}
        self.topic_of: dict[int, str] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.warnings: list[str] = []
        self.counts: dict[str, int] = {}
        self.batch: list[tuple[list[bytes], np.ndarray, np.ndarray]] = []

    # ---------------------------------------------------------------- records

    def record(self, op: int, body: bytes) -> None:
        from mcap.data_stream import ReadDataStream
        from mcap.records import Channel, Metadata, Schema

        if op == _OP_SCHEMA:
            s = Schema.read(ReadDataStream(io.BytesIO(body)))
            self.schemas[s.id] = s.name
        elif op == _OP_CHANNEL:
            c = Channel.read(ReadDataStream(io.BytesIO(body)))
            self.channel(c.id, c.topic, c.schema_id, c.message_encoding)
        elif op == _OP_METADATA:
            m = Metadata.read(ReadDataStream(io.BytesIO(body)))
            self.metadata[m.name] = dict(m.metadata)

    def channel(self, cid: int, topic: str, schema_id: int, encoding: str) -> None:
        if cid in self.decoders:
            return
        wanted = (
            (self.topics is None or topic in self.topics)
            and topic not in self.skip
            and encoding == "json"
        )
        keep_text = self.text_topics is None or topic in self.text_topics
        schema = self.schemas.get(schema_id, "")
        self.decoders[cid] = ChannelDecoder(topic, schema, keep_text, self.pool) if wanted else None
        self.topic_of[cid] = topic
        self.counts.setdefault(topic, 0)

    def messages(self, cid: int, times: np.ndarray, data: list[bytes]) -> None:
        decoder = self.decoders.get(cid)
        topic = self.topic_of.get(cid)
        if topic is None:
            self.warnings.append(f"{len(data)} messages on undefined channel {cid}: skipped")
            return
        self.counts[topic] += len(data)
        if decoder is not None:
            decoder.add(times, data)

    # ---------------------------------------------------------------- chunks

    def chunk_buffer(self, body: bytes) -> bytes:
        _, _, size, _, clen = _CHUNK_HEAD.unpack_from(body, 0)
        pos = _CHUNK_HEAD.size
        compression = body[pos : pos + clen].decode()
        pos += clen
        (dlen,) = struct.unpack_from("<Q", body, pos)
        pos += 8
        return self.decompress(compression, body[pos : pos + dlen], size)

    def chunk(self, c: _Chunk, indexed: bool) -> None:
        buf = self.chunk_buffer(c.body)
        if indexed and c.ids:
            ids, times, offs = (np.concatenate(x) for x in (c.ids, c.times, c.offsets))
            order = np.argsort(offs, kind="stable")
            parts = _split_messages(buf, offs[order])
            if parts is not None:
                self.batch.append((parts, ids[order], times[order]))
                if len(self.batch) >= BATCH_CHUNKS:
                    self.flush()
                return
        # Records other than messages in the chunk (channel definitions), or no usable index.
        self.flush()
        self.walk_chunk(buf)

    def walk_chunk(self, buf: bytes) -> None:
        per: dict[int, tuple[list[int], list[bytes]]] = {}
        order: list[int] = []
        for op, start, end in _walk_records(buf):
            if op == _OP_MESSAGE:
                cid, _, log_time, _ = _MSG_HEAD.unpack_from(buf, start)
                if cid not in per:
                    per[cid] = ([], [])
                    order.append(cid)
                per[cid][0].append(log_time)
                per[cid][1].append(buf[start + _MSG_HEAD.size : end])
            elif op in (_OP_SCHEMA, _OP_CHANNEL):
                self.record(op, buf[start:end])
        for cid in order:
            times, data = per[cid]
            self.messages(cid, np.array(times, dtype=np.uint64), data)

    def flush(self) -> None:
        """Hand the batched chunks' messages to their channels' decoders."""
        if not self.batch:
            return
        parts: list[bytes] = []
        for p, _, _ in self.batch:
            parts.extend(p)
        ids = np.concatenate([b[1] for b in self.batch])
        times = np.concatenate([b[2] for b in self.batch])
        self.batch = []
        for cid in np.unique(ids).tolist():
            sel = np.nonzero(ids == cid)[0]
            picked = itemgetter(*sel.tolist())(parts)
            self.messages(cid, times[sel], [picked] if sel.size == 1 else list(picked))

    def result(self, truncated: bool) -> McapContent:
        self.flush()
        topics = {d.topic_name: d.topic() for d in self.decoders.values() if d is not None}
        return McapContent(topics, self.metadata, self.warnings, truncated, dict(self.counts))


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


def _split_messages(buf: bytes, offs: np.ndarray) -> list[bytes] | None:
    """The data of every message record in ``buf`` (records at ``offs``, sorted), or None when
    ``buf`` holds other records too."""
    u8 = np.frombuffer(buf, dtype=np.uint8)
    if offs.size == 0 or offs[-1] + 31 > u8.size:
        return None
    lengths = u8[offs[:, None] + 1 + np.arange(8)].copy().view("<u8").ravel().astype(np.int64)
    ends = offs + 9 + lengths
    if offs[0] != 0 or ends[-1] != len(buf) or not np.array_equal(offs[1:], ends[:-1]):
        return None
    if not (u8[offs] == _OP_MESSAGE).all():
        return None
    work = u8.copy()
    n = offs.size * 31
    blanks = _BLANKS[:n] if n <= _BLANKS.size else np.tile(_HEADER_BLANK, offs.size)
    work[(offs[:, None] + np.arange(31)).ravel()] = blanks
    return work.tobytes().split(b"\n")[1:]


def _walk_file(f: BinaryIO, r: _Reader, size: int, progress: Progress | None) -> bool:
    """Every top-level record in order; True when the file ends before its footer."""
    f.seek(len(MAGIC))
    pos = last_complete = len(MAGIC)
    current: _Chunk | None = None
    truncated = True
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
        if op == _OP_MESSAGE_INDEX and current is not None:
            (cid,) = struct.unpack_from("<H", body, 0)
            entries = np.frombuffer(body, dtype="<u8", count=(length - 6) // 8, offset=6)
            entries = entries.reshape(-1, 2)
            current.ids.append(np.full(entries.shape[0], cid, dtype=np.int64))
            current.times.append(entries[:, 0])
            current.offsets.append(entries[:, 1].astype(np.int64))
            continue
        if current is not None:
            # Its index block is complete: a record other than a message index follows.
            r.chunk(current, indexed=True)
            current = None
        if op == _OP_CHUNK:
            current = _Chunk(body, [], [], [])
        elif op == _OP_MESSAGE:
            r.flush()
            r.walk_chunk(head + body)
        elif op in (_OP_DATA_END, _OP_FOOTER):
            truncated = False
            break
        else:
            r.flush()
            r.record(op, body)
        if progress is not None and r.batch == []:
            progress(pos / size)
    if current is not None:
        # The file ended in or right after this chunk's indexes: trust only its records.
        r.chunk(current, indexed=False)
    if truncated:
        r.warnings.append(
            f"{r.path}: truncated MCAP (no footer); read up to byte {last_complete} of {size}, "
            f"the last {size - last_complete} bytes are an incomplete record and were skipped"
        )
    return truncated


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
    try:
        f = p.open("rb")
    except OSError as exc:
        raise LogReadError(p, f"cannot open: {exc.strerror}") from None
    with f, ThreadPoolExecutor(max_workers=1, thread_name_prefix="replay-json") as pool:
        size = p.stat().st_size
        if f.read(len(MAGIC)) != MAGIC:
            raise LogReadError(p, "not an MCAP file (bad magic bytes)")
        r = _Reader(
            p,
            set(topics) if topics is not None else None,
            set(skip_topics),
            set(text_topics) if text_topics is not None else None,
            BoundedPool(pool),
        )
        truncated = _walk_file(f, r, size, progress)
        return r.result(truncated)
