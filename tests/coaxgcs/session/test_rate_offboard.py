"""The off-board loop at rate level, in memory (no ArduPilot needed): the body-rate
SET_ATTITUDE_TARGET as ArduCopter's ``handle_message_set_attitude_target`` reads it, the guard
(clip to the profile's rate limits, never NaN), the loop's staleness rules and its cycle record,
and the loop with the real rate ESO + MPC closing a roll step on a simulated rate loop."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from coaxgcs.config import load_airframe, load_controller
from coaxgcs.contract.profiles import ARDUPILOT
from coaxgcs.session.autopilot_vehicle import ArduPilotVehicle, VehicleAdapter
from coaxgcs.session.events import AttitudeSample
from coaxgcs.session.offboard import (
    OffboardLoop,
    RateCommand,
    guard_rates,
    offboard_loop,
    rate_offboard_controller,
)
from coaxgcs.wire.codec import mavlink
from controller.rate_eso_mpc import RateControlOutput, RateEsoMpcController, rate_horizon
from controller.rate_model import RateLoopPlant, RateResponse
from controller.types import Measurement
from tests.coaxgcs.session.fake_clock import FakeClock

AIRFRAME = load_airframe()
CFG = load_controller()
_PROFILE_RESPONSE = ARDUPILOT.rate_response
assert _PROFILE_RESPONSE is not None
RESPONSE: RateResponse = _PROFILE_RESPONSE
LIMIT = np.asarray(RESPONSE.rate_limit_rad_s)

# MAVLink ATTITUDE_TARGET_TYPEMASK bits, as the spec numbers them (common.xml).
BODY_RATE_BITS = 0b0000_0111  # bits 0-2: body roll, pitch, yaw rate ignored
THROTTLE_IGNORE_BIT = 0b0100_0000  # bit 6
ATTITUDE_IGNORE_BIT = 0b1000_0000  # bit 7
GUIDED_NOGPS = 20


class FixedRates:
    """A rate controller that commands ``rates`` (after ``good_steps`` zero commands)."""

    name = "fixed_rates"
    sample_time_s = CFG.sample_time_s

    def __init__(self, rates: np.ndarray, good_steps: int = 0) -> None:
        self.rates = np.asarray(rates, dtype=float)
        self.good_steps = good_steps
        self.steps = 0

    def reset(self, x0: np.ndarray) -> None:
        self.steps = 0

    def step(self, measurement: Measurement, reference_rad: np.ndarray) -> RateControlOutput:
        self.steps += 1
        u = np.zeros(3) if self.steps <= self.good_steps else self.rates
        return RateControlOutput(u, True, "solved", 1e-4, np.zeros(3))


def _sample(now: float, vt: float, roll: float = 0.0, p: float = 0.0) -> AttitudeSample:
    return AttitudeSample(now, vt, np.array([roll, 0.0, 0.0]), np.array([p, 0.0, 0.0]))


def _rate_loop(controller: object | None = None) -> tuple[OffboardLoop, FakeClock]:
    clock = FakeClock()
    ctrl = controller or rate_offboard_controller(RESPONSE, CFG)
    loop = offboard_loop(
        ctrl,  # type: ignore[arg-type]
        AIRFRAME,
        telemetry_period_s=0.01,
        clock=clock,
        rate_response=RESPONSE,
    )
    return loop, clock


# ---------------------------------------------------------------------------- the message


def test_rate_setpoint_ignores_the_attitude_only_and_carries_rates_and_hover_thrust() -> None:
    ap = ArduPilotVehicle()
    msg = ap.rate_target(12_345, 1, 1, [0.3, -0.2, 0.1])
    assert msg.get_type() == "SET_ATTITUDE_TARGET"
    # ArduCopter drops the message (and re-initialises GUIDED) if the thrust is ignored or the
    # rates are ignored one by one; ATTITUDE_IGNORE makes it follow the body rates.
    assert msg.type_mask == ATTITUDE_IGNORE_BIT
    assert not msg.type_mask & THROTTLE_IGNORE_BIT and not msg.type_mask & BODY_RATE_BITS
    assert msg.type_mask == mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
    assert (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate) == (0.3, -0.2, 0.1)
    assert msg.thrust == 0.5  # a climb rate of zero (GUID_OPTIONS bit 3 clear)
    assert list(msg.q) == [1.0, 0.0, 0.0, 0.0]  # unit length, though ignored
    assert (msg.time_boot_ms, msg.target_system, msg.target_component) == (12_345, 1, 1)
    # It packs and decodes back as the same setpoint (float32 on the wire).
    wire = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    back = wire.decode(bytearray(msg.pack(wire)))
    assert back.type_mask == ATTITUDE_IGNORE_BIT
    assert back.body_roll_rate == pytest.approx(0.3) and back.thrust == 0.5


@pytest.mark.parametrize(
    "rates",
    [[math.nan, 0.0, 0.0], [0.0, math.inf, 0.0], [0.0, 0.0, -math.inf], [0.1, 0.2]],
    ids=["nan", "inf", "-inf", "two"],
)
def test_rate_setpoint_refuses_what_is_not_three_finite_rates(rates: list[float]) -> None:
    with pytest.raises(ValueError, match="expected 3 finite numbers"):
        ArduPilotVehicle().rate_target(0, 1, 1, rates)


def test_rate_setpoint_refuses_a_rate_beyond_the_profiles_limit() -> None:
    ap = ArduPilotVehicle()
    ap.rate_target(0, 1, 1, LIMIT)  # at the limit: allowed
    with pytest.raises(ValueError, match=r"body rate q = -3\.5 rad/s: beyond its limit"):
        ap.rate_target(0, 1, 1, [0.0, -3.5, 0.0])


def test_this_sitls_adapter_has_no_rate_setpoint() -> None:
    with pytest.raises(ValueError, match="torques, not rates"):
        VehicleAdapter().rate_target(0, 1, 1, [0.0, 0.0, 0.0])


def test_guided_nogps_is_the_cards_mode_for_an_offboard_card() -> None:
    ap = ArduPilotVehicle()
    assert ap.mode_name(GUIDED_NOGPS) == "onboard"
    ap.fly_card("offboard")
    assert ap.mode_name(GUIDED_NOGPS) == "offboard" and ap.mode_params("offboard")[1] == 20
    with pytest.raises(ValueError, match="card mode 'hold'"):
        ap.fly_card("hold")


# ---------------------------------------------------------------------------- the guard


def test_guard_clips_to_the_limits_and_refuses_non_finite_rates() -> None:
    within = 0.5 * LIMIT[2]  # a yaw rate inside the profile's limit passes unchanged
    out, why = guard_rates(np.array([5.0, -4.0, within]), LIMIT)
    assert why == "" and out is not None
    assert out.tolist() == [LIMIT[0], -LIMIT[1], within]
    for bad in (np.array([math.nan, 0, 0]), np.array([0, 0, math.inf]), np.zeros(2)):
        out, why = guard_rates(bad, LIMIT)
        assert out is None and why.startswith("guard: rate command not finite")


def test_loop_clips_an_out_of_range_rate_and_never_sends_nan() -> None:
    loop, clock = _rate_loop(FixedRates(np.array([9.0, 0.0, -9.0])))
    cmd, rec = loop.on_attitude(_sample(0.0, 1.0), np.zeros(3), 0.0)
    assert isinstance(cmd, RateCommand) and rec is not None and rec.sent
    assert cmd.rates_rad_s.tolist() == [LIMIT[0], 0.0, -LIMIT[2]]
    fields = rec.to_record()
    assert fields["rate_cmd_p_rad_s"] == 9.0  # what the controller asked, logged
    assert fields["expected_p_rad_s"] == LIMIT[0]  # what went out
    assert fields["control_roll_norm"] == 1.0 and fields["control_yaw_norm"] == -1.0

    loop, clock = _rate_loop(FixedRates(np.array([0.0, math.nan, 0.0]), good_steps=2))
    sent = []
    for k in range(30):  # 0.3 s of 100 Hz telemetry, a cycle every 50 ms
        clock.t = 0.01 * k
        cmd, rec = loop.on_attitude(_sample(clock.t, 1.0 + clock.t), np.zeros(3), clock.t)
        if cmd is not None:
            sent.append(cmd)
            assert isinstance(cmd, RateCommand) and np.isfinite(cmd.rates_rad_s).all()
        elif rec is not None:
            assert not rec.sent and rec.reason.startswith("guard")
    assert len(sent) == 2 and loop.counters.guarded == 4 and loop.counters.cycles == 6


def test_a_torque_controller_in_a_rate_loop_is_an_error_not_a_command() -> None:
    from coaxgcs.session.offboard import offboard_controller

    loop, _clock = _rate_loop(offboard_controller(AIRFRAME, CFG))
    with pytest.raises(TypeError, match="rate controller"):
        loop.on_attitude(_sample(0.0, 1.0), np.zeros(3), 0.0)


# ---------------------------------------------------------------------------- the loop


def test_rate_loop_keeps_the_grid_and_staleness_rules() -> None:
    loop, clock = _rate_loop()
    assert loop.rate_level and loop.period_s == CFG.sample_time_s
    clock.t = 0.1  # taken 100 ms after it was received: older than one period
    cmd, rec = loop.on_attitude(_sample(0.0, 1.0), np.zeros(3), 0.0)
    assert cmd is None and rec is not None and rec.reason.startswith("stale")
    assert math.isnan(rec.to_record()["expected_p_rad_s"])  # nothing ran, nothing expected
    clock.t = 1.0
    cmd1, _rec1 = loop.on_attitude(_sample(1.0, 2.0), np.array([0.1, 0.0, 0.0]), 0.0)
    cmd2, rec2 = loop.on_attitude(_sample(1.0, 2.0), np.zeros(3), 0.0)
    assert isinstance(cmd1, RateCommand) and cmd2 is None
    assert rec2 is not None and "not newer" in rec2.reason
    # Toward a positive roll reference the first command is a positive roll rate.
    assert cmd1.rates_rad_s[0] > 0
    assert loop.counters.stale == 2 and loop.counters.sent == 1


def test_rate_cycle_record_has_the_controllers_internals_and_no_torque() -> None:
    loop, clock = _rate_loop()
    clock.per_call_s = 0.0004
    cmd, rec = loop.on_attitude(_sample(0.0, 1.0), np.array([0.1, 0.0, 0.0]), 0.0)
    assert isinstance(cmd, RateCommand) and rec is not None and rec.sent and rec.ok
    fields = rec.to_record()
    assert fields["command_level"] == "rate" and fields["status"] == "solved"
    for rate in ("p", "q", "r"):
        for key in (f"rate_cmd_{rate}_rad_s", f"u_s_{rate}_rad_s", f"plan_{rate}_rad_s",
                    f"expected_{rate}_rad_s", f"x_s_{rate}_rad_s"):  # fmt: skip
            assert math.isfinite(fields[key]), key
    for ax in ("roll", "pitch", "yaw"):
        for key in (f"d_hat_{ax}_rad_s2", f"x_s_{ax}_rad", f"y_s_{ax}_rad", f"control_{ax}_norm"):
            assert math.isfinite(fields[key]), key
        # ArduPilot maps its own rates to PWM: no torque, no expected PWM of ours
        assert math.isnan(fields[f"u_{ax}_Nm"]) and math.isnan(fields[f"expected_pwm_{ax}_us"])
    assert fields["expected_p_rad_s"] == pytest.approx(cmd.rates_rad_s[0])
    assert fields["control_roll_norm"] == pytest.approx(cmd.rates_rad_s[0] / LIMIT[0])


def test_rate_loop_closes_a_roll_step_on_a_simulated_rate_loop() -> None:
    # The vehicle: a rate loop 30 % slower and more delayed than the profile says, a constant
    # disturbance on the roll rate; 100 Hz telemetry, the loop at its own 20 Hz grid.
    tau = tuple(1.3 * v for v in RESPONSE.time_constant_s)
    delay = tuple(v + 0.01 for v in RESPONSE.delay_s)
    plant_response = RateResponse(tau, delay)  # type: ignore[arg-type]
    dt = 0.01
    plant = RateLoopPlant(plant_response, dt)
    loop, clock = _rate_loop()
    d = np.array([2.0, 0.0, 0.0])
    rates = np.zeros(3)
    t_log, roll_log = [], []
    for k in range(400):  # 4 s
        t = k * dt
        clock.t = t
        ref = np.array([0.15 if t >= 1.0 else 0.0, 0.0, 0.0])
        s = AttitudeSample(t, 5.0 + t, plant.x[:3].copy(), plant.x[3:].copy())
        cmd, _rec = loop.on_attitude(s, ref, t)
        if cmd is not None:
            assert isinstance(cmd, RateCommand)
            assert np.isfinite(cmd.rates_rad_s).all() and np.all(np.abs(cmd.rates_rad_s) <= LIMIT)
            rates = cmd.rates_rad_s
        plant.step(rates, d)  # the last command holds until the next (as ArduPilot's does)
        t_log.append(t)
        roll_log.append(plant.x[0])
    t_arr, roll = np.array(t_log), np.array(roll_log)
    assert loop.counters.sent == 80 and loop.counters.fallbacks == 0  # every 50 ms, 4 s
    # Offset-free within 2 % of the step from 2.5 s after it (2 s with the 0.07 s roll model
    # and N = 4; the profile's 0.10 s model and the horizon over the yaw's lag approach more
    # slowly: 2.7 % at 2 s, 0.5 % at 3 s).
    late = t_arr >= 3.5
    assert np.max(np.abs(roll[late] - 0.15)) < 0.15 * 0.02
    # 90 % of the step 0.77 s after it here (the plan's weights and rate bounds); a
    # loop that did not close, or fought the delay, takes longer or never gets there.
    rose = t_arr[(t_arr >= 1.0) & (roll >= 0.9 * 0.15)]
    assert rose.size and rose[0] - 1.0 < 1.0


def _figure9_roll(t: float) -> float:
    """figure9-ardupilot.toml's roll reference (rad), time from the card's start."""
    for start, end, deg in ((1.0, 3.0, 10.0), (4.5, 6.5, -10.0), (6.5, 8.5, 5.0)):
        if start <= t < end:
            return math.radians(deg)
    return 0.0


def _fly_figure9(ctrl: object, plant: RateLoopPlant) -> tuple[float, np.ndarray, np.ndarray]:
    """The card's roll steps at the controller's 20 Hz from a 3 deg yaw offset; the share of
    fallback plans, the times and the roll."""
    assert isinstance(ctrl, RateEsoMpcController)
    plant.x[2] = math.radians(3.0)
    ctrl.reset(plant.x.copy())
    n = 200  # 10 s
    failed, t, roll = 0, np.arange(n) * CFG.sample_time_s, np.zeros(n)
    for k in range(n):
        ref = np.array([_figure9_roll(float(t[k])), 0.0, 0.0])
        out = ctrl.step(Measurement(plant.x[:3].copy(), plant.x[3:].copy()), ref)
        failed += not out.ok
        assert np.all(np.abs(out.rate_cmd_rad_s) <= LIMIT + 1e-9)
        plant.step(out.rate_cmd_rad_s)
        roll[k] = plant.x[0]
    return failed / n, t, roll


def test_figure9_at_rate_level_plans_are_solved_on_a_faster_yaw() -> None:
    # ArduPilot's yaw as modelled is slow (lag 0.2 s, delay 0.15 s: three periods); a vehicle
    # whose yaw is faster (0.1 s, 0.1 s) than that, roll and pitch as modelled. With the
    # paper's horizon (4) the terminal constraint left the yaw one period after its delay to
    # stop in, and the linearized steady-state set moved with the kinematics' affine term:
    # Problem (10) was infeasible on 18 % of the card's plans (checked below). With the
    # horizon over the slowest lag and the exact set, they are solved.
    assert RESPONSE.delay_samples(CFG.sample_time_s)[2] == 3
    tau, delay = RESPONSE.time_constant_s, RESPONSE.delay_s
    faster_yaw = RateResponse((tau[0], tau[1], 0.1), (delay[0], delay[1], 0.1))
    ctrl = rate_offboard_controller(RESPONSE, CFG)
    assert isinstance(ctrl, RateEsoMpcController)
    assert ctrl.mpc.horizon == rate_horizon(RESPONSE, CFG.sample_time_s, 4) == 11
    assert ctrl.cfg.mpc.steady_state_set == "exact"
    share, t, roll = _fly_figure9(ctrl, RateLoopPlant(faster_yaw, CFG.sample_time_s))
    assert share == 0.0, share
    for end, deg in ((3.0, 10.0), (4.5, 0.0), (6.5, -10.0), (8.5, 5.0)):
        at = int(np.searchsorted(t, end)) - 1  # the last sample of each step: within 1 deg
        assert abs(math.degrees(roll[at]) - deg) < 1.0, (end, math.degrees(roll[at]))

    paper = dataclasses.replace(CFG, mpc=dataclasses.replace(CFG.mpc, r_diag=(0.2,) * 3))
    old = RateEsoMpcController(RESPONSE, paper)  # N = 4, linearized set
    old_share, _, _ = _fly_figure9(old, RateLoopPlant(faster_yaw, CFG.sample_time_s))
    assert old_share > 0.1, old_share


def test_rate_loop_starts_its_observer_from_the_first_measured_state() -> None:
    # After an autopilot's take-off the vehicle is flying, turned, when the loop starts.
    loop, _clock = _rate_loop()
    yaw = math.radians(-7.0)
    s = AttitudeSample(0.0, 1.0, np.array([0.02, -0.01, yaw]), np.array([0.1, 0.0, 0.0]))
    cmd, rec = loop.on_attitude(s, np.array([0.02, -0.01, yaw]), 0.0)
    assert isinstance(cmd, RateCommand) and rec is not None
    # Started at the measured state with the reference there: nothing to correct, no kick.
    assert np.all(np.abs(cmd.rates_rad_s[1:]) < 0.05), cmd.rates_rad_s
    assert np.all(np.abs(rec.d_hat_rad_s2) < 1.0), rec.d_hat_rad_s2


# ---------------------------------------------------------------------------- preflight, runner


class _KnownParams:
    """A link whose parameter table is already downloaded (what check_rate_loop_timing reads
    before it times anything)."""

    class _Value:
        def __init__(self, value: float) -> None:
            self.value = value

    def __init__(self, values: dict[str, float]) -> None:
        self.params = type("Table", (), {"values": {k: self._Value(v) for k, v in values.items()}})

    def read_param(self, name: str) -> object:
        raise AssertionError(f"{name} should come from the downloaded table")


def test_rate_level_refuses_ardupilots_default_guided_timeout() -> None:
    from coaxgcs.session.autopilot_checks import RATE_LEVEL_MAX_TIMEOUT_S, check_rate_loop_timing

    ok, detail = check_rate_loop_timing(_KnownParams({"GUID_TIMEOUT": 3.0}), CFG)  # type: ignore[arg-type]
    assert not ok
    assert detail.startswith("GUID_TIMEOUT = 3 s: at rate level the vehicle holds the last body")
    assert f"at most {RATE_LEVEL_MAX_TIMEOUT_S:g} s" in detail


def test_timing_controller_is_closed_on_its_model_and_stays_solved() -> None:
    from coaxgcs.session.autopilot_checks import ClosedOnItsModel

    # As loop_timing steps it: a still, level measurement and a small roll reference.
    timed = ClosedOnItsModel(rate_offboard_controller(RESPONSE, CFG), RESPONSE)
    timed.reset(np.zeros(6))
    statuses = {
        timed.step(Measurement(np.zeros(3), np.zeros(3)), np.array([0.05, 0.0, 0.0])).status
        for _ in range(100)
    }
    assert statuses == {"solved"}
    # Open on that measurement the loop once ran into infeasible plans (N = 4, the linearized
    # steady-state set); with the horizon over the slowest lag and the exact set it no longer
    # does, and the timing still closes the loop, as the flight will.
    open_loop = rate_offboard_controller(RESPONSE, CFG)
    open_loop.reset(np.zeros(6))
    open_statuses = {
        open_loop.step(Measurement(np.zeros(3), np.zeros(3)), np.array([0.05, 0.0, 0.0])).status
        for _ in range(100)
    }
    assert open_statuses == {"solved"}


def test_no_command_for_the_link_silence_limit_aborts_the_card() -> None:
    import dataclasses
    import time

    from coaxgcs.config import CONFIG_DIR
    from coaxgcs.link.runner import LinkRunner
    from coaxgcs.session.card import load_card
    from coaxgcs.session.events import ControlCycle
    from coaxgcs.session.machine import Phase, Session
    from coaxgcs.session.runner import FlightRunner

    card = load_card(CONFIG_DIR / "cards" / "short-roll-step-ardupilot.toml")
    session = Session(dataclasses.replace(card, mode="offboard"))
    loop = offboard_loop(
        rate_offboard_controller(RESPONSE, CFG), AIRFRAME, telemetry_period_s=0.01,
        clock=time.monotonic, rate_response=RESPONSE,
    )  # fmt: skip
    link = LinkRunner("udpin:127.0.0.1:14998")  # never started: nothing is sent anywhere
    runner = FlightRunner(link, session, AIRFRAME, loop=loop, vehicle=ArduPilotVehicle())
    now = time.monotonic()
    session.phase, session.armed_at_s = Phase.RUNNING, now - 1.0  # flying the card
    limit = card.limits.max_link_silence_s
    # Every sample already 0.2 s old when it is read: each cycle is held back as stale.
    for k in range(int(limit / 0.05) + 2):
        sample = AttitudeSample(now - 0.2, 10.0 + 0.05 * k, np.zeros(3), np.zeros(3))
        loop.vehicle_clock.observe(10.0 + 0.05 * k + 0.2, now)  # the vehicle's clock is ahead
        runner._control(ControlCycle(sample, np.zeros(3), 0.5), now)
        if session.phase is not Phase.RUNNING:
            break
    assert loop.counters.sent == 0 and loop.counters.stale > 0
    assert session.phase is Phase.SAFING
    assert session.reason.startswith("off-board commands: none sent for")
