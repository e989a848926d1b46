"""Bad input to the sans-IO vehicle (no sockets): every handler refuses NaN, ±inf and
out-of-range fields with a counted refusal, never an exception; contract details of issue 10
item 11 (angle wrap, tumble on any axis, wrapping SYS_STATUS counters)."""

from __future__ import annotations

import math
import random
from typing import Any

import pytest

from coaxgcs.sitl.config import load_sitl
from coaxgcs.sitl.modes import MODE_NEUTRAL, MODE_OFFBOARD, MODE_ONBOARD_ATTITUDE
from coaxgcs.sitl.vehicle import Vehicle
from coaxgcs.wire.codec import mavlink
from tests.coaxgcs.sitl.fuzz_frames import HANDLED, hostile_message, malformed_datagram

_FRAMER = mavlink.MAVLink(None, 255, 190)
_PARSER = mavlink.MAVLink(None, 1, 1)
_PARSER.robust_parsing = True
ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
NAN, INF = float("nan"), float("inf")


@pytest.fixture(scope="module")
def setup() -> Any:
    return load_sitl()


def _send(v: Vehicle, msg: Any) -> list[Any]:
    v.receive(_FRAMER.decode(bytearray(msg.pack(_FRAMER))))
    return v.take_outgoing()


def _ack(v: Vehicle, cmd: int, *params: float, kind: str = "LONG") -> int:
    p = [float(x) for x in params] + [0.0] * (7 - len(params))
    if kind == "LONG":
        msg = mavlink.MAVLink_command_long_message(1, 1, cmd, 0, *p)
    else:
        msg = mavlink.MAVLink_command_int_message(1, 1, 0, cmd, 0, 0, *p[:4], 0, 0, 0.0)
    acks = [m for m in _send(v, msg) if m.get_type() == "COMMAND_ACK"]
    assert len(acks) == 1 and acks[0].command == cmd
    result: int = acks[0].result
    return result


@pytest.mark.parametrize("kind", ["LONG", "INT"])
@pytest.mark.parametrize(
    ("cmd", "params"),
    [
        (ARM, (1, NAN)),  # issue 10: "cannot convert float NaN to integer" ended the SITL
        (ARM, (1, INF)),
        (ARM, (NAN,)),
        (mavlink.MAV_CMD_DO_SET_MODE, (NAN, 1)),
        (mavlink.MAV_CMD_DO_SET_MODE, (INF, 1)),  # OverflowError in int()
        (mavlink.MAV_CMD_DO_SET_MODE, (1, INF)),
        (mavlink.MAV_CMD_DO_SET_MODE, (1, -1e38)),
        (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (INF, 10_000)),
        (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (-1e38, 10_000)),
        (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (30, INF)),  # was taken: ATTITUDE silently off
        (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (30, 1e38)),  # was taken: a 1e-32 Hz "rate"
        (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (30, NAN)),
        (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (30.5, 10_000)),
        (mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, (NAN,)),
        (mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, (-INF,)),
        (mavlink.MAV_CMD_REQUEST_MESSAGE, (INF,)),
        (mavlink.MAV_CMD_REQUEST_MESSAGE, (1e38,)),
    ],
)
def test_non_finite_and_out_of_range_command_params_are_denied_and_counted(
    setup: Any, cmd: int, params: tuple[float, ...], kind: str
) -> None:
    v = Vehicle(setup, seed=1)
    before = v.params.snapshot()
    assert _ack(v, cmd, *params, kind=kind) == mavlink.MAV_RESULT_DENIED
    assert v.counters.invalid_commands == 1 and v.counters.handler_faults == 0
    assert not v.armed and v.mode == MODE_ONBOARD_ATTITUDE
    assert v.params.snapshot() == before
    # and the vehicle goes on: a good command right after is executed
    assert _ack(v, ARM, 1, 21196) == mavlink.MAV_RESULT_ACCEPTED and v.armed


def test_bad_input_statustexts_are_rate_limited_but_every_refusal_counted(setup: Any) -> None:
    v = Vehicle(setup, seed=1)
    texts = 0
    for _ in range(50):
        msg = mavlink.MAVLink_command_long_message(1, 1, ARM, 0, 1, NAN, 0, 0, 0, 0, 0)
        texts += sum(m.get_type() == "STATUSTEXT" for m in _send(v, msg))
    assert v.counters.invalid_commands == 50 and texts == 1
    v.advance_to(v.time_s + 0.1)
    v.take_outgoing()
    msg = mavlink.MAVLink_command_long_message(1, 1, ARM, 0, 1, NAN, 0, 0, 0, 0, 0)
    assert sum(m.get_type() == "STATUSTEXT" for m in _send(v, msg)) == 1


