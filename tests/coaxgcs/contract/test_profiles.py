"""Autopilot profiles, in memory: chosen from real HEARTBEAT frames, modes by name both ways,
safe state, parameter exclusions, failsafe checks and the roll servo; PX4 through constructed
exchanges (its heartbeats and bytewise PARAM_VALUEs packed and parsed as on the wire)."""

from __future__ import annotations

import re
from typing import Any

import pytest

from coaxgcs.contract.profiles import (
    ARDUPILOT,
    COAXGCS,
    PX4,
    Autopilot,
    RollServo,
    ardupilot_thrust_is_climb_rate,
    profile_for_autopilot,
    profile_named,
    select_profile,
)
from coaxgcs.params import encoding
from coaxgcs.params.client import ParamClient, ParamConfig
from coaxgcs.sitl.modes import MODE_NAMES
from coaxgcs.wire.codec import mavlink


def _wire(system: int = 1, component: int = 1) -> tuple[Any, Any]:
    tx = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
    rx = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    rx.robust_parsing = True
    return tx, rx


def _carry(tx: Any, rx: Any, msg: Any) -> Any:
    frames = rx.parse_buffer(msg.pack(tx))
    tx.seq = (tx.seq + 1) % 256
    assert frames is not None and len(frames) == 1
    return frames[0]


def _heartbeat(autopilot: int, custom_mode: int, base_mode: int = 0) -> Any:
    base = base_mode | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_COAXIAL, autopilot, base, custom_mode, mavlink.MAV_STATE_STANDBY, 3
    )


def test_profile_from_the_heartbeat_autopilot_field_or_the_users_choice() -> None:
    tx, rx = _wire()
    ap = _carry(tx, rx, _heartbeat(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0))
    px4 = _carry(tx, rx, _heartbeat(mavlink.MAV_AUTOPILOT_PX4, 0))
    sitl = _carry(tx, rx, _heartbeat(mavlink.MAV_AUTOPILOT_GENERIC, 0))
    assert profile_for_autopilot(ap.autopilot) is ARDUPILOT
    assert profile_for_autopilot(px4.autopilot) is PX4
    assert profile_for_autopilot(sitl.autopilot) is COAXGCS
    assert select_profile(ap.autopilot, "px4") is PX4  # --autopilot wins
    assert select_profile(None) is COAXGCS
    assert profile_named(" ArduPilot ") is ARDUPILOT
    expected = "--autopilot 'inav': expected coaxgcs|ardupilot|px4"
    with pytest.raises(ValueError, match=re.escape(expected)):
        profile_named("inav")


def test_ardupilot_modes_by_name_as_its_coax_copter_reports_them() -> None:
    tx, rx = _wire()
    for number, name in ((9, "LAND"), (20, "GUIDED_NOGPS"), (17, "BRAKE"), (0, "STABILIZE")):
        hb = _carry(tx, rx, _heartbeat(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, number))
        assert ARDUPILOT.mode_name(hb.custom_mode, hb.type) == name
        assert ARDUPILOT.mode_command(name, hb.type) == (1.0, float(number), 0.0)
    assert ARDUPILOT.mode_name(99) == "custom 99"
    assert ARDUPILOT.is_mode(20, "guided_nogps")
    with pytest.raises(ValueError, match="mode 'OFFBOARD': ardupilot has no such mode"):
        ARDUPILOT.mode_command("OFFBOARD")


def test_coaxgcs_sitl_modes_are_the_sitls_own_table() -> None:
    for number, name in MODE_NAMES.items():
        assert COAXGCS.mode_name(number) == name
        assert COAXGCS.mode_command(name) == (1.0, float(number), 0.0)


def test_px4_mode_encoding_round_trips_through_do_set_mode_and_heartbeat() -> None:
    tx, rx = _wire()
    for name in ("OFFBOARD", "LAND", "LOITER", "POSCTL", "STABILIZED"):
        base, main, sub = PX4.mode_command(name)
        assert base == mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        # what PX4 answers with once in the mode: main mode in bits 16-23, sub mode in 24-31
        custom_mode = int(main) << 16 | int(sub) << 24
        hb = _carry(tx, rx, _heartbeat(mavlink.MAV_AUTOPILOT_PX4, custom_mode))
        assert PX4.mode_name(hb.custom_mode) == name
    assert PX4.mode_command("OFFBOARD")[1:] == (6.0, 0.0)
    assert PX4.mode_name(0) == "custom 0"


