"""COMMAND_LONG / COMMAND_INT handling of the vehicle: arming, modes, message intervals.

Each handler returns the MAV_RESULT the vehicle acknowledges with; every command gets exactly one
COMMAND_ACK (sent by the vehicle).
"""

from __future__ import annotations

import math
from typing import Any

from coaxgcs.contract.modes import (
    CONTROLLED_MODES,
    FORCE_ARM_MAGIC,
    MODE_NAMES,
    MODE_OFFBOARD,
)
from coaxgcs.sitl import telemetry as tm
from coaxgcs.sitl.core import VehicleCore
from coaxgcs.wire.codec import mavlink

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED

#: The longest message interval MAV_CMD_SET_MESSAGE_INTERVAL takes (one message a minute):
#: beyond it (up to 1e38 or inf) a "rate" would silently mean off.
MAX_INTERVAL_US = 60e6
#: The largest MAVLink message id (24 bits): a message-id parameter beyond it is bad input.
_MAX_MESSAGE_ID = (1 << 24) - 1


def whole_number(value: float, lo: int, hi: int) -> int | None:
    """``value`` as an int when it is a finite whole number in ``[lo, hi]``, else None.

    Command parameters are floats on the wire: NaN, ±inf and 1e38 must be refused as bad input
    before any ``int()`` (which raises on them), and 2.5 is not a message id.
    """
    if not (math.isfinite(value) and lo <= value <= hi) or value != math.floor(value):
        return None
    return int(value)


def handle(v: VehicleCore, msg: Any) -> int:
    """Execute one command; the MAV_RESULT to acknowledge."""
    cmd = msg.command
    if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
        return arm(v, msg.param1, msg.param2) if msg.param1 == 1 else disarm(v, msg.param1)
    if cmd == mavlink.MAV_CMD_DO_SET_MODE:
        base_mode = whole_number(msg.param1, 0, 255)
        if base_mode is None:
            return bad_input(v, f"DO_SET_MODE: base mode {msg.param1:g} is not 0..255")
        if not base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            v.text(mavlink.MAV_SEVERITY_WARNING, "DO_SET_MODE: set CUSTOM_MODE_ENABLED")
            return DENIED
        return set_mode(v, msg.param2)
    if cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
        return set_interval(v, msg.param1, msg.param2)
    if cmd == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
        return get_interval(v, msg.param1)
    if cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
        return request_message(v, msg.param1)
    if cmd == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
        v.send(tm.autopilot_version(v.sysid))
        return ACCEPTED
    return UNSUPPORTED


def bad_input(v: VehicleCore, text: str) -> int:
    """Refuse a command whose parameters are NaN, infinite or out of range: counted, DENIED."""
    v.refuse_bad_input(text)
    return DENIED


def prearm_problem(v: VehicleCore) -> str | None:
    """Why the vehicle may not arm now, or None."""
    m = v.measurement()
    limit = v.params["ARM_LEVEL_DEG"]
    for name, angle in (("roll", m[0]), ("pitch", m[1])):
        if not math.isfinite(angle) or abs(math.degrees(angle)) > limit:
            return f"PreArm: {name} {math.degrees(angle):.1f} deg, limit {limit:g}"
    staged = v.controller_values()
    changed = sorted(n for n, x in staged.items() if v.onboard.values.get(n) != x)
    if changed:
        return f"PreArm: {changed[0]} staged, set CTRL_REV to apply"
    return None


def arm(v: VehicleCore, param1: float, param2: float) -> int:
    """Arm, unless a pre-arm check fails (param2 = 21196 forces)."""
    if not math.isfinite(param2):
        return bad_input(v, f"ARM: param2 {param2} is not a number")
    if v.armed:
        return ACCEPTED
    if param2 != FORCE_ARM_MAGIC:
        problem = prearm_problem(v)
        if problem is not None:
            v.text(mavlink.MAV_SEVERITY_CRITICAL, problem)
            return REJECTED
    v.armed = True
    v.arm_tick = v.tick
    v.plant.disturbance = v.new_disturbance()  # the paper's d(t) starts at arming
    v.reference_rad = (0.0, 0.0, v.measurement()[2])
    if v.mode == MODE_OFFBOARD:
        v.last_offboard_tick = v.tick
    v.set_command((0.0, 0.0, 0.0))
    v.start_controller()
    v.text(mavlink.MAV_SEVERITY_INFO, f"Armed in {mode_name(v.mode)}")
    return ACCEPTED


