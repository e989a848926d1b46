"""Vehicle telemetry decoded once, into typed samples in SI units.

One received MAVLink message becomes at most one frozen sample (:func:`decode`): the recorder,
the session and the console read the same numbers, converted in one place (milliseconds and
microseconds to seconds, the target quaternion to Euler angles, the armed flag out of
``base_mode``, SYS_STATUS's "unknown" sentinels to None).

The message is taken duck-typed (``get_type()`` and its fields, as pymavlink decodes them), not
through the codec: any pymavlink message object decodes the same, whichever connection or log
reader produced it, and this module needs nothing of pymavlink itself.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from controller.quaternion import euler_from_quaternion

__all__ = [
    "ARMED_FLAG",
    "SERVO_CHANNELS",
    "Attitude",
    "AttitudeTarget",
    "Heartbeat",
    "Sample",
    "ServoOutput",
    "Status",
    "decode",
]

#: MAV_MODE_FLAG_SAFETY_ARMED in HEARTBEAT ``base_mode``.
ARMED_FLAG = 128
#: SERVO_OUTPUT_RAW carries servo1_raw .. servo16_raw (9..16 are MAVLink 2 extensions).
SERVO_CHANNELS = 16


@dataclass(frozen=True, slots=True)
class Attitude:
    """ATTITUDE: Euler angles (rad) and body rates (rad/s) at the vehicle's time (s since boot)."""

    vehicle_time_s: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    p_rad_s: float
    q_rad_s: float
    r_rad_s: float

    @property
    def angles_rad(self) -> tuple[float, float, float]:
        """``(roll, pitch, yaw)`` in rad."""
        return (self.roll_rad, self.pitch_rad, self.yaw_rad)

    @property
    def rates_rad_s(self) -> tuple[float, float, float]:
        """``(p, q, r)`` body rates in rad/s."""
        return (self.p_rad_s, self.q_rad_s, self.r_rad_s)


@dataclass(frozen=True, slots=True)
class ServoOutput:
    """SERVO_OUTPUT_RAW: pulse widths (µs) of channels 1..16 (0: unused) at the vehicle's time.

    ``vehicle_time_s`` comes from ``time_usec`` (µs since boot). ``port`` tells groups of 16
    outputs apart (0 for the first).
    """

    vehicle_time_s: float
    port: int
    pwm_us: tuple[int, ...]

    def channel(self, n: int) -> int:
        """The pulse width (µs) of output channel ``n`` (1-based, as MAVLink numbers them)."""
        if not 1 <= n <= len(self.pwm_us):
            raise ValueError(f"SERVO_OUTPUT_RAW: channel {n} not in 1..{len(self.pwm_us)}")
        return self.pwm_us[n - 1]


@dataclass(frozen=True, slots=True)
class AttitudeTarget:
    """ATTITUDE_TARGET: the attitude the vehicle is steering to, its quaternion as Euler angles.

    ``q`` is kept as sent (``[w, x, y, z]``); ``roll_rad``/``pitch_rad``/``yaw_rad`` come from
    it, normalized, through :func:`controller.quaternion.euler_from_quaternion`.
    """

    vehicle_time_s: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    q: tuple[float, float, float, float]
    p_rad_s: float
    q_rad_s: float
    r_rad_s: float
    thrust: float
    type_mask: int

    @property
    def angles_rad(self) -> tuple[float, float, float]:
        """``(roll, pitch, yaw)`` in rad."""
        return (self.roll_rad, self.pitch_rad, self.yaw_rad)

    @property
    def rates_rad_s(self) -> tuple[float, float, float]:
        """``(p, q, r)`` body-rate targets in rad/s."""
        return (self.p_rad_s, self.q_rad_s, self.r_rad_s)


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """HEARTBEAT: who the sender is and its mode; ``armed`` is ``base_mode``'s safety-armed bit."""

    system_id: int
    component_id: int
    type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int
    armed: bool


@dataclass(frozen=True, slots=True)
class Status:
    """SYS_STATUS, the fields used: battery (None where the vehicle says "unknown"), load, link.

    MAVLink's sentinels: ``voltage_battery`` UINT16_MAX, ``current_battery`` -1 and
    ``battery_remaining`` -1 mean "not measured".
    """

    battery_voltage_V: float | None
    battery_current_A: float | None
    battery_remaining_percent: float | None
    load_percent: float
    drop_rate_comm_percent: float
    errors_comm: int