def test_safe_state_per_autopilot() -> None:
    assert COAXGCS.safe_mode({}) == "HOLD"
    assert ARDUPILOT.safe_mode({}) == "LAND"
    assert ARDUPILOT.safe_mode({}, has_position=True) == "BRAKE"
    assert PX4.safe_mode({"COM_OBL_RC_ACT": 5}) == "LOITER"
    assert PX4.safe_mode({"COM_OBL_RC_ACT": 6}) == "LAND"  # terminate is not a mode to switch to
    assert PX4.safe_mode({}) == "LAND"


def test_px4_offboard_failsafe_from_bytewise_parameters() -> None:
    # PX4 sends INT32 parameters bytewise: COM_OBL_RC_ACT = 4 travels as the float whose bytes
    # are the integer's. The client decodes it with the profile's encoding.
    tx, rx = _wire()
    client = ParamClient((1, 1), ParamConfig(bytewise=PX4.bytewise_params))
    int32, real32 = mavlink.MAV_PARAM_TYPE_INT32, mavlink.MAV_PARAM_TYPE_REAL32
    for index, (name, value, ptype) in enumerate(
        (("COM_OBL_RC_ACT", 4, int32), ("COM_OF_LOSS_T", 1.0, real32))
    ):
        wire = encoding.encode(value, ptype, bytewise=True)
        msg = mavlink.MAVLink_param_value_message(name.encode(), wire, ptype, 2, index)
        client.receive(_carry(tx, rx, msg), 0.0)
    params = {n: v.value for n, v in client.values.items()}
    assert params == {"COM_OBL_RC_ACT": 4.0, "COM_OF_LOSS_T": 1.0}
    assert PX4.safe_mode(params) == "LAND"
    assert PX4.failsafe_problem(params, control_period_s=0.05) is None
    assert "COM_OF_LOSS_T = 0.05 (0.05 s): expected at least 0.075 s" in str(
        PX4.failsafe_problem({"COM_OF_LOSS_T": 0.05}, control_period_s=0.05)
    )


def test_failsafe_parameters_are_checked_against_the_control_period() -> None:
    assert ARDUPILOT.failsafe_problem({"GUID_TIMEOUT": 3.0}, 0.05) is None
    missing = ARDUPILOT.failsafe_problem({}, 0.05)
    assert missing is not None and missing.startswith("GUID_TIMEOUT missing")
    assert ARDUPILOT.failsafe_problem({"GUID_TIMEOUT": 0.0}, 0.05) is not None
    assert COAXGCS.failsafe_problem({"FS_OFFB_TO_MS": 300}, 0.05) is None
    too_short = COAXGCS.failsafe_problem({"FS_OFFB_TO_MS": 60}, 0.05)
    assert too_short is not None and "FS_OFFB_TO_MS = 60 (0.06 s)" in too_short


def test_parameters_never_written_back() -> None:
    skipped = [
        "BARO1_GND_PRESS",
        "BARO2_GND_PRESS",
        "MIS_TOTAL",
        "STAT_RUNTIME",
        "STAT_BOOTCNT",
        "FORMAT_VERSION",
        "INS_ACC2_ID",
        "INS_GYR_ID",
        "COMPASS_DEV_ID3",
        "SYS_NUM_RESETS",
        "INS_GYROFFS_X",
        "INS_GYR2OFFS_Z",
        "INS_GYR1_CALTEMP",
    ]
    kept = ["ATC_RAT_RLL_P", "SERVO1_TRIM", "GUID_TIMEOUT", "BARO1_WCF_FWD", "INS_ACCOFFS_X"]
    assert ARDUPILOT.split_exclusions(skipped + kept) == (kept, skipped)
    assert ARDUPILOT.excluded("baro1_gnd_press")
    assert PX4.split_exclusions(["LND_FLIGHT_T_HI", "COM_FLIGHT_UUID", "MC_ROLL_P"]) == (
        ["MC_ROLL_P"],
        ["LND_FLIGHT_T_HI", "COM_FLIGHT_UUID"],
    )
    assert COAXGCS.split_exclusions(["CTRL_REV", "STAT_RUNTIME"]) == (
        ["CTRL_REV", "STAT_RUNTIME"],
        [],
    )


