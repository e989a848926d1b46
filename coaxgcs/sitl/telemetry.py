"""Telemetry of the SITL: the stream table, the rate scheduler and the message builders.

Streams are scheduled in simulated time: each has an interval and a due time in µs; a message
is sent at the first physics step at or after its due time, and the next due time is the
previous one plus the interval, so the average rate is exact even when the interval is not a
whole number of physics steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from coaxgcs.wire.codec import mavlink, quaternion_from_euler
from controller.angles import wrap_pi

#: Streamed message id -> the parameter holding its rate in Hz.
STREAM_PARAMS: dict[int, str] = {
    mavlink.MAVLINK_MSG_ID_ATTITUDE: "SR_ATTITUDE",
    mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: "SR_SERVO",
    mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET: "SR_ATT_TARGET",
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: "SR_SYS_STATUS",
    mavlink.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY: "SR_CTRL",
}
HEARTBEAT_INTERVAL_US = 1_000_000.0
#: The highest rate a stream may be set to (interval 2 ms).
MAX_STREAM_HZ = 500.0

#: DEBUG_FLOAT_ARRAY name and layout of the on-board controller's internals.
CTRL_ARRAY_NAME = "ESOMPC"
CTRL_ARRAY_ID = 1
CTRL_ARRAY_LAYOUT: tuple[tuple[str, int], ...] = (
    ("d_hat_rad_s2", 3),
    ("solve_time_s", 1),
    ("u_Nm", 3),
    ("ok", 1),
    ("x_s", 6),
    ("u_s_Nm", 3),
    ("y_s_rad", 3),
    ("x_pred", 6),
    ("reference_rad", 3),
    ("ctrl_rev", 1),
    ("fallbacks", 1),
    ("mode", 1),
)


@dataclass
class Stream:
    """One periodic message: interval (None = off) and next due time, both in µs."""

    interval_us: float | None
    due_us: float = 0.0

    def set_rate(self, rate_hz: float, now_us: float) -> None:
        """Change the rate (0 = off); the next message is due one new interval from now.

        Asking again for the rate a stream already has leaves its schedule alone: a ground
        station re-sends SET_MESSAGE_INTERVAL when an ACK is late or another client changed the
        rates, and restarting the phase then put a 16 ms gap into a 100 Hz ATTITUDE stream.
        """
        interval_us = 1e6 / rate_hz if rate_hz > 0 else None
        if interval_us is not None and interval_us == self.interval_us:
            return
        self.interval_us = interval_us
        if self.interval_us is not None:
            self.due_us = now_us + self.interval_us

    def due_tick(self, tick_us: float) -> int | None:
        """The physics step at which the next message is due (None when off)."""
        if self.interval_us is None:
            return None
        return math.ceil(self.due_us / tick_us - 1e-9)

    def fire(self, now_us: float) -> None:
        """A message went out at ``now_us``: schedule the next (skipping missed slots)."""
        if self.interval_us is None:
            return
        self.due_us += self.interval_us
        if self.due_us <= now_us - 10 * self.interval_us:
            self.due_us = now_us + self.interval_us


def _u16(v: int) -> int:
    return int(v) & 0xFFFF


def heartbeat(armed: bool, custom_mode: int) -> mavlink.MAVLink_heartbeat_message:
    """HEARTBEAT of a coaxial vehicle: armed flag in base_mode, mode in custom_mode."""
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
    if armed:
        base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    state = mavlink.MAV_STATE_ACTIVE if armed else mavlink.MAV_STATE_STANDBY
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_COAXIAL, mavlink.MAV_AUTOPILOT_GENERIC, base, custom_mode, state, 3
    )


def attitude(time_boot_ms: int, m: tuple[float, ...]) -> mavlink.MAVLink_attitude_message:
    """ATTITUDE from a measurement ``(phi, theta, psi, p, q, r)``; roll and yaw wrapped to ±pi
    (the plant integrates them without bound)."""
    return mavlink.MAVLink_attitude_message(
        time_boot_ms, wrap_pi(m[0]), m[1], wrap_pi(m[2]), m[3], m[4], m[5]
    )


def servo_output_raw(
    time_usec: int, pwm_us: tuple[float, float, float]
) -> mavlink.MAVLink_servo_output_raw_message:
    """SERVO_OUTPUT_RAW: servo1..3 = roll, pitch, yaw PWM in µs; the rest unused (0)."""
    return mavlink.MAVLink_servo_output_raw_message(
        time_usec & 0xFFFFFFFF,
        0,
        round(pwm_us[0]),
        round(pwm_us[1]),
        round(pwm_us[2]),
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
    )


def attitude_target(
    time_boot_ms: int, reference_rad: tuple[float, float, float], rates: tuple[float, float, float]
) -> mavlink.MAVLink_attitude_target_message:
    """ATTITUDE_TARGET: the reference the on-board controller tracks, rates of its plan."""
    q = quaternion_from_euler(*reference_rad)
    mask = mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE
    return mavlink.MAVLink_attitude_target_message(
        time_boot_ms, mask, q, rates[0], rates[1], rates[2], 0.0
    )


def sys_status(
    armed: bool,
    load_permille: int,
    bad_frames: int,
    drop_rate_cpct: int,
    counts: tuple[int, int, int, int],
) -> mavlink.MAVLink_sys_status_message:
    """SYS_STATUS; the error counters carry the SITL's counts (README, "MAVLink contract")."""
    sensors = (
        mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
        | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
        | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
        | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    )
    enabled = sensors if armed else sensors & ~mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    return mavlink.MAVLink_sys_status_message(
        sensors,
        enabled,
        sensors,
        min(1000, max(0, load_permille)),
        0xFFFF,
        -1,
        -1,
        min(10000, drop_rate_cpct),
        _u16(bad_frames),
        _u16(counts[0]),
        _u16(counts[1]),
        _u16(counts[2]),
        _u16(counts[3]),
    )


