"""Decoded MAVLink messages into the recorder's topic records (:mod:`replay.schema`).

Works on any pymavlink message object (duck-typed: ``get_type()`` and the message's fields), so
ArduPilot and PX4 telemetry records the same way as the coaxial SITL's.
"""

from __future__ import annotations

import math
from typing import Any

from replay.schema import (
    ATTITUDE,
    ATTITUDE_TARGET,
    HEARTBEAT,
    MAVLINK_RAW,
    PARAM_CHANGES,
    RATES,
    SERVO_CHANNELS,
    SERVO_OUTPUT,
    SYS_STATUS,
)

#: MAV_MODE_FLAG_SAFETY_ARMED
_ARMED_FLAG = 128

Record = tuple[str, dict[str, Any]]


def quaternion_to_euler(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad, ZYX order) of a unit quaternion, as MAVLink defines them."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sinp = max(-1.0, min(1.0, 2.0 * (w * y - z * x)))
    pitch = math.asin(sinp)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def _attitude(m: Any) -> list[Record]:
    t = m.time_boot_ms / 1000.0
    return [
        (
            ATTITUDE.topic,
            {"vehicle_time_s": t, "roll_rad": m.roll, "pitch_rad": m.pitch, "yaw_rad": m.yaw},
        ),
        (
            RATES.topic,
            {
                "vehicle_time_s": t,
                "p_rad_s": m.rollspeed,
                "q_rad_s": m.pitchspeed,
                "r_rad_s": m.yawspeed,
            },
        ),
    ]


def _servo(m: Any) -> list[Record]:
    rec: dict[str, Any] = {"vehicle_time_s": m.time_usec / 1e6, "port": m.port}
    for i in range(1, SERVO_CHANNELS + 1):
        rec[f"servo{i}_us"] = float(getattr(m, f"servo{i}_raw", 0) or 0)
    return [(SERVO_OUTPUT.topic, rec)]


def _attitude_target(m: Any) -> list[Record]:
    w, x, y, z = (float(v) for v in m.q)
    roll, pitch, yaw = quaternion_to_euler(w, x, y, z)
    return [
        (
            ATTITUDE_TARGET.topic,
            {
                "vehicle_time_s": m.time_boot_ms / 1000.0,
                "roll_rad": roll,
                "pitch_rad": pitch,
                "yaw_rad": yaw,
                "q_w": w,
                "q_x": x,
                "q_y": y,
                "q_z": z,
                "p_rad_s": m.body_roll_rate,
                "q_rad_s": m.body_pitch_rate,
                "r_rad_s": m.body_yaw_rate,
                "thrust": m.thrust,
                "type_mask": m.type_mask,
            },
        )
    ]


def _heartbeat(m: Any) -> list[Record]:
    return [
        (
            HEARTBEAT.topic,
            {
                "system_id": m.get_srcSystem(),
                "component_id": m.get_srcComponent(),
                "type": m.type,
                "autopilot": m.autopilot,
                "base_mode": m.base_mode,
                "custom_mode": m.custom_mode,
                "system_status": m.system_status,
                "armed": 1 if m.base_mode & _ARMED_FLAG else 0,
            },
        )
    ]


def _sys_status(m: Any) -> list[Record]:
    return [
        (
            SYS_STATUS.topic,
            {
                "battery_voltage_V": None
                if m.voltage_battery == 65535
                else m.voltage_battery / 1e3,
                "battery_current_A": None if m.current_battery == -1 else m.current_battery / 100,
                "battery_remaining_percent": (
                    None if m.battery_remaining == -1 else float(m.battery_remaining)
                ),
                "load_percent": m.load / 10.0,
                "drop_rate_comm_percent": m.drop_rate_comm / 100.0,
                "errors_comm": m.errors_comm,
            },
        )
    ]


_CONVERTERS = {
    "ATTITUDE": _attitude,
    "SERVO_OUTPUT_RAW": _servo,
    "ATTITUDE_TARGET": _attitude_target,
    "HEARTBEAT": _heartbeat,
    "SYS_STATUS": _sys_status,
}


def telemetry_records(msg: Any) -> list[Record]:
    """The topic records one decoded vehicle message yields (none for other message types)."""
    convert = _CONVERTERS.get(msg.get_type())
    return convert(msg) if convert is not None else []


def param_change_record(msg: Any, previous: float | None) -> Record:
    """A PARAM_VALUE as a ``/params/changes`` record."""
    return (
        PARAM_CHANGES.topic,
        {
            "name": msg.param_id,
            "value": float(msg.param_value),
            "previous_value": previous,
            "param_type": msg.param_type,
            "param_index": msg.param_index,
            "param_count": msg.param_count,
        },
    )


def raw_frame_record(direction: str, msg: Any) -> Record:
    """A frame for ``/mavlink/raw``; ``msg`` is a pymavlink message that was sent or received."""
    return (
        MAVLINK_RAW.topic,
        {
            "direction": direction,
            "msg_id": msg.get_msgId(),
            "msg_name": msg.get_type(),
            "system_id": msg.get_srcSystem(),
            "component_id": msg.get_srcComponent(),
            "seq": msg.get_seq(),
            "frame_b64": bytes(msg.get_msgbuf()),
        },
    )


def bad_frame_record(msg: Any) -> Record:
    """A frame pymavlink could not accept (BAD_DATA), kept raw for ``/mavlink/raw``."""
    data = bytes(getattr(msg, "data", b"") or b"")
    v2 = len(data) >= 10 and data[0] == 0xFD
    return (
        MAVLINK_RAW.topic,
        {
            "direction": "rx_bad",
            "msg_id": int.from_bytes(data[7:10], "little") if v2 else -1,
            "msg_name": f"BAD_DATA: {getattr(msg, 'reason', '')}"[:120],
            "system_id": data[5] if v2 else 0,
            "component_id": data[6] if v2 else 0,
            "seq": data[4] if v2 else 0,
            "frame_b64": data,
        },
    )
