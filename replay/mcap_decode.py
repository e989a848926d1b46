"""Decoding batches of one MCAP channel's JSON messages into numpy columns.

Decoding JSON message by message is what makes Python readers slow (about 3 µs per small
message with :func:`json.loads`, measured). A channel whose messages are flat objects of numbers
and strings (every topic the recorder writes) is decoded in batches of a few MB by pyarrow's
JSON reader instead (C++, columnar; pyarrow is installed with rerun-sdk), about 5x faster, on a
worker thread (pyarrow releases the GIL, so parsing overlaps with reading the file). A batch
that does not fit (a nested value, a changed type, a non-standard ``NaN`` token) falls back to
:func:`json.loads`, so the result is the same either way, only slower.
"""

from __future__ import annotations

import json
import math
import mmap
from collections import deque
from collections.abc import Callable
from concurrent.futures import Executor, Future
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from replay.flightlog import FloatArray


@dataclass
class Topic:
    """One topic's decoded messages: numeric fields as float64 columns (NaN for null/absent),
    other fields (strings, lists) in ``records`` as the JSON had them (row-aligned)."""

    name: str
    schema_name: str
    log_time_s: FloatArray
    columns: dict[str, FloatArray]
    records: list[dict[str, Any]] = field(default_factory=list)
    #: False when only some fields were asked for (``read_mcap``'s ``fields``): ``columns``
    #: then hold only those the messages have.
    complete: bool = True
    #: True when the topic's first message holds a number (it has a numeric stream).
    numeric: bool = False

    def __len__(self) -> int:
        return int(self.log_time_s.size)


# --------------------------------------------------------------------------------------------
# Decoding one channel's batch of JSON messages


#: One message's JSON (the reader's batches hand out bytearrays, cut from one buffer).
Message = bytes | bytearray

#: A decoded batch: its row count, numeric field names, one float64 column per name, and the
#: text fields per row (empty unless kept).
Block = tuple[int, list[str], list[FloatArray], list[dict[str, Any]]]


class BoundedPool:
    """One decoding thread, with at most ``depth`` batches in flight: the reader waits rather
    than holding the whole file's JSON in memory when parsing is the slower side."""

    def __init__(self, pool: Executor, depth: int = 2) -> None:
        self.pool = pool
        self.depth = depth
        self.inflight: deque[Future[Block]] = deque()

    def submit(
        self, fn: Callable[[list[Message]], Block], messages: list[Message]
    ) -> Future[Block]:
        while len(self.inflight) >= self.depth:
            self.inflight.popleft().result()
        fut = self.pool.submit(fn, messages)
        self.inflight.append(fut)
        return fut


def mapped_empty(n: int) -> FloatArray:
    """An uninitialised float64 array of ``n`` in its own anonymous memory map.

    The pages are the system's until written (an untouched tail is never resident) and go back
    to it when the array is freed. numpy's own large arrays come from ``malloc``, whose mmap
    threshold rises to the largest block freed so far (glibc), after which arrays of a few MB
    land in the heap between small live objects and their memory is never returned: about
    100 MB of peak RSS on a one-hour log, measured.
    """
    if n <= 0:
        return np.empty(0)
    return np.frombuffer(mmap.mmap(-1, n * 8), dtype=np.float64)


