"""Protobuf channels of an MCAP file into numpy columns, from the schema the file holds.

Nothing here knows the coaxgcs topics: the message type comes from the channel's Schema record
(a serialized ``FileDescriptorSet``, schema encoding ``"protobuf"``, named by the message's full
name), so any flat Protobuf message is read. Its fixed-size scalar fields (double, float, the
fixed and sfixed integers) have the same size in every record; when a record holds all of them,
once each, in field-number order and ahead of every other field (the coaxgcs recorder writes
them so, and most writers write fields in number order), each field's value sits at the same
byte offset of every record. :func:`decode_records` checks every record's tag bytes against
that layout with numpy and gathers whole columns at those offsets without parsing; a record that
does not fit (a field absent, another order, a varint field) is parsed by ``google.protobuf``.
Columns are float64: an absent field is NaN, as JSON's ``null`` is.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from replay.flightlog import FloatArray
from replay.mcap_decode import Block, GrowingColumns, Message, Topic

PROTOBUF = "protobuf"

# FieldDescriptorProto types: fixed-size wire types and their numpy dtype.
_TYPE_DOUBLE, _TYPE_FLOAT = 1, 2
_TYPE_FIXED64, _TYPE_FIXED32 = 6, 7
_TYPE_SFIXED32, _TYPE_SFIXED64 = 15, 16
_TYPE_STRING, _TYPE_MESSAGE, _TYPE_BYTES, _TYPE_GROUP = 9, 11, 12, 10
_FIXED = {
    _TYPE_DOUBLE: ("<f8", 1),
    _TYPE_FLOAT: ("<f4", 5),
    _TYPE_FIXED64: ("<u8", 1),
    _TYPE_SFIXED64: ("<i8", 1),
    _TYPE_FIXED32: ("<u4", 5),
    _TYPE_SFIXED32: ("<i4", 5),
}
_LABEL_REPEATED = 3


class ProtobufSchemaError(ValueError):
    """A protobuf Schema record that names no usable message type."""


def varint(value: int) -> bytes:
    """``value`` (>= 0) as a Protobuf base-128 varint: the tag and length bytes of a record
    (the recorder writes with it, so the layout read here is the one written)."""
    out = bytearray()
    while True:
        low = value & 0x7F
        value >>= 7
        if value:
            out.append(low | 0x80)
        else:
            out.append(low)
            return bytes(out)


@dataclass(frozen=True)
class _Field:
    name: str
    dtype: str
    at: int  # the value's byte offset in a record of the fixed layout


class MessageType:
    """A flat message type from a Schema record: its fields, class, and fixed layout."""

    def __init__(self, name: str, data: bytes) -> None:
        from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

        try:
            fds = descriptor_pb2.FileDescriptorSet.FromString(data)
            pool = descriptor_pool.DescriptorPool()
            by_name = {f.name: f for f in fds.file}

            def add(f: Any) -> None:
                for dep in f.dependency:
                    if dep in by_name:
                        add(by_name.pop(dep))
                pool.Add(f)

            while by_name:
                add(by_name.popitem()[1])
            descriptor = pool.FindMessageTypeByName(name)
            self.message_class: Any = message_factory.GetMessageClass(descriptor)
        except Exception as exc:  # DecodeError, KeyError, TypeError: not a usable schema
            raise ProtobufSchemaError(f"schema {name!r}: {exc}") from None
        proto = descriptor_pb2.DescriptorProto()
        descriptor.CopyToProto(proto)
        scalar = [
            f
            for f in proto.field
            if f.label != _LABEL_REPEATED
            and f.type not in (_TYPE_MESSAGE, _TYPE_GROUP, _TYPE_STRING, _TYPE_BYTES)
        ]
        #: Numeric fields (columns), and text fields (kept per row), in field-number order.
        self.numeric = [f.name for f in sorted(scalar, key=lambda f: f.number)]
        self.text = [
            f.name
            for f in sorted(proto.field, key=lambda f: f.number)
            if f.label != _LABEL_REPEATED and f.type in (_TYPE_STRING, _TYPE_BYTES)
        ]
        #: The JSON-Schema-like ``properties`` a field selector judges (names only).
        self.properties: dict[str, Any] = {f.name: {} for f in proto.field}
        #: Whether an absent field is told apart from its default (else it reads as 0).
        self.has_presence = {
            f.name: bool(descriptor.fields_by_name[f.name].has_presence) for f in scalar
        }
        # The fixed layout exists only when every numeric field is fixed-size.
        self.fields: list[_Field] | None = None
        #: The fixed layout as a structured dtype (None: no fixed layout).
        self.dtype: np.dtype[Any] | None = None
        self.size = 0
        self.only_fixed = False
        if scalar and all(f.type in _FIXED for f in scalar):
            pos = 0
            tag_at: list[int] = []
            tag_bytes: list[int] = []
            fields: list[_Field] = []
            for f in sorted(scalar, key=lambda f: f.number):
                dtype, wire = _FIXED[f.type]
                tag = varint((f.number << 3) | wire)
                tag_at.extend(range(pos, pos + len(tag)))
                tag_bytes.extend(tag)
                pos += len(tag)
                fields.append(_Field(f.name, dtype, pos))
                pos += np.dtype(dtype).itemsize
            self.fields = fields
            self.size = pos
            self.dtype = np.dtype(
                {
                    "names": [f.name for f in fields],
                    "formats": [f.dtype for f in fields],
                    "offsets": [f.at for f in fields],
                    "itemsize": pos,
                }
            )
            self.tag_at = np.array(tag_at, dtype=np.int64)
            self.tag_bytes = np.array(tag_bytes, dtype=np.uint8)
            #: Records of exactly the fixed size are whole (no other fields to parse).
            self.only_fixed = len(scalar) == len(proto.field)

    def to_dict(self, data: bytes | bytearray | memoryview) -> dict[str, Any]:
        """One message as a dict of its set fields: NaN and absent numbers are None (as JSON's
        ``null``), integers ints, text str. Raises ``ValueError`` for bytes that do not parse."""
        from google.protobuf.message import DecodeError

        msg = self.message_class()
        try:
            msg.ParseFromString(bytes(data))
        except DecodeError as exc:
            raise ValueError(f"not a {self.message_class.DESCRIPTOR.full_name}: {exc}") from None
        out: dict[str, Any] = {}
        for fd, value in msg.ListFields():
            if isinstance(value, float) and math.isnan(value):
                value = None
            out[fd.name] = value
        for name in self.numeric:
            if self.has_presence.get(name, False):
                out.setdefault(name, None)
            else:
                out.setdefault(name, getattr(msg, name))
        return out

    def _parsed_rows(
        self, u8: np.ndarray, starts: np.ndarray, lengths: np.ndarray, names: Sequence[str]
    ) -> tuple[np.ndarray, list[dict[str, Any]]]:
        """``names``' values of the given records, parsed one by one (the general path)."""
        values = np.full((starts.size, len(names)), np.nan)
        rows: list[dict[str, Any]] = []
        for k, (s, n) in enumerate(zip(starts.tolist(), lengths.tolist(), strict=True)):
            try:
                row = self.to_dict(u8[s : s + n].tobytes())
            except ValueError:
                row = {}
            rows.append(row)
            for j, name in enumerate(names):
                v = row.get(name)
                if isinstance(v, int | float):
                    values[k, j] = float(v)
        return values, rows

    def decode(
        self,
        u8: np.ndarray,
        starts: np.ndarray,
        lengths: np.ndarray,
        wanted: frozenset[str] | None,
        keep_text: bool,
    ) -> Block:
        """Columns of the records at ``starts`` (``lengths`` bytes each) of ``u8``.

        ``wanted`` limits the numeric fields (None: all); with ``keep_text`` each row's text
        fields come back too (every row's record is then parsed for them).
        """
        names = [n for n in self.numeric if wanted is None or n in wanted]
        n = int(starts.size)
        fast = np.zeros(n, dtype=bool)
        cols: list[FloatArray] | None = None
        if self.dtype is not None and n and u8.size >= self.size:
            room = lengths == self.size if self.only_fixed else lengths >= self.size
            whole = bool(room.all())
            # Every record's first ``size`` bytes, one row each: a view of overlapping windows
            # indexed by row (one index per record, not one per byte), then a structured view.
            rows = sliding_window_view(u8, self.size)[starts if whole else starts[room]]
            ok = (rows[:, self.tag_at] == self.tag_bytes).all(axis=1)
            records = rows.view(self.dtype).ravel()
            if whole and bool(ok.all()):
                fast[:] = True
                cols = [records[name].astype(np.float64) for name in names]
            else:
                fast[np.nonzero(room)[0][ok]] = True
                good = records[ok]
                values = np.full((n, len(names)), np.nan)
                for j, name in enumerate(names):
                    values[fast, j] = good[name]
                cols = [values[:, j] for j in range(len(names))]
        if cols is None:
            cols = [np.full(n, np.nan) for _ in names]
        slow = np.nonzero(~fast)[0]
        if slow.size:
            parsed, _ = self._parsed_rows(u8, starts[slow], lengths[slow], names)
            for j, col in enumerate(cols):
                col[slow] = parsed[:, j]
        records_out: list[dict[str, Any]] = []
        if keep_text and (wanted is not None or not self.text):
            records_out = [{} for _ in range(n)]
        elif keep_text:  # the text fields: every record parsed (only a full read asks for them)
            _, rows_parsed = self._parsed_rows(u8, starts, lengths, [])
            records_out = [{t: row[t] for t in self.text if t in row} for row in rows_parsed]
        return n, names, cols, records_out


