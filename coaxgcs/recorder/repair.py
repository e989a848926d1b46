"""Reading what an MCAP file holds, even truncated, and rewriting a truncated file as a valid one.

A file cut by ``kill -9`` or a pulled cable has no summary or footer and ends inside a record;
the indexed reader (``make_reader``) refuses it. :class:`mcap.stream_reader.StreamReader` reads
records in order, so every record before the cut is recovered and the partial one is dropped.
"""

from __future__ import annotations

import io
import json
import os
import struct
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from coaxgcs.errors import LogError
from replay import mcap_scan


@dataclass
class TopicSummary:
    """What one topic holds."""

    topic: str
    schema_name: str
    count: int = 0
    first_log_time_ns: int | None = None
    last_log_time_ns: int | None = None

    @property
    def rate_hz(self) -> float:
        """Mean message rate between the first and the last message (0 for fewer than 2)."""
        if self.count < 2 or self.first_log_time_ns is None or self.last_log_time_ns is None:
            return 0.0
        span = (self.last_log_time_ns - self.first_log_time_ns) / 1e9
        return (self.count - 1) / span if span > 0 else 0.0


@dataclass
class LogSummary:
    """What a log holds: topics, metadata, time span, and whether it ended cleanly."""

    path: Path
    topics: dict[str, TopicSummary] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int | None = None
    complete: bool = False  # the footer was read: the file was closed properly
    problem: str | None = None  # why reading stopped early, when it did
    records: int = 0  # readable records (0: nothing after the magic, nothing to repair)
    bad_chunks: list[BadChunk] = field(default_factory=list)
    damage: list[mcap_scan.Damage] = field(default_factory=list)
    crc_problem: str | None = None  # the data section's CRC disagrees

    @property
    def intact(self) -> bool:
        """Complete, and nothing corrupt found in it."""
        return self.complete and not self.bad_chunks and not self.damage and not self.crc_problem

    @property
    def duration_s(self) -> float:
        """Seconds between the first and the last message."""
        if self.start_ns is None or self.end_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) / 1e9

    @property
    def message_count(self) -> int:
        """Messages over every topic."""
        return sum(t.count for t in self.topics.values())


@dataclass(frozen=True)
class BadChunk:
    """A chunk whose records cannot be trusted (bad CRC, corrupt compression, bad header)."""

    offset: int  # of the Chunk record in the file
    problem: str
    counts: dict[str, int]  # messages per topic its message indexes list (lost with it)

    @property
    def messages(self) -> int:
        """Messages the chunk held (by its indexes; 0 when they are unreadable too)."""
        return sum(self.counts.values())

    def describe(self) -> str:
        """One line: where, why, and what it held."""
        held = ", ".join(f"{t} {n}" for t, n in sorted(self.counts.items())) or "unknown"
        return f"corrupt chunk at byte {self.offset}: {self.problem}; it held {held}"


_RECORD_TYPES: dict[int, str] = {
    mcap_scan.OP_HEADER: "Header",
    mcap_scan.OP_FOOTER: "Footer",
    mcap_scan.OP_SCHEMA: "Schema",
    mcap_scan.OP_CHANNEL: "Channel",
    mcap_scan.OP_MESSAGE: "Message",
    mcap_scan.OP_METADATA: "Metadata",
    mcap_scan.OP_MESSAGE_INDEX: "MessageIndex",
}


#: What mcap's record decoders raise on a corrupt body (a flipped bit in a length or a string).
_DECODE_ERRORS = (struct.error, UnicodeDecodeError, ValueError, EOFError)


def _parse_or_damage(
    op: int, body: bytes | memoryview, offset: int, damage: list[mcap_scan.Damage]
) -> Any | None:
    """:func:`_parse`, but a record that does not decode is noted in ``damage`` (its bytes
    ``[offset, offset + 9 + len(body))``) and skipped (None)."""
    from mcap.exceptions import McapError  # EndOfFile: a length running past the body

    try:
        return _parse(op, body)
    except (*_DECODE_ERRORS, McapError) as exc:
        name = _RECORD_TYPES.get(op, f"0x{op:02x}")
        problem = f"{name} record does not decode ({type(exc).__name__}: {exc})"
        damage.append(mcap_scan.Damage(offset, offset + 9 + len(body), problem))
        return None


