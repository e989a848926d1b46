"""Arming, on-board attitude control, off-board torques and the failsafe, over loopback UDP."""

from __future__ import annotations

import time
from collections.abc import Callable
from statistics import mean
from typing import Any

import pytest

from coaxgcs.sitl.launcher import SitlProcess
from coaxgcs.wire.codec import euler_from_quaternion, mavlink
from tests.coaxgcs.sitl.helpers import (
    apply_controller,
    arm,
    collect,
    connect,
    disarm,
    of_type,
    quiet_streams,
    send_attitude_target,
    send_torques,
    set_mode,
    set_param,
    wait_for,
)

pytestmark = pytest.mark.slow

StartSitl = Callable[..., SitlProcess]
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED


def _texts(msgs: list[Any]) -> list[str]:
    return [m.text for m in of_type(msgs, "STATUSTEXT")]


def test_arm_disarm_and_prearm_refusals(start_sitl: StartSitl) -> None:
    conn = connect(start_sitl(speedup=5))
    # attitude not level: a roll sensor bias of 0.2 rad is beyond ARM_LEVEL_DEG = 5
    assert set_param(conn, "SIM_BIAS_R", 0.2).param_value == pytest.approx(0.2)
    arm_cmd = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
    conn.mav.command_long_send(
        conn.target_system, conn.target_component, arm_cmd, 0, 1, 0, 0, 0, 0, 0, 0
    )
    text = wait_for(conn, lambda m: m.get_type() == "STATUSTEXT")
    assert text.text.startswith("PreArm: roll")
    ack = wait_for(conn, lambda m: m.get_type() == "COMMAND_ACK")
    assert ack.result == REJECTED
    set_param(conn, "SIM_BIAS_R", 0.0)
    # a staged, not applied controller parameter also blocks arming
    set_param(conn, "MPC_Q1", 50.0)
    assert arm(conn) == REJECTED
    apply_controller(conn)
    assert arm(conn) == ACCEPTED
    hb = wait_for(conn, lambda m: m.get_type() == "HEARTBEAT" and m.base_mode & 128)
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert disarm(conn) == ACCEPTED
    wait_for(conn, lambda m: m.get_type() == "HEARTBEAT" and not m.base_mode & 128)
    servo = wait_for(conn, lambda m: m.get_type() == "SERVO_OUTPUT_RAW")
    assert (servo.servo1_raw, servo.servo2_raw, servo.servo3_raw) == (1540, 1540, 1540)


def _step_response(conn: Any, roll: float, seconds: float) -> list[tuple[float, float]]:
    """Roll after the reference step, timed from the instant the vehicle took the reference
    (its ATTITUDE_TARGET), so a test process that is slow to send does not shift the clock."""
    assert arm(conn) == ACCEPTED
    send_attitude_target(conn, roll)
    t_step: float | None = None
    att: list[tuple[float, float]] = []
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        m = conn.recv_match(blocking=True, timeout=0.2)
        if m is None:
            continue
        t = m.time_boot_ms / 1000.0 if hasattr(m, "time_boot_ms") else None
        if t_step is None and m.get_type() == "ATTITUDE_TARGET":
            if abs(euler_from_quaternion(m.q)[0] - roll) < 1e-3:
                t_step = t
        elif t_step is not None and m.get_type() == "ATTITUDE" and t is not None:
            if t >= t_step:
                att.append((t - t_step, m.roll))
            if t - t_step >= seconds:
                break
    assert att and att[-1][0] >= seconds, "the step response was not received"
    assert disarm(conn) == ACCEPTED
    return att


def _at(resp: list[tuple[float, float]], t: float) -> float:
    return min(resp, key=lambda p: abs(p[0] - t))[1]


def test_onboard_roll_step_settles_without_offset_under_constant_disturbance(
    start_sitl: StartSitl,
) -> None:
    conn = connect(start_sitl(speedup=0))
    quiet_streams(conn, target_hz=50.0)
    set_param(conn, "DIST_MODE", 2)
    set_param(conn, "DIST_ROLL", 3.0)  # rad/s²: 0.23 N·m of steady push on roll
    resp = _step_response(conn, 0.2, 9.0)
    tail = [r for t, r in resp if t >= 8.0]
    assert len(tail) > 25  # 50 Hz over the last second
    assert abs(mean(tail) - 0.2) < 0.005  # no steady offset
    assert max(abs(r - 0.2) for r in tail) < 0.01  # settled
    assert max(r for _, r in resp) < 0.2 * 1.15  # no large overshoot


def test_mpc_weight_change_by_param_set_changes_the_step_response(start_sitl: StartSitl) -> None:
    conn = connect(start_sitl(speedup=0, extra_args=["--config", "configs/sitl.toml"]))
    quiet_streams(conn, target_hz=50.0)
    base = _step_response(conn, 0.2, 2.5)
    assert set_param(conn, "MPC_R1", 20.0).param_value == pytest.approx(20.0)
    echo = apply_controller(conn)
    assert echo.param_value >= 1
    slow = _step_response(conn, 0.2, 2.5)
    # 100x the roll input weight: clearly slower (default reaches ~0.17 rad at 2 s)
    assert _at(base, 2.0) > 0.14
    assert _at(slow, 2.0) < _at(base, 2.0) - 0.05


