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
import json
import struct
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from operator import itemgetter
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from replay import mcap_scan
from replay.errors import LogReadError
from replay.mcap_decode import BoundedPool, ChannelDecoder, Message, Topic
from replay.mcap_protobuf import (
    PROTOBUF,
    MessageType,
    ProtobufChannelDecoder,
    ProtobufSchemaError,
)

MAGIC = b"\x89MCAP0\r\n"
_OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 2, 3, 4, 5, 6
_OP_MESSAGE_INDEX, _OP_METADATA, _OP_DATA_END = 7, 0x0C, 0x0F
_REC_HEAD = struct.Struct("<BQ")
# Message record body: channel_id u16, sequence u32, log_time u64, publish_time u64, data.
_MSG_HEAD = struct.Struct("<HIQQ")
_HEADER_BLANK = np.frombuffer(b"\n" + b" " * 30, dtype=np.uint8)
_BLANKS = np.tile(_HEADER_BLANK, 4096)  # enough for any chunk the recorder writes; else tiled
BATCH_CHUNKS = 64

Progress = Callable[[float], None]

#: Which numeric fields of a topic to decode, from its name and its JSON Schema's
#: ``properties`` (None when the file has none): a set, or None for every field.
FieldSelector = Callable[[str, dict[str, Any] | None], frozenset[str] | None]

__all__ = ["FieldSelector", "McapContent", "Topic", "read_mcap"]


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

    def __init__(self) -> None:
        self.one = mcap_scan.Decompressor()

    def many(self, chunks: list[_Chunk]) -> list[bytes | str]:
        """Each chunk's checked records, or why it cannot be trusted (CRC, decompression);
        zstd chunks in one C call on up to two threads when none is corrupt."""
        if len(chunks) > 1 and all(c.head.compression == "zstd" for c in chunks):
            if self.one.zstd is None:
                import zstandard

                self.one.zstd = zstandard.ZstdDecompressor()
            sizes = struct.pack(f"={len(chunks)}Q", *(c.head.uncompressed_size for c in chunks))
            try:
                out = self.one.zstd.multi_decompress_to_buffer(
                    [c.data for c in chunks], decompressed_sizes=sizes, threads=2
                )
            except Exception:  # zstandard.ZstdError: one of them is corrupt; find which
                pass
            else:
                return [_checked(c, out[i]) for i, c in enumerate(chunks)]
        results: list[bytes | str] = []
        for c in chunks:
            try:
                results.append(
                    _checked(c, self.one(c.head.compression, c.data, c.head.uncompressed_size))
                )
            except mcap_scan.ChunkError as exc:
                results.append(str(exc))
        return results


def _checked(c: _Chunk, records: Any) -> Any:
    """``records`` if they are what the chunk's header promised, else why not."""
    try:
        mcap_scan.check_records(c.head, records)
    except mcap_scan.ChunkError as exc:
        return str(exc)
    return records


