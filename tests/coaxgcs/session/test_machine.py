"""The session state machine against a fake vehicle on a fake clock."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coaxgcs.config import CONFIG_DIR, from_mapping
from coaxgcs.session.card import StepCard, load_card
from coaxgcs.session.events import (
    Arm,
    AttitudeSample,
    CommandResult,
    ControlCycle,
    Disarm,
    Mark,
    RequestStreams,
    RunCheck,
    SendAttitudeTarget,
    SetMode,
)
from coaxgcs.session.flight_limits import limit_exceeded
from coaxgcs.session.machine import Phase, Session, SessionTiming
from tests.coaxgcs.session.fake_vehicle import FakeVehicle, Run, drive

SHORT = CONFIG_DIR / "cards" / "short-roll-step.toml"


def _marks(run: Run, kind: str) -> list[Mark]:
    return [a for _, a in run.of(Mark) if isinstance(a, Mark) and a.kind == kind]


def _card(**changes: object) -> StepCard:
    base = {
        "name": "t",
        "settle_s": 0.5,
        "limits": {"max_link_silence_s": 0.2, "max_tracking_error_deg": 15.0},
        "roll": [
            {"kind": "step", "angle_deg": 8.0, "duration_s": 1.5},
            {"kind": "step", "angle_deg": 0.0, "duration_s": 1.5},
        ],
    }
    base.update(changes)
    return from_mapping(StepCard, base)


def test_offboard_card_completes_with_step_marks_and_disarms() -> None:
    card = load_card(SHORT)
    session = Session(card)
    vehicle = FakeVehicle()
    run = drive(session, vehicle)
    assert run.finished is not None and run.finished.outcome == "completed", run.finished
    assert [name for name, ok, _ in session.check_results if ok] == list(session.checks)
    assert [a.name for _, a in run.of(RunCheck) if isinstance(a, RunCheck)] == [
        "parameters_verified",
        "loop_timing",
    ]
    armed_at = session.armed_at_s
    assert armed_at is not None
    # Every maneuver start and end is marked at its card time (on the ground clock).
    starts, ends = _marks(run, "step_start"), _marks(run, "step_end")
    seq = session.sequence
    assert [m.now_s - armed_at for m in starts] == pytest.approx([m.start_s for m in seq.maneuvers])
    assert [m.now_s - armed_at for m in ends] == pytest.approx([m.end_s for m in seq.maneuvers])
    assert starts[0].data["to_rad"] == pytest.approx(math.radians(8.0))
    # One control cycle per fresh sample from armed to the end, and none after.
    cycles = run.of(ControlCycle)
    t_end = next(t for t, a in run.actions if isinstance(a, Mark) and a.kind == "card_complete")
    assert all(t <= t_end for t, _ in cycles)
    n_expected = (t_end - armed_at) * vehicle.rate_hz
    assert abs(len(cycles) - n_expected) <= 2
    stamps = [a.sample.vehicle_time_s for _, a in cycles if isinstance(a, ControlCycle)]
    assert len(set(stamps)) == len(stamps)  # never the same sample twice
    # The run ended in on-board hold and a disarm, and the vehicle is disarmed.
    kinds = [type(a) for t, a in run.actions if t >= t_end]
    assert SetMode in kinds and Disarm in kinds
    assert not vehicle.armed
    # The fake vehicle tracked the steps (the machine fed it the references).
    assert vehicle.roll == pytest.approx(0.0, abs=math.radians(1.0))


def test_onboard_card_streams_references_at_the_card_rate_and_uploads_gains() -> None:
    card = _card(mode="onboard", reference_rate_hz=50.0)
    session = Session(card)
    run = drive(session, FakeVehicle())
    assert run.finished is not None and run.finished.outcome == "completed"
    assert "gains_uploaded" in [a.name for _, a in run.of(RunCheck) if isinstance(a, RunCheck)]
    assert not run.of(ControlCycle)
    armed_at = session.armed_at_s
    assert armed_at is not None
    refs = [(t, a) for t, a in run.of(SendAttitudeTarget) if isinstance(a, SendAttitudeTarget)]
    flying = [t for t, a in refs if a.run_time_s >= 0]
    duration = session.sequence.end_s
    assert abs(len(flying) - duration * 50.0) <= 2
    gaps = np.diff(flying)
    assert gaps.max() == pytest.approx(0.02, abs=0.0015)
    # The reference carried is the card's at that time.
    mid = [a for _, a in refs if 0.6 <= a.run_time_s <= 1.9]
    assert all(a.reference_rad[0] == pytest.approx(math.radians(8.0)) for a in mid)


@pytest.mark.parametrize(
    ("vehicle", "check", "detail"),
    [
        (FakeVehicle(connected=False), "link_healthy", "link not connected"),
        (FakeVehicle(rate_hz=50.0), "message_rates", "ATTITUDE 50.0 Hz"),
        (FakeVehicle(failing_check="parameters_verified"), "parameters_verified", "MPC_N"),
        (FakeVehicle(tilt_rad=math.radians(12.0)), "vehicle_state", "not level"),
        (FakeVehicle(failing_check="disturbance_set"), "disturbance_set", "mismatch"),
    ],
    ids=["link", "rates", "params", "level", "disturbance"],
)
def test_failed_preflight_check_names_itself_and_never_arms(
    vehicle: FakeVehicle, check: str, detail: str
) -> None:
    session = Session(_card(disturbance={"kind": "fan"}))
    run = drive(session, vehicle)
    assert run.finished is not None and run.finished.outcome == "preflight_failed"
    assert f"preflight check {check} failed" in run.finished.reason
    assert detail in run.finished.reason
    assert not run.of(Arm) and not run.of(ControlCycle) and not vehicle.armed
    assert session.check_results[-1][:2] == (check, False)


@pytest.mark.parametrize("mode", ["onboard", "offboard"])
def test_an_armed_vehicle_is_refused_before_anything_is_uploaded(mode: str) -> None:
    # Issue 10 item 7c: the checks that change the vehicle (gain upload, disturbance set-up)
    # run only after those that can refuse without changing it.
    session = Session(_card(mode=mode, disturbance={"kind": "fan"}))
    vehicle = FakeVehicle(armed=True)
    run = drive(session, vehicle)
    assert run.finished is not None and run.finished.outcome == "preflight_failed"
    assert "vehicle_state failed: vehicle already armed" in run.finished.reason
    asked = [a.name for _, a in run.of(RunCheck) if isinstance(a, RunCheck)]
    assert "gains_uploaded" not in asked and "disturbance_set" not in asked


def test_checks_that_write_to_the_vehicle_come_last() -> None:
    from coaxgcs.session.preflight import preflight_checks

    for mode in ("onboard", "offboard"):
        names = preflight_checks(_card(mode=mode, disturbance={"kind": "fan"}))
        writes = [i for i, n in enumerate(names) if n in ("gains_uploaded", "disturbance_set")]
        assert writes and min(writes) > names.index("vehicle_state")
        assert min(writes) > names.index("parameters_verified")
        if mode == "offboard":
            assert min(writes) > names.index("loop_timing")


def test_rates_are_judged_only_once_measured_after_the_streams_were_requested() -> None:
    card = _card(telemetry_rate_hz=50.0)
    session = Session(card)
    first = session.start(0.0)[0]
    assert isinstance(first, RequestStreams)
    assert dict(first.rates_hz) == {
        "ATTITUDE": 50.0,
        "SERVO_OUTPUT_RAW": 50.0,
        "ATTITUDE_TARGET": 50.0,
    }
    # the vehicle already sends 50 Hz, but the link has not measured since asking until 2 s
    session = Session(card)
    run = drive(session, FakeVehicle(rate_hz=50.0, rates_measured_from_s=2.0))
    assert run.finished is not None and run.finished.outcome == "completed", run.finished
    passed = [m for m in _marks(run, "check_passed") if m.data.get("check") == "message_rates"]
    assert len(passed) == 1 and passed[0].now_s >= 2.0

    session = Session(card)
    run = drive(session, FakeVehicle(rate_hz=50.0, rates_measured_from_s=math.inf))
    assert run.finished is not None and run.finished.outcome == "preflight_failed"
    assert "message_rates failed: rates not measured yet since 50 Hz was asked" in (
        run.finished.reason
    )
    assert not run.of(Arm)


def test_failed_gain_upload_never_arms() -> None:
    vehicle = FakeVehicle(failing_check="gains_uploaded")
    run = drive(Session(_card(mode="onboard")), vehicle)
    assert run.finished is not None and "gains_uploaded failed" in run.finished.reason
    assert not run.of(Arm) and not run.of(SendAttitudeTarget)


def _abort_checks(run: Run, vehicle: FakeVehicle, reason: str) -> float:
    """The run aborted for ``reason`` into the safe state; returns the abort time."""
    assert run.finished is not None and run.finished.outcome == "aborted"
    assert reason in run.finished.reason
    t_abort = next(t for t, a in run.actions if isinstance(a, Mark) and a.kind == "abort")
    after = [a for t, a in run.actions if t >= t_abort]
    assert any(isinstance(a, SetMode) and a.mode == "hold" for a in after)
    assert any(isinstance(a, Disarm) for a in after)
    assert not [t for t, _ in run.of(ControlCycle) if t > t_abort]
    return t_abort


@pytest.mark.parametrize(
    ("kick_rad_s", "reason"),
    [(8.0, "limit: |roll|"), (40.0, "limit: |rate|")],
    ids=["roll", "rate"],
)
def test_limit_exceedance_aborts_to_safe_state(kick_rad_s: float, reason: str) -> None:
    vehicle = FakeVehicle(kick_at_s=0.0, kick_rad_s=kick_rad_s)
    session = Session(_card(limits={"max_abs_roll_deg": 20.0, "max_abs_rate_deg_s": 600.0}))
    vehicle.kick_at_s = 2.0  # during the run (preflight takes a few tenths of a second)
    run = drive(session, vehicle)
    _abort_checks(run, vehicle, reason)
    assert not vehicle.armed


def test_tracking_error_aborts() -> None:
    vehicle = FakeVehicle(natural_hz=0.05)  # too sluggish to follow the 8 deg step
    session = Session(_card(limits={"max_tracking_error_deg": 10.0, "max_abs_roll_deg": 40.0}))
    vehicle.kick_at_s, vehicle.kick_rad_s = 2.0, -1.0  # push it away from the reference
    run = drive(session, vehicle)
    _abort_checks(run, vehicle, "roll tracking error")


def test_link_loss_aborts_within_silence_plus_one_period() -> None:
    vehicle = FakeVehicle(silent_from_s=2.0)
    card = _card()
    run = drive(Session(card, SessionTiming(safing_give_up_s=2.0)), vehicle)
    t_abort = _abort_checks(run, vehicle, "link lost: no telemetry")
    last_sample = 2.0 - 1.0 / vehicle.rate_hz
    assert t_abort - last_sample <= card.limits.max_link_silence_s + 1.0 / vehicle.rate_hz
    assert t_abort - last_sample > card.limits.max_link_silence_s
    # The vehicle cannot answer: the session still ends, saying truthfully what is known.
    assert run.finished is not None
    assert "vehicle state unknown: link still down after 2.0 s" in run.finished.reason
    # HOLD and DISARM went out again and again into the outage (every 0.25 s), then stopped.
    disarms = [t for t, _ in run.of(Disarm)]
    assert len(disarms) == pytest.approx(2.0 / 0.25, abs=1) and disarms[-1] - t_abort < 2.0


@pytest.mark.parametrize("outage_s", [1.0, 2.0])
def test_safing_is_resent_through_an_outage_until_the_vehicle_confirms(outage_s: float) -> None:
    # The link goes both ways at 2 s and comes back: the HOLD and DISARM sent into the outage
    # are lost; the ones re-sent after it are confirmed by the vehicle itself.
    vehicle = FakeVehicle(silent_from_s=2.0, silent_until_s=2.0 + outage_s)
    session = Session(_card())
    run = drive(session, vehicle)
    assert run.finished is not None and run.finished.outcome == "aborted"
    assert "link lost" in run.finished.reason
    assert not vehicle.armed and vehicle.mode == "hold"
    assert session.safing is not None and session.safing.confirmed
    done = _marks(run, "disarmed")[0]
    assert done.text.startswith("vehicle confirmed HOLD + disarmed at +")
    after = session.safing.confirmed_after_s
    silence = _card().limits.max_link_silence_s  # the abort comes after it, the regain later
    assert after is not None and outage_s - silence < after <= outage_s - silence + 0.25 + 0.01
    # Only what the vehicle heard counts: commands went out during the outage too.
    sent = [t for t, _ in run.of(Disarm)]
    assert sum(2.0 <= t < 2.0 + outage_s for t in sent) >= 2


def test_safing_refused_disarm_is_reported_not_taken_for_safe() -> None:
    class NoDisarm(FakeVehicle):
        def apply(self, action, now):  # type: ignore[no-untyped-def]
            if isinstance(action, Disarm):
                return [CommandResult(now, "disarm", False, "MAV_RESULT_DENIED")]
            return super().apply(action, now)

    vehicle = NoDisarm()
    session = Session(_card(), SessionTiming(safing_give_up_s=1.0))
    run = drive(session, vehicle, abort_at_s=1.8)
    assert run.finished is not None and run.finished.outcome == "aborted"
    assert session.safing is not None and not session.safing.confirmed
    assert "did not confirm disarm within 1.0 s (disarm refused: MAV_RESULT_DENIED)" in (
        run.finished.reason
    )
    assert vehicle.armed and vehicle.mode == "hold"


def test_link_report_disconnected_aborts() -> None:
    vehicle = FakeVehicle()
    session = Session(_card())
    run_partial = drive(session, vehicle, until_s=1.5)
    assert session.phase in (Phase.SETTLING, Phase.RUNNING)
    vehicle.connected = False
    run = drive_continue(session, vehicle, run_partial, from_s=1.5)
    _abort_checks(run, vehicle, "link lost: no heartbeat")


def drive_continue(session: Session, vehicle: FakeVehicle, run: Run, *, from_s: float) -> Run:
    """Keep driving a session that :func:`drive` left unfinished."""
    from coaxgcs.session.events import Finished, Tick

    actions = list(run.actions)
    finished = None
    now = from_s
    while finished is None and now < from_s + 10:
        now += 0.001
        queue = [e for ev in [*vehicle.step(now, 0.001), Tick(now)] for e in session.handle(ev)]
        while queue:
            a = queue.pop(0)
            actions.append((now, a))
            if isinstance(a, Finished):
                finished = a
            for ev in vehicle.apply(a, now):
                queue.extend(session.handle(ev))
    return Run(actions, finished)


def test_operator_abort_mid_run_leaves_vehicle_safe() -> None:
    vehicle = FakeVehicle()
    run = drive(Session(_card()), vehicle, abort_at_s=1.8)
    _abort_checks(run, vehicle, "operator abort (test)")
    assert not vehicle.armed and vehicle.mode == "hold"


def test_operator_abort_in_preflight_never_arms() -> None:
    vehicle = FakeVehicle(failing_check=None)
    run = drive(Session(_card()), vehicle, abort_at_s=0.001)
    assert run.finished is not None and run.finished.outcome == "aborted"
    assert not run.of(Arm) and not vehicle.armed


def test_arming_refused_aborts_with_the_vehicles_reason() -> None:
    vehicle = FakeVehicle(refuse_arm="pre-arm: attitude not level")
    run = drive(Session(_card()), vehicle)
    assert run.finished is not None and run.finished.outcome == "aborted"
    assert "arming refused: pre-arm: attitude not level" in run.finished.reason
    assert not run.of(ControlCycle)


def test_vehicle_failsafe_out_of_offboard_aborts() -> None:
    vehicle = FakeVehicle(failsafe_at_s=2.2)
    run = drive(Session(_card()), vehicle)
    _abort_checks(run, vehicle, "left offboard mode for hold")


def test_hold_on_abort_stays_armed_in_onboard_hold() -> None:
    vehicle = FakeVehicle()
    run = drive(Session(_card(on_abort="hold")), vehicle, abort_at_s=1.8)
    assert run.finished is not None and run.finished.outcome == "aborted"
    assert not run.of(Disarm)
    assert vehicle.armed and vehicle.mode == "hold"


def test_onboard_mode_is_confirmed_by_the_ack_sent_with_arming() -> None:
    # The vehicle boots in another mode; its 1 Hz heartbeat would confirm on-board only later.
    vehicle = FakeVehicle(heartbeat_hz=0.2)
    vehicle.mode = "neutral"
    run = drive(Session(_card(mode="onboard")), vehicle)
    assert run.finished is not None and run.finished.outcome == "completed", run.finished


def test_vehicle_that_never_enters_offboard_aborts() -> None:
    class StubbornVehicle(FakeVehicle):
        def apply(self, action, now):  # type: ignore[no-untyped-def]
            if isinstance(action, SetMode) and action.mode == "offboard":
                return []  # neither switches nor answers
            return super().apply(action, now)

    run = drive(Session(_card()), StubbornVehicle())
    assert run.finished is not None and run.finished.outcome == "aborted"
    assert "did not enter offboard mode within 1.5 s" in run.finished.reason


def test_input_rate_drop_is_asked_again_and_the_card_goes_on_when_it_is_back() -> None:
    vehicle = FakeVehicle(rate_drop_at_s=2.0, dropped_rate_hz=10.0)
    run = drive(Session(_card()), vehicle)
    assert run.finished is not None and run.finished.outcome == "completed", run.finished
    short = _marks(run, "rate_shortfall")
    assert len(short) == 1 and "below 90 Hz (90 % of 100 Hz)" in short[0].text
    # Noticed within the window of vehicle time plus one slow sample, then asked again.
    assert 2.0 < short[0].now_s <= 2.0 + 0.2 + 0.1 + 0.01
    again = [(t, a) for t, a in run.of(RequestStreams) if isinstance(a, RequestStreams) and a.again]
    assert len(again) == 1 and again[0][0] == short[0].now_s
    assert _marks(run, "rate_recovered")


def test_input_rate_not_back_in_time_aborts_to_hold() -> None:
    vehicle = FakeVehicle(rate_drop_at_s=2.0, dropped_rate_hz=10.0, restores_on_request=False)
    session = Session(_card())
    run = drive(session, vehicle)
    t_abort = _abort_checks(run, vehicle, "telemetry rate: ATTITUDE at")
    short = _marks(run, "rate_shortfall")[0]
    recovery = session.timing.rate_recovery_s
    assert recovery < t_abort - short.now_s <= recovery + 0.002  # the next tick after it
    assert not vehicle.armed and vehicle.mode == "hold"


def test_offboard_preflight_refuses_a_loop_too_slow_for_the_vehicle_timeout() -> None:
    vehicle = FakeVehicle(failing_check="loop_timing")
    session = Session(_card())
    run = drive(session, vehicle)
    assert run.finished is not None and run.finished.outcome == "preflight_failed"
    assert "preflight check loop_timing failed" in run.finished.reason
    assert not run.of(Arm) and not vehicle.armed
    # Only after the parameters (it needs FS_OFFB_TO_MS); on-board cards do not run it.
    assert session.checks.index("loop_timing") == session.checks.index("parameters_verified") + 1
    assert "loop_timing" not in Session(_card(mode="onboard")).checks


@pytest.mark.parametrize("mode", ["offboard", "onboard"])
def test_the_card_holds_the_heading_the_vehicle_armed_at(mode: str) -> None:
    # Yaw 0 is north: a card's yaw taken as absolute turned the vehicle to it at the start.
    heading = math.radians(-170.0)
    session = Session(_card(mode=mode))
    run = drive(session, FakeVehicle(yaw_rad=heading))
    assert run.finished is not None and run.finished.outcome == "completed", run.finished
    assert session.heading_rad == pytest.approx(heading)
    kind = ControlCycle if mode == "offboard" else SendAttitudeTarget
    refs = [
        a.reference_rad for _, a in run.of(kind) if isinstance(a, ControlCycle | SendAttitudeTarget)
    ]
    assert refs and all(r[2] == pytest.approx(heading) for r in refs)
    assert max(abs(r[0]) for r in refs) == pytest.approx(math.radians(8.0))  # roll as carded


def test_yaw_tracking_error_is_judged_across_the_wrap() -> None:
    # A card that moves yaw, flown at a heading near south: 179° against -179° is 2° off.
    card = _card(yaw=[{"kind": "step", "angle_deg": 2.0, "duration_s": 1.5}])
    sample = AttitudeSample(0.0, 1.0, np.array([0.0, 0.0, math.radians(-179.0)]), np.zeros(3))
    near = np.array([0.0, 0.0, math.radians(179.0)])
    assert limit_exceeded(card, sample, near, (2,)) == ""
    far = np.array([0.0, 0.0, math.radians(150.0)])
    assert "yaw tracking error 31.0 deg" in limit_exceeded(card, sample, far, (2,))