def test_roll_servo_from_servo_functions_and_its_trim() -> None:
    # ArduPilot's copter defaults: Motor1..4 (33..36) on outputs 1..4, the coax motors on 5, 6
    params = {f"SERVO{n}_FUNCTION": 32.0 + n for n in range(1, 7)}
    params |= {"SERVO1_TRIM": 1500.0, "SERVO1_MIN": 1100.0, "SERVO1_MAX": 1900.0}
    assert ARDUPILOT.roll_servo(params) == RollServo(1, 1500.0, 1100.0, 1900.0)
    moved = {"SERVO1_FUNCTION": 0.0, "SERVO7_FUNCTION": 33.0, "SERVO7_TRIM": 1520.0}
    assert ARDUPILOT.roll_servo(moved) == RollServo(7, 1520.0, None, None)
    assert ARDUPILOT.roll_servo({"SERVO1_FUNCTION": 0.0}) is None
    sitl = {"PWM_NEUTRAL_1": 1540.0, "PWM_MIN": 1000.0, "PWM_MAX": 2000.0}
    assert COAXGCS.roll_servo(sitl) == RollServo(1, 1540.0, 1000.0, 2000.0)
    assert PX4.roll_servo(params) is None


def test_setpoints_and_thrust_meaning() -> None:
    mask = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
    assert ARDUPILOT.offboard_setpoint.message == "SET_ATTITUDE_TARGET"
    assert ARDUPILOT.offboard_setpoint.type_mask == mask  # body rates, attitude ignored
    assert ARDUPILOT.onboard_setpoint.type_mask & mask == 0
    assert ARDUPILOT.onboard_setpoint.hover_thrust == 0.5
    assert COAXGCS.offboard_setpoint.message == "SET_ACTUATOR_CONTROL_TARGET"
    assert PX4.stream_before_mode_switch and not ARDUPILOT.stream_before_mode_switch
    assert ardupilot_thrust_is_climb_rate({"GUID_OPTIONS": 0})
    assert not ardupilot_thrust_is_climb_rate({"GUID_OPTIONS": 8})
    assert {p.autopilot for p in (COAXGCS, ARDUPILOT, PX4)} == set(Autopilot)
    # off-board at rate level where the autopilot takes body rates, torques on this SITL
    assert COAXGCS.rate_response is None
    assert ARDUPILOT.rate_response is not None and PX4.rate_response is not None


def test_arming_is_never_forced_and_refusals_are_recognised() -> None:
    for profile in (COAXGCS, ARDUPILOT, PX4):
        command, params = profile.arm_command(True)
        assert command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM and params == (1.0, 0.0)
        assert profile.arm_command(False)[1] == (0.0, 0.0)
    assert ARDUPILOT.is_prearm_text("PreArm: Throttle below Failsafe")
    assert not ARDUPILOT.is_prearm_text("Arming motors")
    assert PX4.is_prearm_text("Preflight Fail: ekf2 missing data")
    assert not COAXGCS.is_prearm_text("anything")


def test_hover_thrust_per_autopilot() -> None:
    assert ARDUPILOT.hover_thrust(ARDUPILOT.onboard_setpoint, {}) == 0.5
    assert PX4.hover_thrust(PX4.onboard_setpoint, {"MPC_THR_HOVER": 0.42}) == pytest.approx(0.42)
    assert PX4.hover_thrust(PX4.offboard_setpoint, {}) is None  # never guessed
    assert COAXGCS.hover_thrust(COAXGCS.offboard_setpoint, {}) is None
