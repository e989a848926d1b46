"""How a parameter's value travels in PARAM_VALUE/PARAM_SET's float32 field.

Two conventions exist: ArduPilot (and the coaxial SITL) cast integers to float ("C-cast");
PX4 copies the integer's bytes into the float ("bytewise",
MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE). Values here are plain Python numbers; only the
wire form differs.
"""

from __future__ import annotations

import math
import struct

from coaxgcs.wire.codec import mavlink

_INT_FORMATS = {
    mavlink.MAV_PARAM_TYPE_UINT8: "<B",
    mavlink.MAV_PARAM_TYPE_INT8: "<b",
    mavlink.MAV_PARAM_TYPE_UINT16: "<H",
    mavlink.MAV_PARAM_TYPE_INT16: "<h",
    mavlink.MAV_PARAM_TYPE_UINT32: "<I",
    mavlink.MAV_PARAM_TYPE_INT32: "<i",
}


def f32(value: float) -> float:
    """``value`` rounded to the nearest float32 (what the wire can carry)."""
    if not math.isfinite(value):
        return value
    try:
        result: float = struct.unpack("<f", struct.pack("<f", value))[0]
    except OverflowError:
        return math.copysign(math.inf, value)
    return result


def same_value(sent: float, got: float) -> bool:
    """The read-back equals what was sent within float32 precision (the wire's)."""
    return f32(sent) == f32(got)


def decode(wire: float, param_type: int, bytewise: bool) -> float:
    """The parameter's value from PARAM_VALUE.param_value."""
    if not bytewise or param_type not in _INT_FORMATS:
        return float(wire)
    raw = struct.pack("<f", wire)
    fmt = _INT_FORMATS[param_type]
    size = struct.calcsize(fmt)
    return float(struct.unpack(fmt, raw[:size])[0])


def encode(value: float, param_type: int, bytewise: bool) -> float:
    """PARAM_SET.param_value for ``value``."""
    if not bytewise or param_type not in _INT_FORMATS:
        return float(value)
    fmt = _INT_FORMATS[param_type]
    raw = struct.pack(fmt, int(value)).ljust(4, b"\x00")
    result: float = struct.unpack("<f", raw)[0]
    return result