@dataclass
class _Chunk:
    """A Chunk record's body and the (log_time, offset) entries of its message indexes."""

    body: memoryview
    channels: list[int]
    entries: list[np.ndarray]  # (n, 2) uint64 per channel
    offset: int  # of the Chunk record in the file
    head: mcap_scan.ChunkHead

    @property
    def data(self) -> memoryview:
        """The compressed records."""
        return self.body[self.head.records_at : self.head.records_at + self.head.records_length]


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
        select: FieldSelector | None = None,
    ) -> None:
        self.path = path
        self.select = select
        self.properties: dict[int, dict[str, Any] | None] = {}
        self.expected = expected
        self.topics = topics
        self.skip = skip
        self.text_topics = text_topics
        self.pool = pool
        self.decompress = _Decompressor()
        self.schemas: dict[int, str] = {}
        #: Protobuf schemas by id: their data, and the message type once a channel uses it.
        self.protobuf_data: dict[int, bytes] = {}
        self.message_types: dict[int, MessageType | None] = {}
        self.decoders: dict[int, ChannelDecoder | ProtobufChannelDecoder | None] = {}
        self.topic_of: dict[int, str] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.warnings: list[str] = []
        self.counts: dict[str, int] = {}
        self.pending: list[_Chunk] = []
        self.batches = 0
        self.corrupt: list[tuple[_Chunk, str]] = []

    # ---------------------------------------------------------------- records

    def record(self, op: int, body: bytes) -> None:
        from mcap.data_stream import ReadDataStream
        from mcap.records import Channel, Metadata, Schema

        if op == _OP_SCHEMA:
            s = Schema.read(ReadDataStream(io.BytesIO(body)))
            self.schemas[s.id] = s.name
            if s.encoding == PROTOBUF:
                self.protobuf_data[s.id] = bytes(s.data)
            if self.select is not None:
                self.properties[s.id] = _properties(s.encoding, s.data)
        elif op == _OP_CHANNEL:
            c = Channel.read(ReadDataStream(io.BytesIO(body)))
            self.channel(c.id, c.topic, c.schema_id, c.message_encoding)
        elif op == _OP_METADATA:
            m = Metadata.read(ReadDataStream(io.BytesIO(body)))
            self.metadata[m.name] = dict(m.metadata)

    def message_type(self, schema_id: int) -> MessageType | None:
        """The protobuf message type of a schema (None, with a warning, when unusable)."""
        if schema_id not in self.message_types:
            kind: MessageType | None = None
            try:
                kind = MessageType(self.schemas[schema_id], self.protobuf_data[schema_id])
            except ProtobufSchemaError as exc:
                self.warnings.append(f"{self.path}: {exc}: its channels are not decoded")
            self.message_types[schema_id] = kind
            if kind is not None and self.select is not None:
                self.properties[schema_id] = kind.properties
        return self.message_types[schema_id]

    def channel(self, cid: int, topic: str, schema_id: int, encoding: str) -> None:
        if cid in self.decoders:
            return
        self.topic_of[cid] = topic
        self.counts.setdefault(topic, 0)
        wanted = (self.topics is None or topic in self.topics) and topic not in self.skip
        keep_text = self.text_topics is None or topic in self.text_topics
        schema = self.schemas.get(schema_id, "")
        kind = None
        if wanted and encoding == PROTOBUF and schema_id in self.protobuf_data:
            kind = self.message_type(schema_id)
        elif not wanted or encoding != "json":
            self.decoders[cid] = None
            return
        fields = None if self.select is None else self.select(topic, self.properties.get(schema_id))
        expected = self.expected.get(cid, 0)
        if kind is not None:
            self.decoders[cid] = ProtobufChannelDecoder(
                topic, kind, schema, keep_text, expected, fields=fields
            )
        elif encoding == "json":
            self.decoders[cid] = ChannelDecoder(
                topic, schema, keep_text, self.pool, expected, fields=fields
            )
        else:
            self.decoders[cid] = None

    def messages(self, cid: int, times: np.ndarray, data: list[Message]) -> None:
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
        (buf,) = self.decompress.many([c])
        if isinstance(buf, str):
            self.bad_chunk(c, buf)
            return
        self.walk_chunk(bytes(buf))

    def bad_chunk(self, c: _Chunk, problem: str) -> None:
        """Note a corrupt chunk (its warning is written at the end, when every channel that
        its indexes name is known)."""
        self.corrupt.append((c, problem))

    def warn_bad_chunk(self, c: _Chunk, problem: str) -> None:
        """Warn about a corrupt chunk: where, why, and the messages its indexes say it held."""
        held: dict[str, int] = {}
        for cid, e in zip(c.channels, c.entries, strict=True):
            name = self.topic_of.get(cid, f"channel {cid}")
            held[name] = held.get(name, 0) + int(e.shape[0])
        what = ", ".join(f"{t} {n}" for t, n in sorted(held.items())) or "an unknown number"
        self.warnings.append(
            f"{self.path}: corrupt chunk at byte {c.offset} ({problem}): skipped its "
            f"{sum(held.values())} messages ({what})"
        )

    def flush(self) -> None:
        """Cut the queued chunks' messages apart (as one buffer) and hand them to decoders."""
        chunks, self.pending = self.pending, []
        if not chunks:
            return
        self.batches += 1
        if self.batches % TRIM_EVERY_BATCHES == 0:
            _trim_heap()
        results = self.decompress.many(chunks)
        good: list[_Chunk] = []
        bufs: list[Any] = []
        for c, res in zip(chunks, results, strict=True):
            if isinstance(res, str):
                self.bad_chunk(c, res)
            else:
                good.append(c)
                bufs.append(res)
        chunks = good
        if not chunks:
            return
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
        # One writable buffer: the message headers are blanked in it in place (no copy).
        if self.cut(bytearray().join(bufs), offs[order], ids[order], entries[order, 0]):
            return
        # Some chunk holds other records too (channel definitions): one at a time, in order.
        for c, buf in zip(chunks, bufs, strict=True):
            ids_c = np.repeat(np.array(c.channels), [e.shape[0] for e in c.entries])
            ent = np.concatenate(c.entries)
            order_c = np.argsort(ent[:, 1], kind="stable")
            if not self.cut(
                bytearray(buf), ent[order_c, 1].astype(np.int64), ids_c[order_c], ent[order_c, 0]
            ):
                self.walk_chunk(bytes(buf))

    def cut(self, buf: bytearray, offs: np.ndarray, ids: np.ndarray, times: np.ndarray) -> bool:
        """Hand the messages of ``buf`` (records at ``offs``, sorted, with the channel ``ids``
        and log ``times`` their indexes give) to their decoders; False, with nothing handed
        over, when ``buf`` holds other records too or disagrees with its indexes."""
        cids = np.unique(ids).tolist()
        protobuf = [c for c in cids if isinstance(self.decoders.get(c), ProtobufChannelDecoder)]
        if not protobuf:
            parts = _split_messages(buf, offs, ids, times)
            if parts is None:
                return False
            self.assign(parts, ids, times)
            return True
        # Protobuf columns are gathered from the buffer in place, so no message is cut out
        # for them (nor for a channel only counted); a JSON channel's messages are copied out.
        u8 = np.frombuffer(buf, dtype=np.uint8)
        lengths = _record_lengths(u8, offs, ids, times)
        if lengths is None:
            return False
        for cid in cids:
            sel = np.nonzero(ids == cid)[0]
            decoder = self.decoders.get(cid)
            if isinstance(decoder, ProtobufChannelDecoder):
                self.counts[self.topic_of[cid]] += int(sel.size)
                decoder.add_records(times[sel], u8, offs[sel] + 31, lengths[sel] - 22)
            elif decoder is None and cid in self.topic_of:
                self.counts[self.topic_of[cid]] += int(sel.size)
            else:
                starts, ends = (offs[sel] + 31).tolist(), (offs[sel] + 9 + lengths[sel]).tolist()
                self.messages(
                    cid, times[sel], [buf[a:b] for a, b in zip(starts, ends, strict=True)]
                )
        return True

    def assign(self, parts: Sequence[Message], ids: np.ndarray, times: np.ndarray) -> None:
        for cid in np.unique(ids).tolist():
            sel = np.nonzero(ids == cid)[0]
            picked = itemgetter(*sel.tolist())(parts)
            self.messages(cid, times[sel], [picked] if sel.size == 1 else list(picked))

    def walk_chunk(self, buf: bytes) -> None:
        per: dict[int, tuple[list[int], list[Message]]] = {}
        order: list[int] = []
        for op, start, end in mcap_scan.walk_records(buf):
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
        for c, problem in self.corrupt:
            self.warn_bad_chunk(c, problem)
        topics = {d.topic_name: d.topic() for d in self.decoders.values() if d is not None}
        return McapContent(topics, self.metadata, self.warnings, truncated, dict(self.counts))