def _parse(op: int, body: bytes | memoryview) -> Any | None:
    """The mcap record object of a record this module uses (None for the others)."""
    from mcap import records
    from mcap.data_stream import ReadDataStream

    name = _RECORD_TYPES.get(op)
    if name is None:
        return None
    stream = ReadDataStream(io.BytesIO(bytes(body)))
    cls = getattr(records, name)
    if op == mcap_scan.OP_MESSAGE:
        return cls.read(stream, len(body))
    return cls.read(stream)


def _summary_definitions(f: BinaryIO, size: int) -> list[Any]:
    """The Schema and Channel records of the summary section (found through the footer), so
    that channels defined inside a corrupt chunk are still known; empty for a cut file."""
    tail = 8 + 9 + 20
    if size < 2 * len(mcap_scan.MAGIC) + tail:
        return []
    f.seek(size - tail)
    raw = f.read(tail)
    op, length, summary_start, _, _ = struct.unpack_from("<BQQQI", raw, 0)
    if op != mcap_scan.OP_FOOTER or length != 20 or raw[-8:] != mcap_scan.MAGIC:
        return []
    if not len(mcap_scan.MAGIC) < summary_start < size - tail:
        return []
    out: list[Any] = []
    scanner = mcap_scan.RecordScanner(f, size - tail, start=summary_start)
    try:
        for rop, body, _ in scanner:
            if rop in (mcap_scan.OP_SCHEMA, mcap_scan.OP_CHANNEL):
                out.append(_parse(rop, body))
    except Exception:  # a damaged summary: the data section still defines its channels
        return []
    return out


def iter_records(path: Path | str, status: dict[str, Any] | None = None) -> Iterator[Any]:
    """Every readable MCAP record of ``path`` in file order (a chunk's records in its place),
    past corrupt chunks and damaged bytes, stopping quietly at a truncation.

    The summary's Schema and Channel records come first when the file has a summary.
    ``status`` (if given) receives ``complete`` (footer reached), ``problem`` (why the end was
    not clean, if it was not), ``bad_chunks`` (:class:`BadChunk` list), ``damage``
    (:class:`replay.mcap_scan.Damage` list) and ``crc_problem`` (the data section's CRC).
    Raises :class:`LogError` when the file cannot be opened or is not MCAP.
    """
    p = Path(path)
    state = status if status is not None else {}
    bad: list[BadChunk] = []
    state.update(complete=False, problem=None, bad_chunks=bad, damage=[], crc_problem=None)
    try:
        fh = p.open("rb")
    except OSError as exc:
        raise LogError(f"{p}: cannot open: {exc.strerror}") from None
    with fh:
        size = p.stat().st_size
        if fh.read(8) != mcap_scan.MAGIC:
            raise LogError(f"{p}: not an MCAP file (bad magic)")
        topics: dict[int, str] = {}
        for rec in _summary_definitions(fh, size):
            if hasattr(rec, "topic"):
                topics[rec.id] = rec.topic
            yield rec
        scanner = mcap_scan.RecordScanner(fh, size)
        decompress = mcap_scan.Decompressor()
        undecodable: list[mcap_scan.Damage] = []
        last_bad: BadChunk | None = None
        for op, body, offset in scanner:
            if op == mcap_scan.OP_MESSAGE_INDEX:
                if last_bad is not None:
                    (cid,) = struct.unpack_from("<H", body, 0)
                    n = (len(body) - 6) // 16
                    name = topics.get(cid, f"channel {cid}")
                    last_bad.counts[name] = last_bad.counts.get(name, 0) + n
                continue
            last_bad = None
            if op != mcap_scan.OP_CHUNK:
                rec = _parse_or_damage(op, body, offset, undecodable)
                if rec is not None:
                    yield rec
                continue
            try:
                inner = mcap_scan.open_chunk(body, decompress)
            except mcap_scan.ChunkError as exc:
                last_bad = BadChunk(offset, str(exc), {})
                bad.append(last_bad)
                continue
            for iop, start, end in mcap_scan.walk_records(inner):
                # The chunk passed its CRC, so a record that does not decode was written so;
                # it is named by its chunk's offset (its bytes are compressed in the file).
                rec = _parse_or_damage(iop, inner[start:end], offset, undecodable)
                if rec is None:
                    continue
                if iop == mcap_scan.OP_CHANNEL:
                    topics.setdefault(rec.id, rec.topic)
                yield rec
        state["damage"] = sorted(scanner.damage + undecodable, key=lambda d: d.offset)
        state["crc_problem"] = scanner.data_crc_problem
        state["complete"] = scanner.footer
        if scanner.cut_at is not None:
            state["problem"] = (
                f"cut inside the record at byte {scanner.cut_at} of {size} "
                f"({size - scanner.cut_at} bytes incomplete)"
            )
        elif not scanner.footer:
            state["problem"] = "no footer"