Sample = Attitude | ServoOutput | AttitudeTarget | Heartbeat | Status


def _attitude(m: Any) -> Attitude:
    return Attitude(
        m.time_boot_ms / 1000.0,
        float(m.roll),
        float(m.pitch),
        float(m.yaw),
        float(m.rollspeed),
        float(m.pitchspeed),
        float(m.yawspeed),
    )


_SERVO_FIELDS = tuple(f"servo{i}_raw" for i in range(1, SERVO_CHANNELS + 1))
_servo_fields = operator.attrgetter(*_SERVO_FIELDS)


def _servo_output(m: Any) -> ServoOutput:
    # One attrgetter and a list, not a generator of getattr: this runs for every frame of a
    # 250 Hz stream on the link thread (24 -> 8 us). A MAVLink 1 frame has no servo9..16:
    # pymavlink leaves them 0 or absent.
    try:
        raw = _servo_fields(m)
    except AttributeError:
        raw = tuple(getattr(m, name, 0) for name in _SERVO_FIELDS)
    pwm = tuple([int(v) if v else 0 for v in raw])
    return ServoOutput(m.time_usec / 1e6, int(getattr(m, "port", 0) or 0), pwm)


def _attitude_target(m: Any) -> AttitudeTarget | None:
    w, x, y, z = (float(v) for v in m.q)
    roll, pitch, yaw = (float(v) for v in euler_from_quaternion((w, x, y, z)))
    if not math.isfinite(roll):
        return None  # a zero or non-finite quaternion names no attitude
    return AttitudeTarget(
        m.time_boot_ms / 1000.0,
        roll,
        pitch,
        yaw,
        (w, x, y, z),
        float(m.body_roll_rate),
        float(m.body_pitch_rate),
        float(m.body_yaw_rate),
        float(m.thrust),
        int(m.type_mask),
    )


def _heartbeat(m: Any) -> Heartbeat:
    base_mode = int(m.base_mode)
    return Heartbeat(
        int(m.get_srcSystem()),
        int(m.get_srcComponent()),
        int(m.type),
        int(m.autopilot),
        base_mode,
        int(m.custom_mode),
        int(m.system_status),
        bool(base_mode & ARMED_FLAG),
    )


def _status(m: Any) -> Status:
    return Status(
        None if m.voltage_battery == 0xFFFF else m.voltage_battery / 1e3,
        None if m.current_battery == -1 else m.current_battery / 100.0,
        None if m.battery_remaining == -1 else float(m.battery_remaining),
        m.load / 10.0,
        m.drop_rate_comm / 100.0,
        int(m.errors_comm),
    )


_DECODERS: dict[str, Callable[[Any], Sample | None]] = {
    "ATTITUDE": _attitude,
    "SERVO_OUTPUT_RAW": _servo_output,
    "ATTITUDE_TARGET": _attitude_target,
    "HEARTBEAT": _heartbeat,
    "SYS_STATUS": _status,
}


def vehicle_time_s(msg: Any) -> float | None:
    """When the vehicle sent ``msg``, on its own clock, where the message says (None where it
    does not): ``time_boot_ms``, or SERVO_OUTPUT_RAW's ``time_usec`` as :func:`decode` reads
    them (a 32-bit count of µs, which wraps after 71 minutes). Cheaper than :func:`decode`
    for a caller that needs only the time (the link's rate meter, on every message)."""
    ms = getattr(msg, "time_boot_ms", None)
    if isinstance(ms, int):
        return ms / 1000.0
    if msg.get_type() == "SERVO_OUTPUT_RAW":
        return float(msg.time_usec) / 1e6
    return None


def decode(msg: Any) -> Sample | None:
    """The typed sample of one received message; None for another message type, and for an
    ATTITUDE_TARGET whose quaternion is zero or not finite (it names no attitude).
    """
    decoder = _DECODERS.get(msg.get_type())
    return None if decoder is None else decoder(msg)
