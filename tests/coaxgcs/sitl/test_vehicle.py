"""The sans-IO vehicle, driven in process with pymavlink message objects: exact timing."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import pytest

from coaxgcs.errors import ConfigError
from coaxgcs.sitl.config import load_sitl
from coaxgcs.sitl.modes import MODE_HOLD, MODE_OFFBOARD
from coaxgcs.sitl.vehicle import Vehicle
from coaxgcs.wire.codec import mavlink, quaternion_from_euler

_FRAMER = mavlink.MAVLink(None, 255, 190)


@pytest.fixture(scope="module")
def setup() -> Any:
    return load_sitl()


def _send(v: Vehicle, msg: Any) -> list[Any]:
    v.receive(_FRAMER.decode(bytearray(msg.pack(_FRAMER))))
    return v.take_outgoing()


def _cmd(v: Vehicle, cmd: int, p1: float = 0, p2: float = 0) -> int:
    out = _send(v, mavlink.MAVLink_command_long_message(1, 1, cmd, 0, p1, p2, 0, 0, 0, 0, 0))
    acks = [m for m in out if m.get_type() == "COMMAND_ACK"]
    assert len(acks) == 1
    result: int = acks[0].result
    return result


def _set(v: Vehicle, name: str, value: float) -> list[Any]:
    return _send(v, mavlink.MAVLink_param_set_message(1, 1, name.encode(), value, 9))


def _torque(v: Vehicle, roll: float) -> None:
    _send(v, mavlink.MAVLink_set_actuator_control_target_message(0, 0, 1, 1, [roll] + [0.0] * 7))


def test_offboard_timeout_fires_exactly_after_the_timeout(setup: Any) -> None:
    v = Vehicle(setup, seed=1)
    assert _cmd(v, mavlink.MAV_CMD_DO_SET_MODE, 1, MODE_OFFBOARD) == 0
    assert _cmd(v, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    for k in range(10):
        v.advance_to(v.time_s + 0.02)
        _torque(v, 0.1 * (k % 3))
    last = v.tick
    v.advance_to(v.time_s + 0.099)
    assert v.mode == MODE_OFFBOARD
    v.advance_to(v.time_s + 0.002)
    assert v.mode == MODE_HOLD
    assert v.counters.offboard_failsafes == 1
    texts = [m.text for m in v.take_outgoing() if m.get_type() == "STATUSTEXT"]
    assert any("Failsafe" in t for t in texts)
    assert v.tick - last >= 100
    # HOLD levels the airframe with the on-board controller
    roll_at_failsafe = abs(v.plant.x[0])
    assert roll_at_failsafe > 0.05
    v.advance_to(v.time_s + 6.0)
    assert abs(v.plant.x[0]) < 0.01 and abs(v.plant.x[3]) < 0.05


def test_staged_controller_values_wait_for_ctrl_rev(setup: Any) -> None:
    v = Vehicle(setup, seed=1)
    running = v.onboard
    out = _set(v, "MPC_N", 8)
    assert [m.param_value for m in out if m.get_type() == "PARAM_VALUE"] == [8]
    assert v.onboard is running and v.onboard.config.mpc.horizon == 4
    _set(v, "CTRL_REV", 1)
    assert v.onboard is not running and v.onboard.config.mpc.horizon == 8
    # auto-apply: each accepted controller parameter rebuilds at once
    _set(v, "CTRL_AUTOAPPLY", 1)
    _set(v, "MPC_Q1", 10.0)
    assert v.onboard.config.mpc.q_diag[0] == 10.0
    # a refused rebuild keeps the staged table consistent with the running controller
    out = _set(v, "CTRL_TS", 0.0105)  # not a multiple of the 1 ms physics step
    assert [m.param_value for m in out if m.get_type() == "PARAM_VALUE"] == [pytest.approx(0.01)]
    assert v.onboard.config.sample_time_s == pytest.approx(0.01)


def test_attitude_target_sets_the_reference_and_bad_quaternions_are_refused(setup: Any) -> None:
    v = Vehicle(setup, seed=1)
    q = quaternion_from_euler(0.1, -0.05, 0.2)
    _send(v, mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 0, q, 0, 0, 0, 0))
    assert v.reference_rad == pytest.approx((0.1, -0.05, 0.2))
    out = _send(
        v, mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 0, [2, 0, 0, 0], 0, 0, 0, 0)
    )
    assert v.reference_rad == pytest.approx((0.1, -0.05, 0.2))
    assert v.counters.invalid_commands == 1
    assert any(m.get_type() == "STATUSTEXT" for m in out)
    other = mavlink.MAVLink_set_attitude_target_message(0, 9, 1, 0, [1, 0, 0, 0], 0, 0, 0, 0)
    _send(v, other)
    assert v.counters.wrong_target == 1 and v.reference_rad[0] == pytest.approx(0.1)


def test_disarmed_outputs_neutral_and_holds_level(setup: Any) -> None:
    v = Vehicle(setup, seed=1)
    _set(v, "DIST_MODE", 2)
    _set(v, "DIST_ROLL", 10.0)  # 1.25 rad after 0.5 s: tilted, not yet tumbled
    v.advance_to(2.0)
    assert v.plant.x[:2] == (0.0, 0.0) and v.pwm_us == (1540.0, 1540.0, 1540.0)
    assert _cmd(v, mavlink.MAV_CMD_DO_SET_MODE, 1, 0) == 0  # NEUTRAL: free airframe
    assert _cmd(v, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    v.advance_to(2.5)
    assert v.plant.x[0] > 1.0  # 10 rad/s² for 0.5 s with zero torque
    assert _cmd(v, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == 0
    v.advance_to(3.0)
    assert v.plant.x[:2] == (0.0, 0.0)


def test_a_tumbling_airframe_crashes_and_disarms_instead_of_going_nan(setup: Any) -> None:
    v = Vehicle(setup, seed=1)
    _set(v, "DIST_MODE", 2)
    _set(v, "DIST_PITCH", 60.0)
    assert _cmd(v, mavlink.MAV_CMD_DO_SET_MODE, 1, 0) == 0  # NEUTRAL: nothing resists
    assert _cmd(v, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    v.advance_to(3.0)
    assert not v.armed and v.counters.crashes == 1
    texts = [m.text for m in v.take_outgoing() if m.get_type() == "STATUSTEXT"]
    assert any(t.startswith("Crash") for t in texts)
    assert all(math.isfinite(x) for x in v.measurement())


def test_attitude_references_beyond_the_tilt_limit_are_refused(setup: Any) -> None:
    v = Vehicle(setup, seed=1)
    q = quaternion_from_euler(1.2, 0.0, 0.0)
    _send(v, mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 0, q, 0, 0, 0, 0))
    assert v.reference_rad == (0.0, 0.0, 0.0) and v.counters.invalid_commands == 1


def _fan_flight(setup: Any, seed: int) -> list[tuple[float, ...]]:
    v = Vehicle(setup, seed=seed)
    for name, value in (("DIST_MODE", 4), ("DIST_ROLL", 3.0), ("DIST_GUST", 1.5)):
        _set(v, name, value)
    assert _cmd(v, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    trace: list[tuple[float, ...]] = []
    for k in range(1, 101):
        v.advance_to(k * 0.01)
        trace.append(v.measurement())
    return trace


def test_runs_are_deterministic_for_a_seed(setup: Any) -> None:
    a, b, c = _fan_flight(setup, 4), _fan_flight(setup, 4), _fan_flight(setup, 5)
    assert a == b
    assert a != c


def test_a_params_file_with_an_inconsistent_pwm_mapping_is_refused(
    setup: Any, tmp_path: Path
) -> None:
    store = tmp_path / "v.params"
    store.write_text("PWM_MIN 1600\n")  # each value in range, but above the 1540 µs neutral
    with pytest.raises(ConfigError, match="PWM"):
        Vehicle(setup, params_file=store)


def test_a_params_file_value_beyond_float32_is_refused_naming_it(
    setup: Any, tmp_path: Path
) -> None:
    store = tmp_path / "v.params"
    store.write_text("PWM_MAX 1e40\n")  # rounds to inf on the float32 wire
    with pytest.raises(ConfigError, match=r"PWM_MAX=inf is not a finite number"):
        Vehicle(setup, params_file=store)


def test_a_params_file_naming_a_parameter_twice_is_refused(setup: Any, tmp_path: Path) -> None:
    store = tmp_path / "v.params"
    store.write_text("PWM_MAX 1900\nPWM_MAX 1950\n")
    with pytest.raises(ConfigError, match="PWM_MAX appears twice"):
        Vehicle(setup, params_file=store)


def test_controller_internals_follow_the_documented_layout(setup: Any) -> None:
    from coaxgcs.sitl.telemetry import CTRL_ARRAY_LAYOUT

    v = Vehicle(setup, seed=1)
    size = sum(n for _, n in CTRL_ARRAY_LAYOUT)
    before = v._internals()
    assert len(before) == size and math.isnan(before[0])  # no control step yet
    _send(v, mavlink.MAVLink_set_attitude_target_message(
        0, 1, 1, 0, quaternion_from_euler(0.1, 0, 0), 0, 0, 0, 0))  # fmt: skip
    assert _cmd(v, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    _send(v, mavlink.MAVLink_set_attitude_target_message(
        0, 1, 1, 0, quaternion_from_euler(0.1, 0, 0), 0, 0, 0, 0))  # fmt: skip
    v.advance_to(0.5)
    values = v._internals()
    assert len(values) == size
    offsets, at = {}, 0
    for name, n in CTRL_ARRAY_LAYOUT:
        offsets[name] = at
        at += n
    out = v.last_output
    assert values[offsets["u_Nm"]] == pytest.approx(float(out.u_Nm[0]))
    assert values[offsets["ok"]] == 1.0
    assert values[offsets["reference_rad"]] == pytest.approx(0.1)
    assert values[offsets["mode"]] == 1.0
    msg = [m for m in v.take_outgoing() if m.get_type() == "DEBUG_FLOAT_ARRAY"][-1]
    assert msg.name == "ESOMPC" and msg.data[offsets["reference_rad"]] == pytest.approx(0.1)


def test_asking_again_for_a_streams_rate_keeps_its_schedule(setup: Any) -> None:
    """A retried SET_MESSAGE_INTERVAL (late ACK, another client) must not shift the phase."""
    v = Vehicle(setup, seed=1)
    att = float(mavlink.MAVLINK_MSG_ID_ATTITUDE)
    assert _cmd(v, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, att, 10_000) == 0
    times: list[int] = []

    def run(seconds: float) -> None:
        v.advance_to(v.time_s + seconds)
        times.extend(m.time_boot_ms for m in v.take_outgoing() if m.get_type() == "ATTITUDE")

    run(0.5)
    for _ in range(5):  # asked again at instants that are not on the stream's 10 ms grid
        v.advance_to(v.time_s + 0.006)
        times.extend(m.time_boot_ms for m in v.take_outgoing() if m.get_type() == "ATTITUDE")
        assert _cmd(v, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, att, 10_000) == 0
        run(0.1)
    steps = {b - a for a, b in itertools.pairwise(times)}
    assert steps == {10}
    # A different rate does take effect.
    assert _cmd(v, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, att, 20_000) == 0
    times.clear()
    run(0.5)
    assert {b - a for a, b in itertools.pairwise(times)} == {20}
