"""The MCAP recorder: one writer thread behind a bounded queue, so callers never block.

Callers (the link thread, a session, the off-board loop) hand over plain dicts with
:meth:`Recorder.write`; the writer thread encodes them and appends them to the MCAP file: the
high-rate topics (:data:`coaxgcs.recorder.protobuf.PROTOBUF_TOPICS`) as Protobuf with their
descriptor as the schema (:mod:`coaxgcs.recorder.protobuf`), every other topic as JSON with its
JSON Schema (floats with the digits their source holds, :mod:`coaxgcs.recorder.compact`).
When the queue is full the record is dropped and counted, never waited for: a slow disk must not
slow the thread that reads the link.

Crash safety: the file is chunked (small chunks) and the writer finishes the chunk in progress
and hands it to the operating system at least every ``flush_interval_s``, so a ``kill -9`` loses
at most that much (plus what was still queued). :func:`coaxgcs.recorder.repair.repair` turns
such a truncated file into a valid one.
"""

from __future__ import annotations

import base64
import json
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from coaxgcs import __version__
from coaxgcs.errors import LogError
from coaxgcs.recorder.compact import FloatPrecision, TopicEncoder
from coaxgcs.recorder.precision import TOPIC_PRECISION
from coaxgcs.recorder.protobuf import PROTOBUF, PROTOBUF_TOPICS, ProtobufEncoder, descriptor_set
from replay.schema import (
    LIBRARY,
    MESSAGE_ENCODING,
    PROFILE,
    SCHEMA_ENCODING,
    TOPICS,
    TopicSpec,
)

#: Small chunks: a chunk holds well under a second of 250 Hz telemetry.
DEFAULT_CHUNK_SIZE = 32 * 1024
DEFAULT_FLUSH_INTERVAL_S = 0.25
DEFAULT_QUEUE_LENGTH = 200_000


@dataclass
class RecorderStats:
    """Counters of a recorder, read from any thread (a snapshot, not live)."""

    written: int = 0
    dropped: int = 0
    queued: int = 0
    bytes_written: int = 0
    per_topic: dict[str, int] = field(default_factory=dict)


def _json_default(value: Any) -> Any:
    if isinstance(value, bytes | bytearray | memoryview):
        return base64.b64encode(bytes(value)).decode("ascii")
    tolist = getattr(value, "tolist", None)  # numpy scalars and arrays
    if tolist is not None:
        return tolist()
    raise TypeError(f"cannot encode {type(value).__name__} as JSON")


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Mapping):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    tolist = getattr(value, "tolist", None)
    if tolist is not None:
        return _finite(tolist())
    return value


def encode_json(record: Mapping[str, Any]) -> bytes:
    """One record as compact JSON; NaN and infinities become ``null`` (JSON has neither)."""
    try:
        text = json.dumps(record, separators=(",", ":"), allow_nan=False, default=_json_default)
    except ValueError:
        text = json.dumps(_finite(record), separators=(",", ":"), default=_json_default)
    return text.encode()


#: Encodes one record of a topic (None: use ``json.dumps``'s path).
Encoder = Callable[[Mapping[str, Any]], bytes | None]