class GrowingColumns:
    """Float64 columns that grow geometrically (x1.5), each in its own memory map
    (:func:`mapped_empty`): the untouched tail of the capacity is never resident, an outgrown
    array goes back to the system at once, and the result is a view (no final copy)."""

    MIN_CAPACITY = 1 << 16

    def __init__(self, expected: int = 0) -> None:
        self.expected = expected  # rows announced by the file's statistics: the first capacity
        self.n = 0
        self.capacity = 0
        self.cols: dict[str, FloatArray] = {}

    def append(self, n: int, names: list[str], arrays: list[FloatArray]) -> None:
        end = self.n + n
        if end > self.capacity:
            grown = max(end, self.capacity + self.capacity // 2, self.MIN_CAPACITY)
            self._grow(grown if self.capacity or end > self.expected else self.expected)
        given = dict(zip(names, arrays, strict=True))
        for name in given:
            if name not in self.cols:
                col = mapped_empty(self.capacity)
                col[: self.n] = np.nan
                self.cols[name] = col
        for name, col in self.cols.items():
            col[self.n : end] = given.get(name, np.nan)
        self.n = end

    def _grow(self, capacity: int) -> None:
        for name, col in self.cols.items():
            new = mapped_empty(capacity)
            new[: self.n] = col[: self.n]
            self.cols[name] = new
        self.capacity = capacity

    def result(self) -> dict[str, FloatArray]:
        """The columns, each exactly ``n`` long (views of their maps)."""
        out = {name: col[: self.n] for name, col in self.cols.items()}
        self.cols = {}
        self.capacity = 0
        return out


class ChannelDecoder:
    """Accumulates one channel's messages and decodes them in batches of a few MB.

    Batches are decoded on ``pool`` (pyarrow releases the GIL while it parses, so parsing
    overlaps with reading and decompressing the next chunks); results keep their order.
    """

    BATCH_BYTES = 2 << 20

    def __init__(
        self,
        topic: str,
        schema_name: str,
        keep_text: bool,
        pool: BoundedPool | None = None,
        expected: int = 0,
        fields: frozenset[str] | None = None,
    ) -> None:
        self.topic_name = topic
        #: Only these numeric fields are decoded (None: every field).
        self.fields = fields
        self.numeric = False
        self.schema_name = schema_name
        self.keep_text = keep_text
        self.pool = pool
        self.types: dict[str, str] | None = None
        self.learned = False
        self.times = GrowingColumns(expected)
        self.columns = GrowingColumns(expected)
        self.records: list[dict[str, Any]] = []
        self.blocks: deque[Future[Block] | Block] = deque()
        self.pending: list[Message] = []
        self.pending_bytes = 0
        self.count = 0

    def add(self, log_time_ns: np.ndarray, messages: list[Message]) -> None:
        if not messages:
            return
        self.count += len(messages)
        self.times.append(len(messages), ["t"], [log_time_ns.astype(np.float64) * 1e-9])
        if not self.learned:
            self.types = field_types(messages[0])
            self.numeric = self.types is None or "number" in self.types.values()
            if self.types is not None and self.fields is not None:
                # Only the wanted fields, all as numbers (a wanted field missing from the first
                # message may come later; one that is never there is dropped after the parse).
                self.types = dict.fromkeys(sorted(self.fields), "number")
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
        self._collect(wait=False)

    def _collect(self, wait: bool) -> None:
        """Move decoded batches, in order, into the columns (all of them with ``wait``)."""
        while self.blocks:
            head = self.blocks[0]
            if isinstance(head, Future):
                if not wait and not head.done():
                    return
                head = head.result()
            self.blocks.popleft()
            n, names, arrays, records = head
            self.columns.append(n, names, arrays)
            self.records.extend(records)

    def _decode(self, messages: list[Message]) -> Block:
        if self.types is not None:
            fast = decode_arrow(messages, self.types, self.keep_text, self.fields is not None)
            if fast is not None:
                return fast
        return self._slow(messages)

    def _slow(self, messages: list[Message]) -> Block:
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
            if (self.fields is None or key in self.fields)
            and all(
                not isinstance(o, dict) or o.get(key) is None or _is_number(o.get(key))
                for o in objs
            )
        ]
        cols = [
            np.array([_as_float(o.get(key)) if isinstance(o, dict) else math.nan for o in objs])
            for key in numeric
        ]
        records: list[dict[str, Any]] = []
        if self.keep_text and self.fields is not None:
            records = [{} for _ in objs]
        elif self.keep_text:
            other = [key for key in keys if key not in numeric]
            records = [
                {key: o.get(key) for key in other} if isinstance(o, dict) else {} for o in objs
            ]
        return len(objs), numeric, cols, records

    def topic(self) -> Topic:
        """Everything decoded so far, as one :class:`Topic` (waits for pending batches)."""
        self.flush()
        self._collect(wait=True)
        t = self.times.result().get("t", np.zeros(0))
        return Topic(
            self.topic_name,
            self.schema_name,
            t,
            self.columns.result(),
            self.records,
            complete=self.fields is None,
            numeric=self.numeric,
        )


def field_types(first: Message) -> dict[str, str] | None:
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


def decode_arrow(
    messages: list[Message], types: dict[str, str], keep_text: bool, only: bool = False
) -> Block | None:
    """Decode a batch of flat JSON objects with pyarrow's JSON reader (C++, columnar).

    With ``only``, ``types`` are the only fields wanted: the others are skipped by the parser
    (no column built for them) and a wanted field no message of the batch holds is left out.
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
                explicit_schema=schema,
                unexpected_field_behavior="ignore" if only else "infer",
            ),
        )
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError, pa.ArrowTypeError):
        return None
    if table.num_rows != len(messages):
        return None
    numeric: list[str] = []
    text: list[str] = []
    for name in table.column_names:
        if only and table.column(name).null_count == table.num_rows:
            continue  # no message of the batch holds it (a full decode has no column either)
        t = table.column(name).type
        if pa.types.is_floating(t) or pa.types.is_integer(t) or pa.types.is_null(t):
            numeric.append(name)
        elif pa.types.is_string(t):
            text.append(name)
        else:
            return None
    # Copied out, so that arrow's buffers for the batch are freed at once (a zero-copy view
    # would pin them until the end of the file).
    out = [
        np.array(table.column(name).to_numpy(zero_copy_only=False), dtype=np.float64)
        for name in numeric
    ]
    records: list[dict[str, Any]] = []
    if keep_text and text:
        values = [table.column(name).to_pylist() for name in text]
        records = [dict(zip(text, row, strict=True)) for row in zip(*values, strict=True)]
    elif keep_text:
        records = [{} for _ in range(table.num_rows)]
    n = table.num_rows
    del table
    # Hand arrow's freed pages back now: its allocator otherwise keeps them (about 25 MB of
    # peak RSS on a one-hour log, measured).
    pa.default_memory_pool().release_unused()
    return n, numeric, out, records


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float)


def _as_float(v: Any) -> float:
    return float(v) if isinstance(v, int | float) else math.nan