def _pwm_range(v: Vehicle) -> tuple[float, float]:
    return v.params["PWM_MIN"], v.params["PWM_MAX"]


@pytest.mark.parametrize("armed_offboard", [False, True])
def test_unit_fuzz_over_every_handler_changes_nothing_and_never_raises(
    setup: Any, armed_offboard: bool
) -> None:
    """20,000 hostile messages of every handled type and malformed frames, straight into the
    vehicle's receive path (pymavlink's parser included), seeded."""
    rng = random.Random(1234 + armed_offboard)
    v = Vehicle(setup, seed=1)
    if armed_offboard:
        assert _ack(v, mavlink.MAV_CMD_DO_SET_MODE, 1, MODE_OFFBOARD) == 0
        assert _ack(v, ARM, 1) == 0
    params = v.params.snapshot()
    rates = {mid: st.interval_us for mid, st in v.streams.items()}
    lo, hi = _pwm_range(v)
    refused = v.counters.invalid_commands
    for i in range(20_000):
        if i % 4 == 0:
            _kind, data = malformed_datagram(rng)
            for msg in _PARSER.parse_buffer(data) or []:
                v.receive(msg)
            _PARSER.buf, _PARSER.buf_index = bytearray(), 0
            _PARSER.expected_length = mavlink.HEADER_LEN_V1 + 2
        else:
            name = rng.choice([n for n, _ in HANDLED])
            _send(v, hostile_message(rng, name))
        if i % 200 == 0:
            v.advance_to(v.time_s + 0.01)
            for m in v.take_outgoing():
                if m.get_type() == "SERVO_OUTPUT_RAW":
                    assert lo <= m.servo1_raw <= hi and lo <= m.servo3_raw <= hi
            assert all(lo <= p <= hi for p in v.pwm_us)
    c = v.counters
    assert c.handler_faults == 0
    assert v.params.snapshot() == params
    assert {mid: st.interval_us for mid, st in v.streams.items()} == rates
    assert c.invalid_commands - refused > 1000 and c.bad_frames > 1000
    assert c.unknown_messages > 100 and c.wrong_target > 100
    if armed_offboard:
        assert c.offboard_failsafes >= 1  # the first bad torque command: HOLD
    else:
        assert not v.armed


def test_attitude_roll_and_yaw_are_wrapped_to_pi(setup: Any) -> None:
    v = Vehicle(setup, seed=1)
    v.params.set("SR_ATTITUDE", 100)
    _send(v, mavlink.MAVLink_param_set_message(1, 1, b"DIST_MODE", 2, 9))
    _send(v, mavlink.MAVLink_param_set_message(1, 1, b"DIST_YAW", 40.0, 9))
    assert _ack(v, mavlink.MAV_CMD_DO_SET_MODE, 1, MODE_NEUTRAL) == 0
    assert _ack(v, ARM, 1) == 0
    seen: list[Any] = []
    for _ in range(10):
        v.advance_to(v.time_s + 0.1)
        seen += [m for m in v.take_outgoing() if m.get_type() == "ATTITUDE"]
    assert abs(v.plant.x[2]) > 2 * math.pi  # the plant's yaw went round more than once
    assert v.armed  # yawing is not tumbling
    assert all(-math.pi <= m.yaw <= math.pi and -math.pi <= m.roll <= math.pi for m in seen)
    assert max(abs(m.yaw) for m in seen) > 3.0


def test_a_roll_tumble_crashes_too_not_only_pitch(setup: Any) -> None:
    v = Vehicle(setup, seed=1)
    _send(v, mavlink.MAVLink_param_set_message(1, 1, b"DIST_MODE", 2, 9))
    _send(v, mavlink.MAVLink_param_set_message(1, 1, b"DIST_ROLL", 60.0, 9))
    assert _ack(v, mavlink.MAV_CMD_DO_SET_MODE, 1, MODE_NEUTRAL) == 0
    assert _ack(v, ARM, 1) == 0
    v.advance_to(1.0)  # 60 rad/s² for 1 s: 30 rad of roll without the check
    assert not v.armed and v.counters.crashes == 1
    texts = [m.text for m in v.take_outgoing() if m.get_type() == "STATUSTEXT"]
    assert any(t.startswith("Crash") for t in texts)


def test_sys_status_error_counters_wrap_modulo_65536(setup: Any) -> None:
    v = Vehicle(setup, seed=1)
    v.counters.bad_frames = 182_503
    v.counters.signing_rejected = 65_536 + 7
    status = v.stream_message(mavlink.MAVLINK_MSG_ID_SYS_STATUS)
    assert status.errors_comm == 182_503 % 65_536 == 51_431
    assert status.errors_count1 == 7
