"""The recorder's topic records come from the typed samples of :mod:`coaxgcs.wire.samples`.

Messages are real pymavlink message objects. For a unit quaternion the recorded target angles
are those the recorder wrote before it converted through the one normalizing function (the
formula it had is kept here as the reference); a quaternion that names no attitude is recorded
raw with null angles, not dropped.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from coaxgcs.recorder import Recorder
from coaxgcs.recorder.repair import read_messages
from coaxgcs.recorder.topics import telemetry_records
from coaxgcs.wire.codec import mavlink
from replay.schema import ATTITUDE_TARGET, HEARTBEAT, RATES, SERVO_OUTPUT, SYS_STATUS, TOPICS


def _unnormalized_euler(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """The recorder's former conversion (it did not normalize): the reference for unit q."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def _unit_q(roll: float, pitch: float, yaw: float) -> list[float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]


def _target(q: list[float]) -> mavlink.MAVLink_attitude_target_message:
    return mavlink.MAVLink_attitude_target_message(12_345, 7, q, 0.1, -0.2, 0.3, 0.55)


@pytest.mark.parametrize(
    "angles", [(0.0, 0.0, 0.0), (0.1745, 0.0, 0.0), (-0.3, 0.2, 1.0), (0.5, -1.2, -2.9)]
)
def test_unit_quaternion_targets_record_the_same_values_as_before(
    angles: tuple[float, float, float],
) -> None:
    q = _unit_q(*angles)
    [(topic, rec)] = telemetry_records(_target(q))
    assert topic == ATTITUDE_TARGET.topic
    before = _unnormalized_euler(*q)
    for name, old in zip(("roll_rad", "pitch_rad", "yaw_rad"), before, strict=True):
        assert rec[name] == pytest.approx(old, abs=1e-12), name  # float rounding only
    assert [rec["q_w"], rec["q_x"], rec["q_y"], rec["q_z"]] == q  # the raw quaternion as sent
    assert (rec["p_rad_s"], rec["q_rad_s"], rec["r_rad_s"]) == (0.1, -0.2, 0.3)
    assert (rec["vehicle_time_s"], rec["thrust"], rec["type_mask"]) == (12.345, 0.55, 7)
    assert set(rec) == set(ATTITUDE_TARGET.fields)


def test_a_scaled_quaternion_is_normalized_where_the_old_conversion_was_wrong() -> None:
    q = [2.0 * v for v in _unit_q(0.3, 0.0, 0.0)]
    [(_, rec)] = telemetry_records(_target(q))
    assert rec["roll_rad"] == pytest.approx(0.3, abs=1e-12)
    assert abs(_unnormalized_euler(*q)[0] - 0.3) > 0.1  # what the recorder wrote before


def test_a_zero_quaternion_is_recorded_raw_with_null_angles(tmp_path: Path) -> None:
    msg = _target([0.0, 0.0, 0.0, 0.0])
    [(topic, rec)] = telemetry_records(msg)
    assert topic == ATTITUDE_TARGET.topic
    assert (rec["roll_rad"], rec["pitch_rad"], rec["yaw_rad"]) == (None, None, None)
    assert (rec["q_w"], rec["q_x"], rec["q_y"], rec["q_z"]) == (0.0, 0.0, 0.0, 0.0)
    assert (rec["p_rad_s"], rec["thrust"], rec["type_mask"]) == (0.1, 0.55, 7)
    path = tmp_path / "t.mcap"
    with Recorder(path) as recorder:
        for spec in TOPICS.values():
            recorder.register_topic(spec)
        assert recorder.write(topic, 1_000, rec)
    [back] = [d for _, _, d in read_messages(path, ATTITUDE_TARGET.topic)]
    assert back["roll_rad"] is None and back["q_w"] == 0.0 and back["r_rad_s"] == 0.3


def test_the_other_messages_record_their_samples() -> None:
    att = mavlink.MAVLink_attitude_message(2_000, 0.1, -0.2, 0.3, 0.4, -0.5, 0.6)
    (_, a), (rates_topic, r) = telemetry_records(att)
    assert a == {"vehicle_time_s": 2.0, "roll_rad": 0.1, "pitch_rad": -0.2, "yaw_rad": 0.3}
    assert rates_topic == RATES.topic
    assert r == {"vehicle_time_s": 2.0, "p_rad_s": 0.4, "q_rad_s": -0.5, "r_rad_s": 0.6}
    servo = mavlink.MAVLink_servo_output_raw_message(3_000_000, 0, *range(1500, 1508))
    [(topic, s)] = telemetry_records(servo)
    assert topic == SERVO_OUTPUT.topic and s["vehicle_time_s"] == 3.0 and s["port"] == 0
    assert [s[f"servo{i}_us"] for i in range(1, 9)] == [float(v) for v in range(1500, 1508)]
    assert s["servo9_us"] == 0.0 and isinstance(s["servo1_us"], float)
    hb = mavlink.MAVLink_heartbeat_message(2, 3, 128 | 1, 4, 4, 3)
    hb._header = mavlink.MAVLink_header(0, srcSystem=1, srcComponent=1)
    [(topic, h)] = telemetry_records(hb)
    assert topic == HEARTBEAT.topic and h["armed"] == 1 and h["custom_mode"] == 4
    assert (h["system_id"], h["component_id"], h["base_mode"]) == (1, 1, 129)
    st = mavlink.MAVLink_sys_status_message(0, 0, 0, 250, 65535, -1, -1, 120, 3, 0, 0, 0, 0)
    [(topic, v)] = telemetry_records(st)
    assert topic == SYS_STATUS.topic
    assert v["battery_voltage_V"] is None and v["battery_current_A"] is None
    assert v["battery_remaining_percent"] is None and v["load_percent"] == 25.0
    assert v["drop_rate_comm_percent"] == 1.2 and v["errors_comm"] == 3
    assert telemetry_records(mavlink.MAVLink_system_time_message(0, 0)) == []
