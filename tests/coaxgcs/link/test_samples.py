"""Telemetry decoded once: real pymavlink frames, packed and parsed, into typed samples."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from coaxgcs.wire.codec import mavlink
from coaxgcs.wire.samples import (
    Attitude,
    AttitudeTarget,
    Heartbeat,
    ServoOutput,
    Status,
    decode,
)


def _received(msg: Any, system: int = 7, component: int = 1) -> Any:
    """``msg`` as a ground station receives it: packed into a MAVLink 2 frame and parsed."""
    sender = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
    frame = msg.pack(sender)
    parser = mavlink.MAVLink(None)
    got = parser.parse_buffer(frame)
    assert got is not None and len(got) == 1
    return got[0]


def test_attitude() -> None:
    msg = _received(mavlink.MAVLink_attitude_message(12_345, 0.1, -0.2, 3.0, 0.4, -0.5, 0.6))
    s = decode(msg)
    assert isinstance(s, Attitude)
    assert s.vehicle_time_s == pytest.approx(12.345)
    # float32 on the wire
    np.testing.assert_allclose(s.angles_rad, (0.1, -0.2, 3.0), rtol=1e-6)
    np.testing.assert_allclose(s.rates_rad_s, (0.4, -0.5, 0.6), rtol=1e-6)


def test_servo_output() -> None:
    pwm = [1100 + 10 * i for i in range(16)]
    msg = _received(mavlink.MAVLink_servo_output_raw_message(2_500_000, 0, *pwm))
    s = decode(msg)
    assert isinstance(s, ServoOutput)
    assert s.vehicle_time_s == pytest.approx(2.5)
    assert s.port == 0
    assert s.pwm_us == tuple(pwm)
    assert s.channel(1) == 1100 and s.channel(16) == 1250
    with pytest.raises(ValueError, match=r"channel 17 not in 1\.\.16"):
        s.channel(17)


def test_servo_output_of_a_message_without_channels_9_to_16() -> None:
    """A message object with only servo1..8 (a MAVLink 1 era reader's, duck-typed) and one
    with some channels None decode with 0 for what is missing, as pymavlink's own do."""

    class Old:
        time_usec = 1_000_000
        port = None

        def get_type(self) -> str:
            return "SERVO_OUTPUT_RAW"

    old = Old()
    for i in range(1, 9):
        setattr(old, f"servo{i}_raw", 1000 + i)
    old.servo3_raw = None  # type: ignore[attr-defined]
    s = decode(old)
    assert isinstance(s, ServoOutput)
    assert s.pwm_us == (1001, 1002, 0, 1004, 1005, 1006, 1007, 1008, *([0] * 8))
    assert s.port == 0 and s.vehicle_time_s == 1.0


def test_attitude_target_through_the_normalizing_conversion() -> None:
    roll, pitch, yaw = 0.3, -0.2, 1.1
    unit = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat()[[3, 0, 1, 2]]
    q = [float(v) * 1.5 for v in unit]  # not unit length: must still read the same angles
    msg = _received(mavlink.MAVLink_attitude_target_message(4_000, 7, q, 0.01, -0.02, 0.03, 0.6))
    s = decode(msg)
    assert isinstance(s, AttitudeTarget)
    assert s.vehicle_time_s == pytest.approx(4.0)
    np.testing.assert_allclose(s.angles_rad, (roll, pitch, yaw), atol=1e-6)
    np.testing.assert_allclose(s.q, q, rtol=1e-6)
    np.testing.assert_allclose(s.rates_rad_s, (0.01, -0.02, 0.03), rtol=1e-6)
    assert s.thrust == pytest.approx(0.6)
    assert s.type_mask == 7


def test_attitude_target_with_a_zero_quaternion_is_no_sample() -> None:
    msg = _received(mavlink.MAVLink_attitude_target_message(4_000, 0, [0, 0, 0, 0], 0, 0, 0, 0))
    assert decode(msg) is None


@pytest.mark.parametrize("base_mode, armed", [(128 | 1, True), (1, False)])
def test_heartbeat(base_mode: int, armed: bool) -> None:
    msg = _received(
        mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_COAXIAL, mavlink.MAV_AUTOPILOT_GENERIC, base_mode, 9, 4, 3
        ),
        system=42,
        component=3,
    )
    s = decode(msg)
    assert s == Heartbeat(42, 3, mavlink.MAV_TYPE_COAXIAL, 0, base_mode, 9, 4, armed)
    assert mavlink.MAV_MODE_FLAG_SAFETY_ARMED == 128  # the flag samples.ARMED_FLAG copies


def _sys_status(voltage: int, current: int, remaining: int) -> Any:
    return _received(
        mavlink.MAVLink_sys_status_message(
            0, 0, 0, 275, voltage, current, remaining, 125, 3, 0, 0, 0, 0
        )
    )


def test_status() -> None:
    s = decode(_sys_status(12_600, 1_250, 55))
    assert isinstance(s, Status)
    assert s.battery_voltage_V == pytest.approx(12.6)
    assert s.battery_current_A == pytest.approx(12.5)
    assert s.battery_remaining_percent == 55.0
    assert s.load_percent == pytest.approx(27.5)
    assert s.drop_rate_comm_percent == pytest.approx(1.25)
    assert s.errors_comm == 3


def test_status_unknown_battery_is_none() -> None:
    s = decode(_sys_status(0xFFFF, -1, -1))
    assert isinstance(s, Status)
    assert s.battery_voltage_V is None
    assert s.battery_current_A is None
    assert s.battery_remaining_percent is None


def test_other_messages_decode_to_nothing() -> None:
    assert decode(_received(mavlink.MAVLink_system_time_message(1, 2))) is None


def test_samples_are_frozen_and_slotted() -> None:
    s = decode(_received(mavlink.MAVLink_attitude_message(1, 0, 0, 0, 0, 0, 0)))
    assert isinstance(s, Attitude)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.roll_rad = 1.0  # type: ignore[misc]
    assert not hasattr(s, "__dict__")
    assert math.isfinite(s.vehicle_time_s)
