"""Seeded generator of hostile MAVLink input for the SITL fuzz tests (unit and over UDP).

Two kinds of input:

- :func:`hostile_message`: a well-formed frame of a message type the vehicle handles, addressed
  to it, with every field drawn from values that are bad input for this vehicle (NaN, ±inf,
  ±1e38, integers at their type's extremes, names without a NUL, ids that are not streams), so
  that a correct vehicle refuses or ignores every one: no parameter, no rate and no arming state
  may change;
- :func:`malformed_datagram`: bytes that are not a valid frame (random bytes, a truncated v1 or
  v2 frame, a bad CRC, a length byte beyond the payload, an id no dialect has).
"""

from __future__ import annotations

import random
import struct
from collections.abc import Callable
from typing import Any

from coaxgcs.wire.codec import mavlink

#: Floats that no command parameter, set-point or parameter value of the vehicle accepts.
BAD_FLOATS = (
    float("nan"),
    float("inf"),
    float("-inf"),
    1e38,
    -1e38,
    3.4028235e38,
    -3.4028235e38,
    1e20,
    -2.5e9,
)
_INT_RANGES = {
    "int8_t": (-(1 << 7), (1 << 7) - 1),
    "uint8_t": (0, 255),
    "int16_t": (-(1 << 15), (1 << 15) - 1),
    "uint16_t": (0, (1 << 16) - 1),
    "int32_t": (-(1 << 31), (1 << 31) - 1),
    "uint32_t": (0, (1 << 32) - 1),
    "int64_t": (-(1 << 63), (1 << 63) - 1),
    "uint64_t": (0, (1 << 64) - 1),
}
#: The commands the vehicle implements, plus ids it does not.
COMMANDS = (
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
    mavlink.MAV_CMD_DO_SET_MODE,
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
    mavlink.MAV_CMD_GET_MESSAGE_INTERVAL,
    mavlink.MAV_CMD_REQUEST_MESSAGE,
    mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    mavlink.MAV_CMD_DO_REPOSITION,
    65535,
)
#: Parameter names of the vehicle that hostile PARAM_SETs aim at (with bad values).
KNOWN_PARAMS = (b"SR_ATTITUDE", b"SR_SERVO", b"PWM_MAX", b"PWM_MIN", b"CTRL_REV", b"MPC_N",
                b"FS_OFFB_TO_MS", b"AF_TLIM_R", b"DIST_MODE", b"CTRL_TS")  # fmt: skip

#: Message types the vehicle handles, each with its weight in the mix. PARAM_REQUEST_LIST is
#: rare: each one correctly makes the vehicle send its whole table.
HANDLED: tuple[tuple[str, int], ...] = (
    ("COMMAND_LONG", 30),
    ("COMMAND_INT", 15),
    ("PARAM_SET", 15),
    ("PARAM_REQUEST_READ", 8),
    ("PARAM_REQUEST_LIST", 0),
    ("TIMESYNC", 6),
    ("SET_ATTITUDE_TARGET", 10),
    ("SET_ACTUATOR_CONTROL_TARGET", 8),
    ("SET_MODE", 4),
    ("HEARTBEAT", 4),
)


def _message_class(name: str) -> Any:
    return getattr(mavlink, f"MAVLink_{name.lower()}_message")


def _array_lengths(cls: Any) -> dict[str, int]:
    return dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))