def controller_internals(
    time_usec: int, values: list[float]
) -> mavlink.MAVLink_debug_float_array_message:
    """DEBUG_FLOAT_ARRAY ``ESOMPC`` in the layout of :data:`CTRL_ARRAY_LAYOUT` (NaN padded)."""
    data = [float(v) for v in values] + [math.nan] * (58 - len(values))
    return mavlink.MAVLink_debug_float_array_message(
        time_usec, CTRL_ARRAY_NAME.encode(), CTRL_ARRAY_ID, data[:58]
    )


def statustext(severity: int, text: str, chunk_id: int) -> list[mavlink.MAVLink_statustext_message]:
    """STATUSTEXT, split into 50-byte chunks (MAVLink 2 ``id``/``chunk_seq``) when longer."""
    raw = text.encode("ascii", "replace")
    if len(raw) <= 50:
        return [mavlink.MAVLink_statustext_message(severity, raw, 0, 0)]
    chunks = [raw[i : i + 50] for i in range(0, len(raw), 50)]
    return [
        mavlink.MAVLink_statustext_message(severity, c, chunk_id, i) for i, c in enumerate(chunks)
    ]


def command_ack(
    command: int, result: int, target_system: int, target_component: int
) -> mavlink.MAVLink_command_ack_message:
    """COMMAND_ACK addressed to the sender."""
    return mavlink.MAVLink_command_ack_message(
        command, result, 0, 0, target_system, target_component
    )


def param_value(
    name: str, value: float, is_int: bool, count: int, index: int
) -> mavlink.MAVLink_param_value_message:
    """PARAM_VALUE; integers in C-cast encoding (the float value of the integer)."""
    ptype = mavlink.MAV_PARAM_TYPE_INT32 if is_int else mavlink.MAV_PARAM_TYPE_REAL32
    return mavlink.MAVLink_param_value_message(name.encode(), value, ptype, count, index)


#: MAV_PROTOCOL_CAPABILITY_SET_ACTUATOR_TARGET (1024): deprecated in common.xml, so pymavlink
#: 2.4.50 only knows the bit as RESERVED3; naming the old constant raised AttributeError on
#: every MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES (found by the fuzz test).
_CAPABILITY_SET_ACTUATOR_TARGET = 1024


def autopilot_version(sysid: int) -> mavlink.MAVLink_autopilot_version_message:
    """AUTOPILOT_VERSION with the capabilities the SITL has."""
    caps = (
        mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        | _CAPABILITY_SET_ACTUATOR_TARGET
        | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    )
    return mavlink.MAVLink_autopilot_version_message(
        caps, 0x00010000, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, sysid, [0] * 18
    )
