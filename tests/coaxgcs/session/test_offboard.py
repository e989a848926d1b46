"""The off-board loop core with the real ESO + MPC: grid, staleness, fallbacks and the guard."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from coaxgcs.config import load_airframe, load_controller
from coaxgcs.session.events import AttitudeSample
from coaxgcs.session.offboard import (
    ActuatorCommand,
    OffboardLoop,
    expected_pwm_us,
    guard,
    offboard_controller,
)
from tests.coaxgcs.session.broken_controller import BrokenController
from tests.coaxgcs.session.fake_clock import FakeClock

AIRFRAME = load_airframe()
CFG = load_controller()
LIMIT = np.asarray(AIRFRAME.actuator.torque_limit_Nm)


def _sample(now: float, vt: float, roll: float = 0.0) -> AttitudeSample:
    return AttitudeSample(now, vt, np.array([roll, 0.0, 0.0]), np.zeros(3))


def _loop(controller=None, clock: FakeClock | None = None, **kw) -> tuple[OffboardLoop, FakeClock]:  # type: ignore[no-untyped-def]
    clock = clock or FakeClock()
    ctrl = controller or offboard_controller(AIRFRAME, CFG)
    loop = OffboardLoop(ctrl, AIRFRAME, telemetry_period_s=0.01, clock=clock, **kw)
    loop.reset()
    return loop, clock


def _feed(loop: OffboardLoop, clock: FakeClock, n: int, ref: float = 0.1, t0: float = 0.0):  # type: ignore[no-untyped-def]
    out = []
    for k in range(n):
        clock.t = t0 + 0.01 * k
        s = _sample(clock.t, 10.0 + t0 + 0.01 * k)
        out.append(loop.on_attitude(s, np.array([ref, 0.0, 0.0]), 0.01 * k))
    return out


def test_controller_runs_once_per_sample_period_on_the_vehicle_clock() -> None:
    loop, clock = _loop()
    results = _feed(loop, clock, 100)  # 1 s of 100 Hz telemetry, Ts = 0.05 s
    ran = [k for k, (_, rec) in enumerate(results) if rec is not None]
    assert ran == list(range(0, 100, 5))
    cmds = [cmd for cmd, _ in results if cmd is not None]
    assert len(cmds) == 20
    assert all(np.all(np.abs(c.controls) <= 1.0) for c in cmds)
    # Toward a positive roll reference the first command is a positive roll torque.
    assert cmds[0].controls[0] > 0


def test_record_holds_latency_solve_time_internals_and_expected_pwm() -> None:
    loop, clock = _loop()
    clock.per_call_s = 0.0004  # 0.4 ms per clock read: taken at +0.4, ready at +0.8 ms
    cmd, rec = loop.on_attitude(_sample(0.0, 1.0), np.array([0.1, 0.0, 0.0]), 0.0)
    assert isinstance(cmd, ActuatorCommand) and rec is not None and rec.sent
    assert rec.latency_s == pytest.approx(0.0008)
    assert rec.solve_time_s > 0 and rec.status == "solved" and rec.ok
    fields = rec.to_record()
    # Received at once (the least delay seen): the age at the ready time is the latency.
    assert fields["age_s"] == pytest.approx(0.0008)
    for key in (
        "d_hat_roll_rad_s2",
        "x_s_roll_rad",
        "y_s_roll_rad",
        "u_s_roll_Nm",
        "expected_p_rad_s",
        "expected_pwm_roll_us",
        "control_roll_norm",
        "u_roll_Nm",
    ):
        assert math.isfinite(fields[key]), key
    pwm = AIRFRAME.pwm
    assert fields["expected_pwm_roll_us"] == pytest.approx(
        pwm.neutral_us[0] + pwm.us_per_Nm[0] * cmd.u_Nm[0]
    )
    assert fields["control_roll_norm"] == pytest.approx(cmd.u_Nm[0] / LIMIT[0])


def test_stale_telemetry_gives_no_command() -> None:
    loop, clock = _loop()
    clock.t = 0.1  # taken 100 ms after it was received: older than one period (50 ms)
    cmd, rec = loop.on_attitude(_sample(0.0, 1.0), np.zeros(3), 0.0)
    assert cmd is None and rec is not None and not rec.sent and rec.reason.startswith("stale")
    # A fresh one is controlled; the same vehicle time again is not (never re-send).
    clock.t = 1.0
    cmd1, _ = loop.on_attitude(_sample(1.0, 2.0), np.zeros(3), 0.0)
    cmd2, rec2 = loop.on_attitude(_sample(1.0, 2.0), np.zeros(3), 0.0)
    assert cmd1 is not None and cmd2 is None
    assert rec2 is not None and "not newer" in rec2.reason
    assert loop.counters.stale == 2 and loop.counters.sent == 1


def test_command_ready_too_late_is_not_sent() -> None:
    loop, clock = _loop()
    clock.per_call_s = 0.03  # a 30 ms stall while solving: ready 60 ms after the sample
    cmd, rec = loop.on_attitude(_sample(0.0, 1.0), np.zeros(3), 0.0)
    assert cmd is None and rec is not None and "command ready" in rec.reason


@pytest.mark.parametrize(
    "bad",
    [np.array([np.nan, 0.0, 0.0]), np.array([0.0, np.inf, 0.0]), np.array([4.5, 0.0, 0.0])],
    ids=["nan", "inf", "out-of-range"],
)
def test_injected_solver_failure_never_reaches_the_vehicle(bad: np.ndarray) -> None:
    loop, clock = _loop(BrokenController(AIRFRAME, CFG, good_steps=4, bad=bad))
    results = _feed(loop, clock, 60)
    cmds = [cmd for cmd, _ in results if cmd is not None]
    recs = [rec for _, rec in results if rec is not None]
    assert len(cmds) == 4  # only the good steps went out
    assert all(np.isfinite(c.controls).all() and np.all(np.abs(c.controls) <= 1) for c in cmds)
    refused = [r for r in recs if not r.sent]
    assert len(refused) == len(recs) - 4 and all(r.reason.startswith("guard") for r in refused)
    assert loop.counters.guarded == len(refused)


def test_real_solver_failure_falls_back_within_bounds_and_is_logged() -> None:
    starved = dataclasses.replace(CFG, solver=dataclasses.replace(CFG.solver, max_iter=1))
    loop, clock = _loop(offboard_controller(AIRFRAME, starved))
    results = _feed(loop, clock, 50, ref=0.3)
    recs = [rec for _, rec in results if rec is not None]
    failed = [r for r in recs if not r.ok]
    assert failed, "one OSQP iteration should not solve Problem (10)"
    assert all(r.status != "solved" for r in failed)
    for cmd, _ in results:
        if cmd is not None:
            assert np.isfinite(cmd.controls).all() and np.all(np.abs(cmd.controls) <= 1.0)
    assert loop.counters.fallbacks == len(failed)


def test_nan_telemetry_falls_back_and_sends_only_a_finite_command() -> None:
    loop, _ = _loop()
    bad = AttitudeSample(0.0, 1.0, np.array([np.nan, 0.0, 0.0]), np.zeros(3))
    cmd, rec = loop.on_attitude(bad, np.zeros(3), 0.0)
    assert rec is not None and not rec.ok
    if cmd is not None:
        assert isinstance(cmd, ActuatorCommand)  # a torque loop
        assert np.isfinite(cmd.controls).all() and np.all(np.abs(cmd.controls) <= 1.0)


def test_guard_and_pwm_mapping() -> None:
    c, why = guard(np.array([2.0, -4.0, 1.0]), LIMIT)
    assert why == "" and c is not None and c.tolist() == pytest.approx([0.5, -1.0, 0.5])
    c, why = guard(np.array([4.0 * (1 + 2e-3), 0, 0]), LIMIT)
    assert c is None and "out of range" in why
    c, _ = guard(np.array([4.0 * (1 + 5e-4), 0, 0]), LIMIT)  # solver tolerance: clipped
    assert c is not None and c[0] == 1.0
    assert expected_pwm_us(np.array([0.0, 0, 0]), AIRFRAME.pwm)[0] == 1540.0
    assert expected_pwm_us(np.array([10.0, 0, 0]), AIRFRAME.pwm)[0] == AIRFRAME.pwm.max_us


def _stalled_backlog(loop: OffboardLoop, clock: FakeClock, stall_s: float) -> list[Any]:
    """1 s of 100 Hz telemetry read as it came, then ``stall_s`` of samples that waited in the
    socket buffer and are read all at once (observed first, as the runner reads a backlog)."""
    out = _feed(loop, clock, 100)
    t_read = 1.0 + stall_s  # the process runs again
    n = round(stall_s / 0.01)
    backlog = [_sample(t_read, 11.0 + 0.01 * k) for k in range(n)]
    for s in backlog:
        loop.observe(s)
    clock.t = t_read
    return out + [loop.on_attitude(s, np.array([0.1, 0.0, 0.0]), 1.0) for s in backlog]


@pytest.mark.parametrize("stall_s", [0.4, 2.0])
def test_a_backlog_after_a_stall_gives_one_command_from_the_newest_sample(stall_s: float) -> None:
    loop, clock = _loop()
    results = _stalled_backlog(loop, clock, stall_s)
    after = results[100:]
    cmds = [cmd for cmd, _ in after if cmd is not None]
    # One command, never a burst, from the newest sample (the vehicle's time now, within 10 ms).
    assert len(cmds) == 1
    assert cmds[0].vehicle_time_s == pytest.approx(11.0 + stall_s - 0.01)
    # Every control instant of the backlog older than the limit was skipped and counted once.
    stale = [rec for _, rec in after if rec is not None and not rec.sent]
    assert all(rec.reason.startswith("stale: sample") for rec in stale)
    assert all(rec.age_s > loop.stale_after_s for rec in stale)
    assert loop.counters.stale == len(stale)
    old_instants = (stall_s - loop.stale_after_s) / loop.period_s
    assert old_instants - 1 <= len(stale) <= old_instants + 1
    assert loop.counters.sent == 20 + 1
    # The control grid starts again at that sample: the next command is one period later.
    t0, vt0 = 1.0 + stall_s, 11.0 + stall_s - 0.01
    nxt = []
    for k in range(1, 11):
        clock.t = t0 + 0.01 * k
        cmd, _ = loop.on_attitude(_sample(clock.t, vt0 + 0.01 * k), np.zeros(3), 1.0)
        nxt += [] if cmd is None else [cmd.vehicle_time_s - vt0]
    assert nxt == pytest.approx([0.05, 0.10])


def test_age_is_judged_on_the_vehicle_clock_not_the_receive_time() -> None:
    # A sample read just now, but stamped 0.3 s before the vehicle's newest-known time plus the
    # local time passed: it waited in a buffer, it is old.
    loop, clock = _loop()
    _feed(loop, clock, 10)  # vehicle 10.00 .. 10.09 at local 0.00 .. 0.09
    clock.t = 0.5
    cmd, rec = loop.on_attitude(_sample(0.5, 10.2), np.zeros(3), 0.5)
    assert cmd is None and rec is not None and rec.reason.startswith("stale")
    assert rec.age_s == pytest.approx(0.3, abs=1e-3)  # less the drift allowance (1e-3 s/s)


def test_default_stale_limit_is_one_period_but_at_least_20_ms() -> None:
    import dataclasses

    from coaxgcs.session.offboard import default_stale_after_s

    assert default_stale_after_s(0.05) == 0.05  # the shipped 20 Hz loop: one period
    assert default_stale_after_s(0.01) == 0.02  # 100 Hz: not one 10 ms period
    fast = dataclasses.replace(CFG, sample_time_s=0.01)
    loop, clock = _loop(offboard_controller(AIRFRAME, fast))
    assert loop.stale_after_s == 0.02
    # The first sample sets the least delay; then one 15 ms older than that on the vehicle
    # clock is still controlled at 100 Hz (a 10 ms limit held it back), one 25 ms old is not.
    clock.t = 1.0
    cmd, _ = loop.on_attitude(_sample(1.0, 0.0), np.zeros(3), 0.0)
    assert cmd is not None
    clock.t = 1.025
    cmd, rec = loop.on_attitude(_sample(1.025, 0.01), np.zeros(3), 0.0)
    assert cmd is not None and rec is not None and rec.age_s == pytest.approx(0.015, abs=1e-4)
    clock.t = 1.045
    cmd, rec = loop.on_attitude(_sample(1.045, 0.02), np.zeros(3), 0.0)
    assert cmd is None and rec is not None and rec.reason.startswith("stale")
    assert rec.age_s == pytest.approx(0.025, abs=1e-4)


@pytest.mark.parametrize("heading_rad", [0.6, 3.1, -3.1])
def test_a_vehicle_at_any_heading_gets_a_calm_first_command_and_no_turn(
    heading_rad: float,
) -> None:
    # The card's yaw is the heading at arming (Session.reference_rad). The observer starts
    # from the first measured state: from level at yaw 0 it took a 35° heading (the 04:09 CI
    # run) for a disturbance of 38 and 45 rad/s², and its fallback pitched the vehicle 5°.
    # Near south the measured yaw wraps at ±pi around a reference on the other side.
    loop, clock = _loop()
    records = []
    for k in range(100):
        clock.t = 0.01 * k
        measured = math.remainder(heading_rad + 0.002 * math.sin(k), math.tau)
        s = AttitudeSample(clock.t, 10.0 + clock.t, np.array([0.0, 0.0, measured]), np.zeros(3))
        _cmd, rec = loop.on_attitude(s, np.array([0.0, 0.0, heading_rad]), clock.t)
        if rec is not None:
            records.append(rec)
    assert len(records) == 20 and all(r.ok for r in records)
    fields = [r.to_record() for r in records]
    for f in fields:
        assert abs(f["d_hat_pitch_rad_s2"]) < 1.0 and abs(f["d_hat_yaw_rad_s2"]) < 1.0, f
        # no turn to north, no kick: every torque a small share of its limit
        assert abs(f["control_yaw_norm"]) < 0.1 and abs(f["control_pitch_norm"]) < 0.1, f
