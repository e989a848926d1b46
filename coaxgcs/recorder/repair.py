"""Reading what an MCAP file holds, even truncated, and rewriting a truncated file as a valid one.

A file cut by ``kill -9`` or a pulled cable has no summary or footer and ends inside a record;
the indexed reader (``make_reader``) refuses it. :class:`mcap.stream_reader.StreamReader` reads
records in order, so every record before the cut is recovered and the partial one is dropped.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from coaxgcs.errors import LogError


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


def iter_records(path: Path | str, status: dict[str, Any] | None = None) -> Iterator[Any]:
    """Every complete MCAP record of ``path`` in file order, stopping quietly at a truncation.

    ``status`` (if given) receives ``complete`` (footer reached) and ``problem`` (why reading
    stopped early). Raises :class:`LogError` when the file cannot be opened or is not MCAP.
    """
    from mcap.records import Footer
    from mcap.stream_reader import StreamReader

    p = Path(path)
    state = status if status is not None else {}
    state.update(complete=False, problem=None)
    try:
        fh = p.open("rb")
    except OSError as exc:
        raise LogError(f"{p}: cannot open: {exc.strerror}") from None
    with fh:
        magic = fh.read(8)
        if magic != b"\x89MCAP0\r\n":
            raise LogError(f"{p}: not an MCAP file (bad magic)")
        fh.seek(0)
        # A truncated record can carry a garbage length; bound it by the file size.
        reader = StreamReader(fh, record_size_limit=max(p.stat().st_size, 1024))
        records = reader.records
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except Exception as exc:  # EndOfFile, a short chunk, a zstd error: the cut point
                state["problem"] = f"{type(exc).__name__}: {exc}".rstrip(": ")
                break
            if isinstance(record, Footer):
                state["complete"] = True
            yield record


def summarize(path: Path | str) -> LogSummary:
    """Topics, counts, rates, duration and metadata of a log (complete or truncated)."""
    from mcap.records import Channel, Message, Metadata, Schema

    summary = LogSummary(path=Path(path))
    schemas: dict[int, str] = {}
    channels: dict[int, TopicSummary] = {}
    status: dict[str, Any] = {}
    for record in iter_records(path, status):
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
    return summary


@dataclass(frozen=True)
class RepairReport:
    """What :func:`repair` recovered."""

    source: Path
    output: Path
    messages: int
    channels: int
    metadata: int
    was_complete: bool
    problem: str | None


def repair(path: Path | str, output: Path | str | None = None) -> RepairReport:
    """Rewrite every complete record of ``path`` into a valid, indexed MCAP file.

    With ``output`` None the file is replaced in place (written to a temporary file first, the
    original kept as ``PATH.bak``). Raises :class:`LogError` if nothing readable is found.
    """
    from mcap.records import Channel, Header, Message, Metadata, Schema
    from mcap.writer import Writer

    src = Path(path)
    dst = Path(output) if output is not None else src.with_name(src.name + ".repair-tmp")
    status: dict[str, Any] = {}
    schema_map: dict[int, int] = {}
    channel_map: dict[int, int] = {}
    n_msgs = n_meta = 0
    try:
        out = dst.open("wb")
    except OSError as exc:
        raise LogError(f"{dst}: cannot create: {exc.strerror}") from None
    with out:
        writer = Writer(out)
        started = False
        for record in iter_records(src, status):
            if isinstance(record, Header):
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
        if not started:
            dst.unlink(missing_ok=True)
            raise LogError(f"{src}: no readable MCAP records ({status.get('problem')})")
        writer.finish()
    if output is None:
        backup = src.with_name(src.name + ".bak")
        os.replace(src, backup)
        os.replace(dst, src)
        dst = src
    return RepairReport(
        source=src,
        output=dst,
        messages=n_msgs,
        channels=len(channel_map),
        metadata=n_meta,
        was_complete=bool(status["complete"]),
        problem=status["problem"],
    )


def read_messages(path: Path | str, topic: str | None = None) -> Iterator[tuple[str, int, Any]]:
    """``(topic, log_time_ns, decoded JSON)`` for every message, truncated files included."""
    from mcap.records import Channel, Message

    topics: dict[int, str] = {}
    for record in iter_records(path):
        if isinstance(record, Channel):
            topics[record.id] = record.topic
        elif isinstance(record, Message):
            name = topics.get(record.channel_id)
            if name is not None and (topic is None or name == topic):
                yield name, record.log_time, json.loads(record.data)
