"""The high-rate topics as Protobuf messages, with their schema (a FileDescriptorSet) in the file.

A one-hour log at 100 Hz holds 1.8 million messages; as JSON, reading it back is mostly
tokenising text. The 100 Hz topics (attitude, rates, servo outputs, attitude target, the
session's reference, the off-board cycle) are written as Protobuf instead, which Foxglove and
PlotJuggler decode natively from the schema stored in the file (schema encoding and message
encoding ``"protobuf"``, schema name = the message's full name, as ``mcap-protobuf-support``
writes them). The message type is made from the topic's JSON Schema (:mod:`replay.schema`,
still the one definition of every topic's fields):

- field numbers follow the JSON Schema's declaration order (1, 2, ...; fields are only ever
  added at the end, so numbers never change); the fields a topic's records may hold beyond
  its schema (the rate-level loop's on the off-board cycle, :data:`EXTRA_PROPERTIES`) are
  declared too, from 1001 on;
- ``"number"`` (null allowed or not) is ``optional double`` (a MAVLink float32, as pymavlink
  gives it, is a double exactly; the controller's internals keep every digit),
  ``"integer"`` ``optional sfixed32`` (the recorded integers are ids, flags and bit masks),
  ``"string"`` ``optional string``: proto3 with explicit presence, so a 0 is written like any
  other value;
- JSON's ``null`` (and NaN) is written as a NaN, so every record of a topic has the same
  bytes layout: the fixed-size fields first, in field-number order, then the strings (any
  field order is valid Protobuf). :mod:`replay.mcap_protobuf` reads whole columns of such
  records with numpy, and decodes any record that differs with the general Protobuf parser.

The encoder writes the wire format itself (``struct``, one call per record): about 2 µs for an
attitude, less than the JSON it replaces. Building the descriptor needs ``protobuf``'s
``descriptor_pb2``; nothing else of the package is used when writing.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from typing import Any

from replay.mcap_protobuf import varint
from replay.schema import (
    ATTITUDE,
    ATTITUDE_TARGET,
    CYCLE_RATE_LEVEL_PROPERTIES,
    OFFBOARD_CYCLE,
    RATES,
    SERVO_OUTPUT,
    SESSION_REFERENCE,
    TopicSpec,
)

#: MCAP's names for the encoding (message and schema alike).
PROTOBUF = "protobuf"

#: The topics written as Protobuf by default: those sent or computed at the control rate.
PROTOBUF_TOPICS = frozenset(
    spec.topic
    for spec in (ATTITUDE, RATES, SERVO_OUTPUT, ATTITUDE_TARGET, SESSION_REFERENCE, OFFBOARD_CYCLE)
)

#: Fields a topic's records may hold beyond its JSON Schema's properties (which allows them):
#: the message declares them too, numbered from :data:`EXTRA_FIELD_NUMBERS` on, so that the
#: schema's own fields keep their numbers when it grows.
EXTRA_PROPERTIES: dict[str, dict[str, dict[str, Any]]] = {
    OFFBOARD_CYCLE.topic: CYCLE_RATE_LEVEL_PROPERTIES,
}
EXTRA_FIELD_NUMBERS = 1001

_DOUBLE, _SFIXED32, _STRING = "double", "sfixed32", "string"
_WIRE = {_DOUBLE: 1, _SFIXED32: 5, _STRING: 2}
_PACK = {_DOUBLE: "d", _SFIXED32: "i"}
_INT32_MIN, _INT32_MAX = -(1 << 31), (1 << 31) - 1


def _kind(name: str, prop: Mapping[str, Any]) -> str:
    kinds = prop.get("type")
    kinds = set(kinds) if isinstance(kinds, list) else {kinds}
    kinds.discard("null")
    if kinds == {"number"}:
        return _DOUBLE
    if kinds == {"integer"}:
        return _SFIXED32
    if kinds == {"string"}:
        return _STRING
    raise ValueError(f"field {name}: JSON type {prop.get('type')!r} has no Protobuf mapping here")


def field_kinds(spec: TopicSpec) -> list[tuple[int, str, str]]:
    """``(field number, name, kind)`` of the topic's message, kind one of double, sfixed32,
    string (see the module docstring)."""
    props = spec.schema.get("properties", {})
    extra = EXTRA_PROPERTIES.get(spec.topic, {})
    return [(i, name, _kind(name, prop)) for i, (name, prop) in enumerate(props.items(), 1)] + [
        (i, name, _kind(name, prop))
        for i, (name, prop) in enumerate(extra.items(), EXTRA_FIELD_NUMBERS)
        if name not in props
    ]


def _package_and_name(spec: TopicSpec) -> tuple[str, str]:
    package, _, name = spec.schema_name.rpartition(".")
    return package, name


def descriptor_set(spec: TopicSpec) -> bytes:
    """The serialized ``FileDescriptorSet`` of the topic's message (one proto3 file)."""
    from google.protobuf import descriptor_pb2

    FDP = descriptor_pb2.FieldDescriptorProto
    types = {
        _DOUBLE: FDP.TYPE_DOUBLE,
        _SFIXED32: FDP.TYPE_SFIXED32,
        _STRING: FDP.TYPE_STRING,
    }
    package, name = _package_and_name(spec)
    fds = descriptor_pb2.FileDescriptorSet()
    f = fds.file.add()
    f.name = f"{spec.schema_name.replace('.', '/')}.proto"
    f.package = package
    f.syntax = "proto3"
    msg = f.message_type.add()
    msg.name = name
    for number, field_name, kind in field_kinds(spec):
        fd = msg.field.add()
        fd.name = field_name
        fd.json_name = field_name  # keep the names as they are in JSON (no camelCase)
        fd.number = number
        fd.type = types[kind]
        fd.label = FDP.LABEL_OPTIONAL
        # proto3 "optional": a synthetic one-field oneof gives the field explicit presence.
        fd.proto3_optional = True
        fd.oneof_index = len(msg.oneof_decl)
        msg.oneof_decl.add().name = f"_{field_name}"
    return fds.SerializeToString()