def _properties(encoding: str, data: bytes) -> dict[str, Any] | None:
    """The ``properties`` of a JSON Schema record (None for another encoding or bad JSON)."""
    if encoding != "jsonschema":
        return None
    try:
        doc = json.loads(data)
    except ValueError:
        return None
    props = doc.get("properties") if isinstance(doc, dict) else None
    return props if isinstance(props, dict) else None


#: A message record's head: opcode, length, channel id, sequence, log and publish time.
_HEAD_DTYPE = np.dtype(
    {
        "names": ["op", "length", "channel", "log_time"],
        "formats": ["u1", "<u8", "<u2", "<u8"],
        "offsets": [0, 1, 9, 15],
        "itemsize": 31,
    }
)


def _record_lengths(
    u8: np.ndarray, offs: np.ndarray, ids: np.ndarray, times: np.ndarray
) -> np.ndarray | None:
    """The record lengths (after opcode and length) of the message records at ``offs`` of
    ``u8``, when they are all of it, back to back, with the channel ``ids`` and log ``times``
    their indexes give; else None (indexes are outside the chunk's CRC)."""
    if offs.size == 0 or offs[0] < 0 or offs[-1] + 31 > u8.size:
        return None
    # The 31-byte heads, one row per record (a window view indexed by row), as records.
    heads = sliding_window_view(u8, 31)[offs].view(_HEAD_DTYPE).ravel()
    lengths = heads["length"].astype(np.int64)
    ends = offs + 9 + lengths
    if offs[0] != 0 or ends[-1] != u8.size or not np.array_equal(offs[1:], ends[:-1]):
        return None
    if not (heads["op"] == _OP_MESSAGE).all() or (lengths < 22).any():
        return None
    if not (np.array_equal(heads["channel"], ids) and np.array_equal(heads["log_time"], times)):
        return None
    return lengths