def _bad_int(rng: random.Random, ftype: str) -> int:
    lo, hi = _INT_RANGES[ftype]
    return rng.choice((lo, hi, hi // 2 + 1, lo + 1 if lo else hi - 1))


def _name_without_nul(rng: random.Random) -> bytes:
    if rng.random() < 0.5:
        known = rng.choice(KNOWN_PARAMS)
        return (known + bytes(rng.randrange(33, 127) for _ in range(16)))[:16]
    return bytes(rng.randrange(1, 256) for _ in range(16))


def hostile_message(rng: random.Random, name: str, sysid: int = 1, compid: int = 1) -> Any:
    """A message of type ``name`` for ``sysid``/``compid`` whose fields are all bad input."""
    cls = _message_class(name)
    lengths = _array_lengths(cls)
    fields: dict[str, Any] = {}
    for fname, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        n = lengths.get(fname, 0)
        value: Any
        if fname == "target_system":
            value = sysid if rng.random() < 0.9 else rng.choice((0, 42))
        elif fname == "target_component":
            value = compid if rng.random() < 0.9 else 0
        elif fname == "command":
            value = rng.choice(COMMANDS)
        elif ftype == "char":
            value = _name_without_nul(rng)
        elif ftype in ("float", "double"):
            value = [rng.choice(BAD_FLOATS) for _ in range(n)] if n else rng.choice(BAD_FLOATS)
        else:
            value = [_bad_int(rng, ftype) for _ in range(n)] if n else _bad_int(rng, ftype)
        fields[fname] = value
    if name == "PARAM_REQUEST_READ" and rng.random() < 0.5:
        fields["param_index"] = -1  # look the (NUL-less, unknown) name up
    if fields.get("command") == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL and rng.random() < 0.5:
        # a stream id (or HEARTBEAT's) with a bad interval
        fields["param1"] = float(rng.choice((30, 32, 36, 83, 350, 0)))
    if name == "TIMESYNC":
        fields["tc1"] = rng.choice((0, -1, (1 << 63) - 1))
    if name == "SET_MODE":
        fields["custom_mode"] = rng.choice((4, 99, (1 << 32) - 1))
    return cls(**fields)


def _frame_v2(msg_id: int, payload: bytes, crc_ok: bool = True, length: int | None = None) -> bytes:
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload) if length is None else length, 0, 0,
                         0, 255, 190, msg_id & 0xFFFF, msg_id >> 16)  # fmt: skip
    crc = mavlink.x25crc(header[1:] + payload)
    extra = mavlink.mavlink_map[msg_id].crc_extra if msg_id in mavlink.mavlink_map else 0
    crc.accumulate(bytes([extra]))
    value = crc.crc if crc_ok else crc.crc ^ 0x5A5A
    return header + payload + struct.pack("<H", value)


def _frame_v1(msg_id: int, payload: bytes) -> bytes:
    header = struct.pack("<BBBBBB", 0xFE, len(payload), 0, 255, 190, msg_id & 0xFF)
    crc = mavlink.x25crc(header[1:] + payload)
    crc.accumulate(bytes([mavlink.mavlink_map[msg_id].crc_extra]))
    return header + payload + struct.pack("<H", crc.crc)


_GOOD_ARM = mavlink.MAVLink_command_long_message(
    1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0
).pack(mavlink.MAVLink(None, 255, 190))


def _random_bytes(rng: random.Random) -> bytes:
    return rng.randbytes(rng.randrange(1, 280))


def _truncated_v2(rng: random.Random) -> bytes:
    return _GOOD_ARM[: rng.randrange(1, len(_GOOD_ARM) - 1)]


def _truncated_v1(rng: random.Random) -> bytes:
    frame = _frame_v1(mavlink.MAVLINK_MSG_ID_COMMAND_LONG, _GOOD_ARM[10:-2].ljust(33, b"\0"))
    return frame[: rng.randrange(1, len(frame) - 1)]


def _bad_crc(rng: random.Random) -> bytes:
    return _frame_v2(mavlink.MAVLINK_MSG_ID_COMMAND_LONG, _GOOD_ARM[10:-2], crc_ok=False)


def _oversized(rng: random.Random) -> bytes:
    # the length byte promises more payload than the datagram holds
    return _frame_v2(mavlink.MAVLINK_MSG_ID_PARAM_SET, rng.randbytes(10), length=255)


def _unknown_id(rng: random.Random) -> bytes:
    return _frame_v2(rng.choice((0x7ABCD, 0xFFFFFF, 60000)), rng.randbytes(rng.randrange(1, 40)))


MALFORMED: tuple[Callable[[random.Random], bytes], ...] = (
    _random_bytes,
    _truncated_v2,
    _truncated_v1,
    _bad_crc,
    _oversized,
    _unknown_id,
)


def malformed_datagram(rng: random.Random) -> tuple[str, bytes]:
    """``(kind, bytes)``: one datagram that is not a valid frame; ``kind`` names the generator.

    Every kind except ``_unknown_id`` counts in the vehicle's bad frames; unknown ids count as
    unknown messages.
    """
    make = rng.choice(MALFORMED)
    return make.__name__.lstrip("_"), make(rng)


def pick_handled(rng: random.Random) -> str:
    """A handled message type by the weights of :data:`HANDLED`."""
    names = [n for n, _ in HANDLED]
    weights = [w for _, w in HANDLED]
    return rng.choices(names, weights)[0]