class Recorder:
    """Writes topics to an MCAP file from its own thread (Protobuf or JSON per topic).

    ``register_topic`` and ``write`` may be called from any thread. Records written to a topic
    must be plain dicts (numbers, strings, bytes are base64-encoded, numpy values converted)
    that the caller no longer mutates. ``protobuf_topics`` names the topics written as Protobuf
    (default :data:`~coaxgcs.recorder.protobuf.PROTOBUF_TOPICS`; ``()`` writes every topic as
    JSON, as logs before it were).
    """

    def __init__(
        self,
        path: Path | str,
        *,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        flush_interval_s: float = DEFAULT_FLUSH_INTERVAL_S,
        max_queued: int = DEFAULT_QUEUE_LENGTH,
        compression: str = "zstd",
        register_link_topics: bool = True,
        protobuf_topics: Iterable[str] | None = None,
    ) -> None:
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        try:
            self._stream: IO[bytes] = self.path.open("wb")
        except OSError as exc:
            raise LogError(f"{self.path}: cannot create the log: {exc.strerror}") from None
        kinds = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}
        self._writer = Writer(
            self._stream,
            chunk_size=chunk_size,
            compression=kinds.get(compression, CompressionType.NONE),
            # The data section's CRC also covers the message indexes and the records outside
            # chunks, which the chunks' own CRCs do not (readers check both).
            enable_data_crcs=True,
        )
        self._writer.start(profile=PROFILE, library=f"{LIBRARY} {__version__}")
        self._stream.flush()
        self._flush_interval_s = flush_interval_s
        self._max_queued = max_queued
        self._queue: deque[tuple[Any, ...]] = deque()
        self._topics: dict[str, TopicSpec] = {}
        self._channel_ids: dict[str, int] = {}
        self._encoders: dict[str, Encoder] = {}
        self._protobuf_topics = frozenset(
            PROTOBUF_TOPICS if protobuf_topics is None else protobuf_topics
        )
        self._per_topic: dict[str, int] = {}
        self._written = 0
        self._dropped = 0
        self._error: str | None = None
        self._closing = False
        self._wake = threading.Event()
        self._lock = threading.Lock()  # registration only; write() takes no lock
        if register_link_topics:
            for spec in TOPICS.values():
                self.register_topic(spec)
        self._thread = threading.Thread(target=self._run, name="mcap-recorder", daemon=True)
        self._thread.start()

    # ---------------------------------------------------------------- caller side (any thread)

    def register_topic(self, spec: TopicSpec, precision: FloatPrecision | None = None) -> None:
        """Declare a topic and its schema; registering the same topic twice is a no-op.

        A topic of ``protobuf_topics`` is written as Protobuf (its message made from the JSON
        Schema, :func:`coaxgcs.recorder.protobuf.descriptor_set`); for any other ``precision``
        says how its JSON floats are written; by default the topic's entry in
        :data:`coaxgcs.recorder.precision.TOPIC_PRECISION`, else exactly (``repr``).
        """
        with self._lock:
            known = self._topics.get(spec.topic)
            if known is not None:
                if known.schema != spec.schema:
                    raise LogError(f"topic {spec.topic} already registered with another schema")
                return
            if spec.topic in self._protobuf_topics:
                self._encoders[spec.topic] = ProtobufEncoder(spec)
                schema = (PROTOBUF, descriptor_set(spec), PROTOBUF)
            else:
                precision = precision or TOPIC_PRECISION.get(spec.topic)
                if precision is not None:
                    self._encoders[spec.topic] = TopicEncoder(precision)
                schema = (SCHEMA_ENCODING, json.dumps(spec.schema).encode(), MESSAGE_ENCODING)
            self._topics[spec.topic] = spec
            self._per_topic[spec.topic] = 0
            self._queue.append(("topic", spec, schema))
        self._wake.set()

    def write(self, topic: str, log_time_ns: int, record: Mapping[str, Any]) -> bool:
        """Queue ``record`` on ``topic`` at ``log_time_ns`` (ground Unix ns); False if dropped.

        Never blocks. Raises :class:`LogError` for a topic that was never registered (a bug in
        the caller, reported at once rather than recorded nowhere).
        """
        if topic not in self._topics:
            raise LogError(f"topic {topic} was never registered with the recorder")
        if len(self._queue) >= self._max_queued or self._error is not None or self._closing:
            self._dropped += 1
            return False
        self._queue.append(("msg", topic, log_time_ns, record))
        return True

    def add_metadata(self, name: str, data: Mapping[str, Any]) -> None:
        """Queue an MCAP metadata record; values are turned into strings."""
        self._queue.append(("meta", name, {str(k): str(v) for k, v in data.items()}))
        self._wake.set()

    def stats(self) -> RecorderStats:
        """A snapshot of the counters."""
        return RecorderStats(
            written=self._written,
            dropped=self._dropped,
            queued=len(self._queue),
            bytes_written=self._bytes_written(),
            per_topic=dict(self._per_topic),
        )

    @property
    def dropped(self) -> int:
        """Records dropped so far (queue full, or after a write error)."""
        return self._dropped

    def close(self) -> RecorderStats:
        """Write everything queued, finish the file (summary and footer) and stop the thread."""
        if not self._closing:
            self._closing = True
            self._wake.set()
            self._thread.join()
        if self._error is not None:
            raise LogError(f"{self.path}: {self._error}")
        return self.stats()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---------------------------------------------------------------- writer thread

    def _bytes_written(self) -> int:
        try:
            return self.path.stat().st_size
        except OSError:
            return 0

    def _run(self) -> None:
        next_flush = time.monotonic() + self._flush_interval_s
        pending = False
        try:
            while True:
                drained = self._drain()
                pending = pending or drained
                now = time.monotonic()
                if pending and now >= next_flush:
                    self._writer.flush()
                    pending = False
                if now >= next_flush:
                    next_flush = now + self._flush_interval_s
                if self._closing and not self._queue:
                    break
                if not drained:
                    self._wake.wait(min(0.02, max(0.0, next_flush - now)))
                    self._wake.clear()
            self._writer.finish()
            self._stream.close()
        except Exception as exc:  # disk full, closed file: stop recording, report at close()
            self._error = f"recording stopped: {exc}"
            self._dropped += len(self._queue)
            self._queue.clear()

    def _drain(self) -> bool:
        queue = self._queue
        writer = self._writer
        channel_ids = self._channel_ids
        per_topic = self._per_topic
        encoders = self._encoders
        did = False
        while queue:
            item = queue.popleft()
            did = True
            kind = item[0]
            if kind == "msg":
                _, topic, log_time_ns, record = item
                encoder = encoders.get(topic)
                try:
                    data = encoder(record) if encoder is not None else None
                    if data is None:
                        data = encode_json(record)
                except TypeError:  # a caller's bug (a value its encoding cannot hold): count it
                    self._dropped += 1
                    continue
                writer.add_message(channel_ids[topic], log_time_ns, data, log_time_ns)
                per_topic[topic] += 1
                self._written += 1
            elif kind == "topic":
                spec: TopicSpec = item[1]
                schema_encoding, schema_data, message_encoding = item[2]
                schema_id = writer.register_schema(spec.schema_name, schema_encoding, schema_data)
                channel_ids[spec.topic] = writer.register_channel(
                    spec.topic, message_encoding, schema_id
                )
            elif kind == "meta":
                writer.add_metadata(item[1], item[2])
                self._stream.flush()
        return did