def summarize(path: Path | str) -> LogSummary:
    """Topics, counts, rates, duration and metadata of a log (complete, truncated or damaged)."""
    from mcap.records import Channel, Message, Metadata, Schema

    summary = LogSummary(path=Path(path))
    schemas: dict[int, str] = {}
    channels: dict[int, TopicSummary] = {}
    status: dict[str, Any] = {}
    for record in iter_records(path, status):
        summary.records += 1
        if isinstance(record, Schema):
            schemas[record.id] = record.name
        elif isinstance(record, Channel):
            if record.id not in channels:
                ts = summary.topics.setdefault(
                    record.topic, TopicSummary(record.topic, schemas.get(record.schema_id, ""))
                )
                channels[record.id] = ts
        elif isinstance(record, Message):
            seen = channels.get(record.channel_id)
            if seen is None:
                continue
            t = record.log_time
            seen.count += 1
            if seen.first_log_time_ns is None:
                seen.first_log_time_ns = t
            seen.last_log_time_ns = t
            summary.start_ns = t if summary.start_ns is None else min(summary.start_ns, t)
            summary.end_ns = t if summary.end_ns is None else max(summary.end_ns, t)
        elif isinstance(record, Metadata):
            summary.metadata[record.name] = dict(record.metadata)
    summary.complete = bool(status["complete"])
    summary.problem = status["problem"]
    summary.bad_chunks = list(status["bad_chunks"])
    summary.damage = list(status["damage"])
    summary.crc_problem = status["crc_problem"]
    return summary


@dataclass(frozen=True)
class RepairReport:
    """What :func:`repair` recovered, and what it had to drop."""

    source: Path
    output: Path
    messages: int
    channels: int
    metadata: int
    was_complete: bool
    problem: str | None
    bad_chunks: tuple[BadChunk, ...] = ()
    damage: tuple[mcap_scan.Damage, ...] = ()
    backup: Path | None = None  # the original's copy, for an in-place repair

    @property
    def lost_messages(self) -> int:
        """Messages the dropped chunks held (as far as their indexes tell)."""
        return sum(b.messages for b in self.bad_chunks)


def same_file(a: Path, b: Path) -> bool:
    """True when ``a`` and ``b`` name the same file (the same path or a link to it)."""
    try:
        return a.resolve() == b.resolve() or (b.exists() and os.path.samefile(a, b))
    except OSError:
        return False


def _backup_name(src: Path) -> Path:
    """``FILE.bak``, or ``FILE.bak.N`` for the first free N (an earlier backup is kept)."""
    backup = src.with_name(src.name + ".bak")
    n = 1
    while backup.exists():
        backup = src.with_name(f"{src.name}.bak.{n}")
        n += 1
    return backup


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def default_output(src: Path) -> Path:
    """Where ``repair`` writes when given no output: ``NAME.repaired.mcap`` beside ``src``."""
    return src.with_name(f"{src.stem}.repaired{src.suffix or '.mcap'}")


