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

import ctypes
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

    def __call__(self, compression: str, data: bytes | memoryview, size: int) -> Any:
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

    def many(self, chunks: list[tuple[str, memoryview, int]]) -> list[Any]:
        """Decompress several chunks; zstd ones in one C call on up to two threads."""
        if len(chunks) > 1 and all(c == "zstd" for c, _, _ in chunks):
            if self.zstd is None:
                import zstandard

                self.zstd = zstandard.ZstdDecompressor()
            sizes = struct.pack(f"={len(chunks)}Q", *(n for _, _, n in chunks))
            out = self.zstd.multi_decompress_to_buffer(
                [d for _, d, _ in chunks], decompressed_sizes=sizes, threads=2
            )
            return [out[i] for i in range(len(out))]
        return [self(c, d, n) for c, d, n in chunks]


@dataclass
class _Chunk:
    """A Chunk record's body and the (log_time, offset) entries of its message indexes."""

    body: memoryview
    channels: list[int]
    entries: list[np.ndarray]  # (n, 2) uint64 per channel


class _Reader:
    """The walk's state: channels by id, their decoders, metadata, warnings, counts."""

    def __init__(
        self,
        path: Path,
        topics: set[str] | None,
        skip: set[str],
        text_topics: set[str] | None,
        pool: BoundedPool,
        expected: dict[int, int],
    ) -> None:
        self.path = path
        self.expected = expected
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
        self.pending: list[_Chunk] = []
        self.batches = 0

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
        self.decoders[cid] = (
            ChannelDecoder(topic, schema, keep_text, self.pool, self.expected.get(cid, 0))
            if wanted
            else None
        )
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

    def chunk(self, c: _Chunk, indexed: bool) -> None:
        """Queue a chunk whose message indexes are complete; walk any other at once."""
        if indexed and c.entries:
            self.pending.append(c)
            if len(self.pending) >= BATCH_CHUNKS:
                self.flush()
            return
        self.flush()
        (buf,) = self.decompress.many([_chunk_data(c.body)])
        self.walk_chunk(bytes(buf))

    def flush(self) -> None:
        """Cut the queued chunks' messages apart (as one buffer) and hand them to decoders."""
        chunks, self.pending = self.pending, []
        if not chunks:
            return
        self.batches += 1
        if self.batches % TRIM_EVERY_BATCHES == 0:
            _trim_heap()
        bufs = self.decompress.many([_chunk_data(c.body) for c in chunks])
        sizes = np.array([len(memoryview(b)) for b in bufs], dtype=np.int64)
        bases = np.concatenate(([0], np.cumsum(sizes)[:-1]))
        counts = [e.shape[0] for c in chunks for e in c.entries]
        ids = np.repeat(np.array([cid for c in chunks for cid in c.channels]), counts)
        entries = np.concatenate([e for c in chunks for e in c.entries])
        chunk_of = np.repeat(
            np.arange(len(chunks)), [sum(e.shape[0] for e in c.entries) for c in chunks]
        )
        offs = entries[:, 1].astype(np.int64) + bases[chunk_of]
        order = np.argsort(offs, kind="stable")
        parts = _split_messages(b"".join(bufs), offs[order])
        if parts is not None:
            self.assign(parts, ids[order], entries[order, 0])
            return
        # Some chunk holds other records too (channel definitions): one at a time, in order.
        for c, buf in zip(chunks, bufs, strict=True):
            ids_c = np.repeat(np.array(c.channels), [e.shape[0] for e in c.entries])
            ent = np.concatenate(c.entries)
            order_c = np.argsort(ent[:, 1], kind="stable")
            data = bytes(buf)
            parts_c = _split_messages(data, ent[order_c, 1].astype(np.int64))
            if parts_c is None:
                self.walk_chunk(data)
            else:
                self.assign(parts_c, ids_c[order_c], ent[order_c, 0])

    def assign(self, parts: list[bytes], ids: np.ndarray, times: np.ndarray) -> None:
        for cid in np.unique(ids).tolist():
            sel = np.nonzero(ids == cid)[0]
            picked = itemgetter(*sel.tolist())(parts)
            self.messages(cid, times[sel], [picked] if sel.size == 1 else list(picked))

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

    def result(self, truncated: bool) -> McapContent:
        self.flush()
        topics = {d.topic_name: d.topic() for d in self.decoders.values() if d is not None}
        return McapContent(topics, self.metadata, self.warnings, truncated, dict(self.counts))


def _chunk_data(body: memoryview) -> tuple[str, memoryview, int]:
    """Compression, compressed records and uncompressed size of a Chunk record's body."""
    _, _, size, _, clen = _CHUNK_HEAD.unpack_from(body, 0)
    pos = _CHUNK_HEAD.size
    compression = bytes(body[pos : pos + clen]).decode()
    pos += clen
    (dlen,) = struct.unpack_from("<Q", body, pos)
    pos += 8
    return compression, body[pos : pos + dlen], size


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


BLOCK_BYTES = 8 << 20
#: Freed heap pages go back to the system every this many batches (see :func:`_trim_heap`).
TRIM_EVERY_BATCHES = 16