def test_offboard_torques_are_mapped_to_pwm(start_sitl: StartSitl) -> None:
    conn = connect(start_sitl(speedup=1))
    set_param(conn, "SR_SERVO", 200)
    # One command per collect() of 20 ms: a descheduled test process (seen: 90 ms) would leave
    # a gap longer than the 100 ms default; this test is about the PWM mapping.
    set_param(conn, "FS_OFFB_TO_MS", 1000)
    assert set_mode(conn, 2) == ACCEPTED
    assert arm(conn) == ACCEPTED
    # torque = control * AF_TLIM (4, 4, 2 N·m); pwm = 1540 + us_per_Nm (100, 100, 200) * torque
    want = (
        round(1540 + 100 * 0.25 * 4.0),
        round(1540 - 100 * 0.5 * 4.0),
        round(1540 + 200 * 0.1 * 2.0),
    )
    servo = None
    for _ in range(40):
        send_torques(conn, 0.25, -0.5, 0.1)
        msgs = collect(conn, 0.02)
        outs = of_type(msgs, "SERVO_OUTPUT_RAW")
        if outs and (outs[-1].servo1_raw, outs[-1].servo2_raw, outs[-1].servo3_raw) == want:
            servo = outs[-1]
            break
    assert servo is not None, "PWM never matched the mapped torques"
    # the torque acts: positive roll torque rolls the airframe positive
    att = [m for m in msgs if m.get_type() == "ATTITUDE"]
    assert att[-1].rollspeed > 0.0


def test_offboard_timeout_falls_back_to_level_hold(start_sitl: StartSitl) -> None:
    """Silence after the last command -> HOLD within timeout + one control period (vehicle time).

    The timeout is 300 ms rather than the 100 ms default so that a test process descheduled
    between two commands (seen: 90 ms on a loaded machine) does not trip it early.
    """
    conn = connect(start_sitl(speedup=1))
    set_param(conn, "SR_SERVO", 500)  # 2 ms resolution on when the last command took effect
    assert set_param(conn, "FS_OFFB_TO_MS", 300).param_value == 300
    assert set_mode(conn, 2) == ACCEPTED
    assert arm(conn) == ACCEPTED
    for _attempt in range(3):
        warm: list[Any] = []
        for k in range(15):
            send_torques(conn, 0.05 if k % 2 else -0.05)
            warm += collect(conn, 0.02)
        if not any(t.startswith("Failsafe") for t in _texts(warm)):
            break
        # This process was descheduled for 300 ms between two commands: not the subject here.
        assert set_mode(conn, 2) == ACCEPTED
    else:
        pytest.fail("three warm-ups in a row tripped the failsafe: this process never kept up")
    send_torques(conn, 0.3)  # the last command, unique PWM 1540 + 100 * 1.2 = 1660
    msgs = collect(conn, 0.7)
    servo = of_type(msgs, "SERVO_OUTPUT_RAW")
    applied = [s.time_usec for s in servo if s.servo1_raw == 1660]
    assert applied, "the last command never showed in SERVO_OUTPUT_RAW"
    t_last = applied[0] / 1e6
    after = [
        s.time_usec / 1e6 for s in servo if s.time_usec / 1e6 > t_last and s.servo1_raw != 1660
    ]
    assert after, "the output never left the last command"
    t_fs = after[0]
    # the command took effect within 2 ms before t_last; one control period is 10 ms
    assert 0.300 - 0.003 <= t_fs - t_last <= 0.300 + 0.010, t_fs - t_last
    assert any(t.startswith("Failsafe: no offboard command for 300 ms") for t in _texts(msgs))
    hb = wait_for(conn, lambda m: m.get_type() == "HEARTBEAT")
    assert hb.custom_mode == 3  # HOLD
    status = wait_for(conn, lambda m: m.get_type() == "SYS_STATUS")
    assert status.errors_count3 == 1  # counted


def test_nan_offboard_command_triggers_the_failsafe(start_sitl: StartSitl) -> None:
    conn = connect(start_sitl(speedup=2))
    # The subject is the NaN: a 100 ms silence after arming (50 ms of wall time at 2x) must not
    # trip the other failsafe first on a loaded machine.
    assert set_param(conn, "FS_OFFB_TO_MS", 5000).param_value == 5000
    assert set_mode(conn, 2) == ACCEPTED
    assert arm(conn) == ACCEPTED
    send_torques(conn, float("nan"))
    text = wait_for(conn, lambda m: m.get_type() == "STATUSTEXT" and "Failsafe" in m.text)
    assert "NaN or out of range" in text.text, text.text
    wait_for(conn, lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == 3)
    send_torques(conn, 1.5)  # ignored in HOLD: never reaches the servos
    servo = of_type(collect(conn, 0.3), "SERVO_OUTPUT_RAW")
    assert all(abs(s.servo1_raw - 1540) < 100 for s in servo)