def _split_messages(
    buf: bytearray, offs: np.ndarray, ids: np.ndarray, times: np.ndarray
) -> Sequence[Message] | None:
    """The data of every message record in ``buf`` (records at ``offs``, sorted, with the
    channel ``ids`` and log ``times`` their indexes give), or None when ``buf`` holds other
    records too or the records disagree with their indexes (indexes are outside the chunk's
    CRC: the records' own headers are then read instead). When it returns the parts
    (bytearrays), ``buf`` has been overwritten (its message headers blanked); when it returns
    None, ``buf`` is untouched."""
    u8 = np.frombuffer(buf, dtype=np.uint8)
    if _record_lengths(u8, offs, ids, times) is None:
        return None
    n = offs.size * 31
    blanks = _BLANKS[:n] if n <= _BLANKS.size else np.tile(_HEADER_BLANK, offs.size)
    u8[(offs[:, None] + np.arange(31)).ravel()] = blanks  # u8 is a writable view of buf
    return buf.split(b"\n")[1:]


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


def _walk_file(f: BinaryIO, r: _Reader, size: int, progress: Progress | None) -> bool:
    """Every top-level record in order, past damage; True when the file ends before its
    footer. Damaged byte ranges, corrupt chunks and a bad data CRC end up in warnings."""
    scanner = mcap_scan.RecordScanner(f, size)
    current: _Chunk | None = None
    truncated = True
    for op, body, offset in scanner:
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
            head = scanner.last_chunk
            assert head is not None  # the scanner yields only chunks whose header holds
            current = _Chunk(body, [], [], offset, head)
            if progress is not None and not r.pending:
                progress((offset + 9 + len(body)) / size)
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
    r.flush()
    for dmg in scanner.damage:
        r.warnings.append(f"{r.path}: {dmg.describe()}; reading resumed after it")
    if scanner.data_crc_problem is not None and not r.corrupt:
        r.warnings.append(
            f"{r.path}: {scanner.data_crc_problem}: the chunks are intact, so a message index "
            "or a record between chunks changed (messages were read from the chunks' own records)"
        )
    if truncated:
        last = scanner.cut_at if scanner.cut_at is not None else size
        r.warnings.append(
            f"{r.path}: truncated MCAP (no footer); read up to byte {last} of {size}, "
            f"the last {size - last} bytes are an incomplete record and were skipped"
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
        for rop, start, _ in mcap_scan.walk_records(offsets):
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


def _summary_definitions(f: BinaryIO, size: int, r: _Reader) -> None:
    """Register the Schema and Channel records of the file's summary section (found through
    the footer) before the walk, so that a channel whose definition sat in a corrupt chunk is
    still known; nothing for a cut file or a damaged summary."""
    from mcap.exceptions import McapError

    try:
        end = size - len(MAGIC) - _FOOTER.size
        if end <= len(MAGIC):
            return
        f.seek(end)
        op, _, summary_start, offsets_start, _ = _FOOTER.unpack(f.read(_FOOTER.size))
        stop = offsets_start if offsets_start else end
        if op != _OP_FOOTER or not len(MAGIC) < summary_start <= stop <= end:
            return
        f.seek(summary_start)
        summary = f.read(stop - summary_start)
        for rop, start, body_end in mcap_scan.walk_records(summary):
            if rop in (_OP_SCHEMA, _OP_CHANNEL):
                r.record(rop, summary[start:body_end])
    except (McapError, OSError, ValueError, struct.error, EOFError, IndexError, UnicodeError):
        return
    finally:
        f.seek(len(MAGIC))


def read_mcap(
    path: Path | str,
    topics: Iterable[str] | None = None,
    *,
    skip_topics: Iterable[str] = (),
    text_topics: Iterable[str] | None = None,
    fields: FieldSelector | None = None,
    progress: Progress | None = None,
) -> McapContent:
    """Decode the JSON channels of an MCAP file (only ``topics`` if given, never
    ``skip_topics``, whose messages are only counted) into columns.

    ``text_topics`` limits which topics keep their non-numeric fields (e.g. event texts);
    None keeps them for all. ``fields`` chooses, per topic, the only numeric fields decoded
    (the parser skips the others; such a topic's ``complete`` is False). A truncated file is
    read up to its last complete record and says so in ``warnings``; a file that is not MCAP
    at all raises :class:`LogReadError`.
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
            fields,
        )
        _summary_definitions(f, size, r)
        truncated = _walk_file(f, r, size, progress)
        content = r.result(truncated)
    _trim_heap()
    return content