def _find_malloc_trim() -> Callable[[int], int] | None:
    try:
        trim: Callable[[int], int] = ctypes.CDLL(None).malloc_trim
    except (OSError, AttributeError):  # not glibc
        return None
    return trim


_MALLOC_TRIM = _find_malloc_trim()


def _trim_heap() -> None:
    """Hand the heap's free pages back to the system (glibc's ``malloc_trim``; nothing
    elsewhere). The reader's batches are a few MB each, and once glibc has freed a block that
    large it serves all blocks up to that size from the heap (its mmap threshold only rises);
    the heap then keeps tens of MB of freed pages resident between still-live small objects
    (36 MB at the end of a one-hour log, measured). A trim costs about a millisecond.
    """
    if _MALLOC_TRIM is not None:
        _MALLOC_TRIM(0)


def _records(f: BinaryIO, size: int) -> Iterable[tuple[int, memoryview, int]]:
    """``(opcode, body, end position)`` of each complete top-level record after the magic,
    reading the file in large blocks; stops at the first incomplete record."""
    f.seek(len(MAGIC))
    buf, pos, base = b"", 0, len(MAGIC)  # base: file position of buf[0]
    while True:
        if len(buf) - pos < 9:
            buf, base, pos = buf[pos:] + f.read(BLOCK_BYTES), base + pos, 0
            if len(buf) < 9:
                return
        op, length = _REC_HEAD.unpack_from(buf, pos)
        end = pos + 9 + length
        if end > len(buf):
            if base + end > size:
                return
            buf, base, pos = buf[pos:] + f.read(max(BLOCK_BYTES, end - len(buf))), base + pos, 0
            end = 9 + length
            if end > len(buf):
                return
        yield op, memoryview(buf)[pos + 9 : end], base + end
        pos = end


def _walk_file(f: BinaryIO, r: _Reader, size: int, progress: Progress | None) -> bool:
    """Every top-level record in order; True when the file ends before its footer."""
    last_complete = len(MAGIC)
    current: _Chunk | None = None
    truncated = True
    for op, body, end in _records(f, size):
        last_complete = end
        if op == _OP_MESSAGE_INDEX and current is not None:
            (cid,) = struct.unpack_from("<H", body, 0)
            count = (len(body) - 6) // 16
            current.channels.append(cid)
            current.entries.append(
                np.frombuffer(body, dtype="<u8", count=2 * count, offset=6).reshape(-1, 2)
            )
            continue
        if current is not None:
            # Its index block is complete: a record other than a message index follows.
            r.chunk(current, indexed=True)
            current = None
        if op == _OP_CHUNK:
            current = _Chunk(body, [], [])
            if progress is not None and not r.pending:
                progress(end / size)
        elif op == _OP_MESSAGE:
            r.flush()
            r.walk_chunk(_REC_HEAD.pack(op, len(body)) + bytes(body))
        elif op in (_OP_DATA_END, _OP_FOOTER):
            truncated = False
            break
        else:
            r.flush()
            r.record(op, bytes(body))
    if current is not None:
        # The file ended in or right after this chunk's indexes: trust only its records.
        r.chunk(current, indexed=False)
    if truncated:
        r.warnings.append(
            f"{r.path}: truncated MCAP (no footer); read up to byte {last_complete} of {size}, "
            f"the last {size - last_complete} bytes are an incomplete record and were skipped"
        )
    return truncated


_OP_STATISTICS, _OP_SUMMARY_OFFSET = 0x0B, 0x0E
# Footer record at the end: opcode, length, summary_start, summary_offset_start, crc; magic.
_FOOTER = struct.Struct("<BQQQI")


def _expected_counts(f: BinaryIO, size: int) -> dict[int, int]:
    """Messages per channel id from the file's Statistics record (found through the footer and
    the summary offsets), to size the columns once; empty when the file has none (a cut
    file). Only a hint: the walk counts for itself."""
    from mcap.data_stream import ReadDataStream
    from mcap.exceptions import McapError
    from mcap.records import Statistics

    try:
        end = size - len(MAGIC) - _FOOTER.size
        if end <= len(MAGIC):
            return {}
        f.seek(end)
        op, _, _, offsets_start, _ = _FOOTER.unpack(f.read(_FOOTER.size))
        if op != _OP_FOOTER or not len(MAGIC) < offsets_start < end:
            return {}
        f.seek(offsets_start)
        offsets = f.read(end - offsets_start)
        for rop, start, _ in _walk_records(offsets):
            if rop == _OP_SUMMARY_OFFSET and offsets[start] == _OP_STATISTICS:
                group_start, group_length = struct.unpack_from("<QQ", offsets, start + 1)
                f.seek(group_start)
                record = f.read(group_length)
                if len(record) < 9 or record[0] != _OP_STATISTICS:
                    return {}
                stats = Statistics.read(ReadDataStream(io.BytesIO(record[9:])))
                return {int(k): int(v) for k, v in stats.channel_message_counts.items()}
        return {}
    except (McapError, OSError, ValueError, struct.error, EOFError, IndexError):
        return {}
    finally:
        f.seek(len(MAGIC))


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
            _expected_counts(f, size),
        )
        truncated = _walk_file(f, r, size, progress)
        content = r.result(truncated)
    _trim_heap()
    return content