def repair(
    path: Path | str, output: Path | str | None = None, *, in_place: bool = False
) -> RepairReport:
    """Rewrite every intact record of ``path`` into a valid, indexed MCAP file.

    Corrupt chunks are dropped (listed in the report with the messages they held); reading
    resynchronises after them. The output is written to a temporary file beside it, synced,
    then renamed, so the input is never lost and a failure leaves no partial output. Writing
    over ``path`` itself needs ``in_place`` (the original is kept as ``PATH.bak``); with no
    ``output`` and no ``in_place`` the result goes to :func:`default_output`. Raises
    :class:`LogError` if nothing readable is found or the output cannot be written.
    """
    from mcap.records import Channel, Header, Message, Metadata, Schema
    from mcap.writer import Writer

    from coaxgcs.recorder.writer import DEFAULT_CHUNK_SIZE

    src = Path(path)
    if in_place:
        if output is not None and not same_file(src, Path(output)):
            raise LogError(f"--in-place writes over {src}; it cannot also write {output}")
        dst = src
    else:
        dst = Path(output) if output is not None else default_output(src)
        if same_file(src, dst):
            raise LogError(
                f"{dst} is the input: repair never writes over it unless asked (--in-place, "
                "which keeps a backup)"
            )
    status: dict[str, Any] = {}
    schema_map: dict[int, int] = {}
    channel_map: dict[int, int] = {}
    n_msgs = n_meta = 0
    records = iter_records(src, status)  # refuses a non-MCAP file before anything is created
    first = next(records, None)
    if first is None:
        raise LogError(f"{src}: no readable MCAP records ({status.get('problem')})")
    try:
        fd, tmp_name = tempfile.mkstemp(dir=dst.parent, prefix=f".{dst.name}.", suffix=".tmp")
    except OSError as exc:
        raise LogError(f"{dst}: cannot create: {exc.strerror}") from None
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as out:
            writer = Writer(out, chunk_size=DEFAULT_CHUNK_SIZE, enable_data_crcs=True)
            started = False
            for record in _chain(first, records):
                if isinstance(record, Header):
                    if not started:
                        writer.start(profile=record.profile, library=record.library)
                        started = True
                    continue
                if not started:
                    writer.start()
                    started = True
                if isinstance(record, Schema) and record.id not in schema_map:
                    schema_map[record.id] = writer.register_schema(
                        record.name, record.encoding, record.data
                    )
                elif isinstance(record, Channel) and record.id not in channel_map:
                    channel_map[record.id] = writer.register_channel(
                        record.topic,
                        record.message_encoding,
                        schema_map.get(record.schema_id, 0),
                        dict(record.metadata),
                    )
                elif isinstance(record, Message) and record.channel_id in channel_map:
                    writer.add_message(
                        channel_map[record.channel_id],
                        record.log_time,
                        record.data,
                        record.publish_time,
                        record.sequence,
                    )
                    n_msgs += 1
                elif isinstance(record, Metadata):
                    writer.add_metadata(record.name, dict(record.metadata))
                    n_meta += 1
            writer.finish()
            out.flush()
            os.fsync(out.fileno())
        backup = None
        if in_place:
            backup = _backup_name(src)
            try:
                os.link(src, backup)
            except OSError:
                import shutil

                shutil.copy2(src, backup)
        os.replace(tmp, dst)
        _fsync_dir(dst.parent)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise LogError(f"{dst}: cannot write: {exc.strerror or exc}") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return RepairReport(
        source=src,
        output=dst,
        messages=n_msgs,
        channels=len(channel_map),
        metadata=n_meta,
        was_complete=bool(status["complete"]),
        problem=status["problem"],
        bad_chunks=tuple(status["bad_chunks"]),
        damage=tuple(status["damage"]),
        backup=backup,
    )


def _chain(first: Any, rest: Iterator[Any]) -> Iterator[Any]:
    yield first
    yield from rest


def read_messages(
    path: Path | str, topic: str | None = None, status: dict[str, Any] | None = None
) -> Iterator[tuple[str, int, Any]]:
    """``(topic, log_time_ns, record)`` for every message, truncated files included.

    A JSON message is its decoded JSON; a Protobuf one (the recorder's high-rate topics) is
    decoded from the schema in the file into the same dict (NaN and absent numbers ``None``,
    as JSON's ``null``; :meth:`replay.mcap_protobuf.MessageType.to_dict`). A message that does
    not decode is skipped; ``status`` (if given) receives what :func:`iter_records` reports,
    plus ``undecodable_messages`` (how many were skipped).
    """
    from mcap.records import Channel, Message, Schema

    from replay.mcap_protobuf import PROTOBUF, MessageType, ProtobufSchemaError

    state = status if status is not None else {}
    state["undecodable_messages"] = 0
    topics: dict[int, str] = {}
    schemas: dict[int, Schema] = {}
    types: dict[int, MessageType | None] = {}  # by channel id; None: a JSON channel
    for record in iter_records(path, state):
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            topics[record.id] = record.topic
            schema = schemas.get(record.schema_id)
            types[record.id] = None
            if record.message_encoding == PROTOBUF and schema is not None:
                try:
                    types[record.id] = MessageType(schema.name, schema.data)
                except ProtobufSchemaError:
                    types.pop(record.id)  # its messages cannot be decoded
        elif isinstance(record, Message):
            name = topics.get(record.channel_id)
            if name is not None and (topic is None or name == topic):
                try:
                    kind = types[record.channel_id]
                    data = json.loads(record.data) if kind is None else kind.to_dict(record.data)
                except (*_DECODE_ERRORS, KeyError):
                    state["undecodable_messages"] += 1
                    continue
                yield name, record.log_time, data