def disarm(v: VehicleCore, param1: float) -> int:
    """Disarm: outputs neutral, plant held level."""
    if param1 != 0:
        return bad_input(v, f"ARM_DISARM: param1 {param1:g} is neither 1 nor 0")
    if v.armed:
        v.armed = False
        v.last_offboard_tick = None
        v.set_command((0.0, 0.0, 0.0))
        v.plant.hold_level()
        v.text(mavlink.MAV_SEVERITY_INFO, "Disarmed")
    return ACCEPTED


def mode_name(mode: int) -> str:
    """The name of a custom_mode."""
    return MODE_NAMES.get(mode, str(mode))


def set_mode(v: VehicleCore, custom_mode: float) -> int:
    """Switch mode; entering OFFBOARD starts the command timeout at once."""
    mode = whole_number(custom_mode, 0, max(MODE_NAMES))
    if mode is None or mode not in MODE_NAMES:
        return bad_input(v, f"DO_SET_MODE: unknown mode {custom_mode:g}")
    if mode == v.mode:
        return ACCEPTED
    old = v.mode
    v.mode = mode
    if mode == MODE_OFFBOARD:
        v.last_offboard_tick = v.tick
        v.set_command((0.0, 0.0, 0.0))
    else:
        v.last_offboard_tick = None
    if mode in CONTROLLED_MODES:
        v.reference_rad = (0.0, 0.0, v.measurement()[2])
        if v.armed and old not in CONTROLLED_MODES:
            v.start_controller()
    elif mode != MODE_OFFBOARD:
        v.set_command((0.0, 0.0, 0.0))
    v.text(mavlink.MAV_SEVERITY_INFO, f"Mode {MODE_NAMES[mode]}")
    return ACCEPTED


def set_interval(v: VehicleCore, message_id: float, interval_us: float) -> int:
    """MAV_CMD_SET_MESSAGE_INTERVAL: -1 off, 0 the boot rate, else the interval in µs."""
    mid = whole_number(message_id, 0, _MAX_MESSAGE_ID)
    if mid is None:
        return bad_input(v, f"SET_MESSAGE_INTERVAL: message id {message_id:g} is not 0..2^24-1")
    if mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
        return DENIED  # fixed at 1 Hz
    name = tm.STREAM_PARAMS.get(mid)
    if name is None:
        return UNSUPPORTED
    if interval_us == -1:
        rate = 0.0
    elif interval_us == 0:
        rate = v.params.spec(name).default
    elif 1e6 / tm.MAX_STREAM_HZ <= interval_us <= MAX_INTERVAL_US:  # False for NaN
        rate = 1e6 / interval_us
    else:
        return bad_input(
            v,
            f"SET_MESSAGE_INTERVAL: interval {interval_us:g} us is not -1, 0 or "
            f"{1e6 / tm.MAX_STREAM_HZ:g}..{MAX_INTERVAL_US:g}",
        )
    v.params.set(name, rate)
    v.streams[mid].set_rate(rate, v.tick * v.tick_us)
    return ACCEPTED


def get_interval(v: VehicleCore, message_id: float) -> int:
    """MAV_CMD_GET_MESSAGE_INTERVAL: answered with MESSAGE_INTERVAL."""
    mid = whole_number(message_id, 0, _MAX_MESSAGE_ID)
    if mid is None:
        return bad_input(v, f"GET_MESSAGE_INTERVAL: message id {message_id:g} is not 0..2^24-1")
    if mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
        interval = int(tm.HEARTBEAT_INTERVAL_US)
    elif mid in v.streams:
        iv = v.streams[mid].interval_us
        interval = -1 if iv is None else round(iv)
    else:
        interval = 0
    v.send(mavlink.MAVLink_message_interval_message(mid, interval))
    return ACCEPTED


def request_message(v: VehicleCore, message_id: float) -> int:
    """MAV_CMD_REQUEST_MESSAGE for the messages the vehicle can produce once."""
    mid = whole_number(message_id, 0, _MAX_MESSAGE_ID)
    if mid is None:
        return bad_input(v, f"REQUEST_MESSAGE: message id {message_id:g} is not 0..2^24-1")
    if mid == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
        v.send(tm.autopilot_version(v.sysid))
    elif mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
        v.send(tm.heartbeat(v.armed, v.mode))
    elif mid in v.streams:
        v.send(v.stream_message(mid))
    else:
        return UNSUPPORTED
    return ACCEPTED
