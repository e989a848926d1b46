"""Received MAVLink messages into the recorder's topic records (:mod:`replay.schema`).

The numbers come from the typed samples of :mod:`coaxgcs.wire.samples`, the one place telemetry
is decoded (and the target quaternion turned into Euler angles, normalized, by
:func:`controller.quaternion.euler_from_quaternion`), so the log holds what the session and the
console saw. Messages are taken duck-typed (``get_type()`` and the message's fields), so ArduPilot
and PX4 telemetry records the same way as the coaxial SITL's.
"""

from __future__ import annotations

import math
from typing import Any

from coaxgcs.wire.samples import (
    SERVO_CHANNELS,
    Attitude,
    AttitudeTarget,
    Heartbeat,
    Sample,
    ServoOutput,
    Status,
    decode,
)
from replay.schema import (
    ATTITUDE,
    ATTITUDE_TARGET,
    HEARTBEAT,
    MAVLINK_RAW,
    PARAM_CHANGES,
    RATES,
    SERVO_OUTPUT,
    SYS_STATUS,
)

Record = tuple[str, dict[str, Any]]


def _attitude(s: Attitude) -> list[Record]:
    t = s.vehicle_time_s
    return [
        (
            ATTITUDE.topic,
            {"vehicle_time_s": t, "roll_rad": s.roll_rad, "pitch_rad": s.pitch_rad,
             "yaw_rad": s.yaw_rad},
        ),
        (
            RATES.topic,
            {"vehicle_time_s": t, "p_rad_s": s.p_rad_s, "q_rad_s": s.q_rad_s,
             "r_rad_s": s.r_rad_s},
        ),
    ]  # fmt: skip


def _servo(s: ServoOutput) -> list[Record]:
    rec: dict[str, Any] = {"vehicle_time_s": s.vehicle_time_s, "port": s.port}
    for i in range(1, SERVO_CHANNELS + 1):
        rec[f"servo{i}_us"] = float(s.channel(i))
    return [(SERVO_OUTPUT.topic, rec)]


def _target_record(
    vehicle_time_s: float,
    angles: tuple[float | None, float | None, float | None],
    q: tuple[float | None, ...],
    rates: tuple[float, float, float],
    thrust: float,
    type_mask: int,
) -> Record:
    return (
        ATTITUDE_TARGET.topic,
        {
            "vehicle_time_s": vehicle_time_s,
            "roll_rad": angles[0],
            "pitch_rad": angles[1],
            "yaw_rad": angles[2],
            "q_w": q[0],
            "q_x": q[1],
            "q_y": q[2],
            "q_z": q[3],
            "p_rad_s": rates[0],
            "q_rad_s": rates[1],
            "r_rad_s": rates[2],
            "thrust": thrust,
            "type_mask": type_mask,
        },
    )


def _attitude_target(s: AttitudeTarget) -> list[Record]:
    return [
        _target_record(s.vehicle_time_s, s.angles_rad, s.q, s.rates_rad_s, s.thrust, s.type_mask)
    ]


def _unreadable_target(m: Any) -> list[Record]:
    """An ATTITUDE_TARGET whose quaternion names no attitude (zero or not finite): kept as sent,
    with null angles (JSON has no NaN), so the log loses nothing."""
    q = tuple(float(v) if math.isfinite(float(v)) else None for v in m.q)
    rates = (float(m.body_roll_rate), float(m.body_pitch_rate), float(m.body_yaw_rate))
    return [
        _target_record(
            m.time_boot_ms / 1000.0, (None, None, None), q, rates, float(m.thrust),
            int(m.type_mask),
        )
    ]  # fmt: skip


def _heartbeat(s: Heartbeat) -> list[Record]:
    return [
        (
            HEARTBEAT.topic,
            {
                "system_id": s.system_id,
                "component_id": s.component_id,
                "type": s.type,
                "autopilot": s.autopilot,
                "base_mode": s.base_mode,
                "custom_mode": s.custom_mode,
                "system_status": s.system_status,
                "armed": 1 if s.armed else 0,
            },
        )
    ]


def _status(s: Status) -> list[Record]:
    return [
        (
            SYS_STATUS.topic,
            {
                "battery_voltage_V": s.battery_voltage_V,
                "battery_current_A": s.battery_current_A,
                "battery_remaining_percent": s.battery_remaining_percent,
                "load_percent": s.load_percent,
                "drop_rate_comm_percent": s.drop_rate_comm_percent,
                "errors_comm": s.errors_comm,
            },
        )
    ]


def sample_records(sample: Sample) -> list[Record]:
    """The topic records of one decoded sample (ATTITUDE gives attitude and rates)."""
    if isinstance(sample, Attitude):
        return _attitude(sample)
    if isinstance(sample, ServoOutput):
        return _servo(sample)
    if isinstance(sample, AttitudeTarget):
        return _attitude_target(sample)
    if isinstance(sample, Heartbeat):
        return _heartbeat(sample)
    return _status(sample)


def telemetry_records(msg: Any, sample: Sample | None = None) -> list[Record]:
    """The topic records one received vehicle message yields (none for other message types).

    ``sample`` is ``decode(msg)`` when the caller has decoded it already (decoded once).
    """
    decoded = decode(msg) if sample is None else sample
    if decoded is not None:
        return sample_records(decoded)
    if msg.get_type() == "ATTITUDE_TARGET":
        return _unreadable_target(msg)
    return []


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
    """A frame for ``/mavlink/raw``; ``msg`` is a pymavlink message that was sent or received.

    Sender and sequence come from the frame's own header (:func:`codec.message_header`), so a
    message outside the dialect (pymavlink's ``UNKNOWN_<id>``, whose own fields read 0) keeps
    them too; the message's fields where the frame has no readable header."""
    from coaxgcs.wire.codec import message_header

    header = message_header(msg)
    return (
        MAVLINK_RAW.topic,
        {
            "direction": direction,
            "msg_id": msg.get_msgId(),
            "msg_name": msg.get_type(),
            "system_id": header.system if header is not None else msg.get_srcSystem(),
            "component_id": header.component if header is not None else msg.get_srcComponent(),
            "seq": header.seq if header is not None else msg.get_seq(),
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