class ProtobufChannelDecoder:
    """One protobuf channel's columns, filled batch by batch (the JSON decoder's counterpart,
    :class:`replay.mcap_decode.ChannelDecoder`, with the same :meth:`add` and :meth:`topic`)."""

    def __init__(
        self,
        topic: str,
        message_type: MessageType,
        schema_name: str,
        keep_text: bool,
        expected: int = 0,
        fields: frozenset[str] | None = None,
    ) -> None:
        self.topic_name = topic
        self.type = message_type
        self.schema_name = schema_name
        self.keep_text = keep_text
        self.fields = fields
        self.times = GrowingColumns(expected)
        self.columns = GrowingColumns(expected)
        self.records: list[dict[str, Any]] = []
        self.count = 0

    def add(self, log_time_ns: np.ndarray, messages: list[Message]) -> None:
        """Messages as separate byte strings (a chunk walked record by record)."""
        if not messages:
            return
        lengths = np.fromiter(map(len, messages), dtype=np.int64, count=len(messages))
        starts = np.concatenate(([0], np.cumsum(lengths)[:-1])).astype(np.int64)
        u8 = np.frombuffer(b"".join(messages), dtype=np.uint8)
        self.add_records(log_time_ns, u8, starts, lengths)

    def add_records(
        self, log_time_ns: np.ndarray, u8: np.ndarray, starts: np.ndarray, lengths: np.ndarray
    ) -> None:
        """Messages whose data are ``u8[starts[k] : starts[k] + lengths[k]]``."""
        n = int(starts.size)
        if not n:
            return
        self.count += n
        self.times.append(n, ["t"], [log_time_ns.astype(np.float64) * 1e-9])
        rows, names, arrays, records = self.type.decode(
            u8, starts, lengths, self.fields, self.keep_text
        )
        self.columns.append(rows, names, arrays)
        self.records.extend(records)

    def flush(self) -> None:
        """Nothing is held back (the JSON decoder's batches have no counterpart here)."""

    def topic(self) -> Topic:
        """Everything decoded, as one :class:`Topic`."""
        t: FloatArray = self.times.result().get("t", np.zeros(0))
        return Topic(
            self.topic_name,
            self.schema_name,
            t,
            self.columns.result(),
            self.records,
            complete=self.fields is None,
            numeric=bool(self.type.numeric),
        )