def _tag(number: int, kind: str) -> bytes:
    return varint((number << 3) | _WIRE[kind])


def _as_int32(name: str, value: Any) -> int:
    if isinstance(value, float):
        if not value.is_integer():
            raise TypeError(f"field {name}: {value!r} is not an integer")
        value = int(value)
    try:
        v = int(value)
    except (TypeError, ValueError):
        raise TypeError(f"field {name}: {value!r} is not an integer") from None
    if not _INT32_MIN <= v <= _INT32_MAX:
        raise TypeError(f"field {name}: {v} is outside sfixed32")
    return v


def _as_double(name: str, value: Any) -> float:
    if value is None:
        return math.nan
    if isinstance(value, str | bytes):
        raise TypeError(f"field {name}: {value!r} is not a number")
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        raise TypeError(f"field {name}: {value!r} is not a number") from None


class ProtobufEncoder:
    """Encodes one topic's records (plain dicts, the JSON records' keys) as its message.

    Raises ``TypeError`` for a record the message cannot hold (a key outside the schema, a
    value of another type), which the recorder counts as dropped. A number field the record
    lacks or holds as ``None`` is written as NaN (JSON's ``null``: unknown), so the record keeps
    the topic's one layout (the torque loop's cycle lacks the rate loop's fields); an integer
    or text field it lacks is left out (absent).
    """

    def __init__(self, spec: TopicSpec) -> None:
        kinds = field_kinds(spec)
        self.topic = spec.topic
        self._fixed = [(number, name, kind) for number, name, kind in kinds if kind != _STRING]
        self._strings = [
            (name, _tag(number, kind)) for number, name, kind in kinds if kind == _STRING
        ]
        self._names = frozenset(name for _, name, _ in kinds)
        self._fixed_names = [name for _, name, _ in self._fixed]
        fmt = "<" + "".join("B" * len(_tag(n, k)) + _PACK[k] for n, _, k in self._fixed)
        self._struct = struct.Struct(fmt)
        # The struct's arguments: the tag bytes in place, the values filled in per record.
        self._template: list[Any] = []
        self._slots: list[int] = []
        for number, _, kind in self._fixed:
            self._template.extend(_tag(number, kind))
            self._slots.append(len(self._template))
            self._template.append(0)
        self._tags = {name: _tag(number, kind) for number, name, kind in kinds}
        self._kind = {name: kind for _, name, kind in kinds}

    def __call__(self, record: Mapping[str, Any]) -> bytes:
        if not self._names.issuperset(record):
            unknown = [k for k in record if k not in self._names]
            raise TypeError(f"{self.topic}: field {unknown[0]!r} is not in its schema")
        args = self._template.copy()
        try:
            for slot, name in zip(self._slots, self._fixed_names, strict=True):
                value = record.get(name)
                args[slot] = math.nan if value is None else value
            head = self._struct.pack(*args)
        except (struct.error, OverflowError):  # an absent integer, a value of another type
            head = self._fixed_part(record)
        if not self._strings:
            return head
        parts = [head]
        for name, tag in self._strings:
            value = record.get(name)
            if value is None:
                continue
            if not isinstance(value, str):
                raise TypeError(f"{self.topic}: field {name}: {value!r} is not a string")
            # Protobuf strings are UTF-8: a lone surrogate is kept visibly, as its escape.
            data = value.encode("utf-8", "backslashreplace")
            parts.append(tag + varint(len(data)) + data)
        return b"".join(parts)

    def _fixed_part(self, record: Mapping[str, Any]) -> bytes:
        """The fixed-size fields one by one, values checked: an integer field the record lacks
        (or holds as None) is left out; a number is NaN."""
        parts: list[bytes] = []
        for _, name, kind in self._fixed:
            value = record.get(name)
            if kind == _DOUBLE:
                parts.append(self._tags[name] + struct.pack("<d", _as_double(name, value)))
            elif value is not None and not (isinstance(value, float) and math.isnan(value)):
                parts.append(self._tags[name] + struct.pack("<i", _as_int32(name, value)))
        return b"".join(parts)
