"""The rate-commanded model and the ESO + steady-state MPC on it, in closed loop.

The plant is :class:`RateLoopPlant` (RK4, the delay as a queue of past commands); the
controller is the real ESO, the real Problem (10) on OSQP and the delay predictor.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controller.params import ControllerConfig
from controller.rate_eso_mpc import RateEsoMpcController
from controller.rate_model import RateCommandedModel, RateLoopPlant, RateResponse
from controller.types import Measurement


def test_model_derivatives_and_steady_input() -> None:
    model = RateCommandedModel((0.05, 0.06, 0.08))
    x = np.array([0.3, -0.2, 0.5, 0.4, -0.7, 0.2])
    u = np.array([0.5, -0.1, 0.3])
    d = np.array([2.0, -1.0, 0.5])
    eps = 1e-6
    numeric = np.column_stack(
        [(model.f(x + eps * e, u, d) - model.f(x - eps * e, u, d)) / (2 * eps) for e in np.eye(6)]
    )
    assert np.allclose(model.jacobian_x(x), numeric, atol=1e-7)
    assert np.allclose(model.linearize(x).B @ u, model.f(x, u) - model.f(x, np.zeros(3)))
    # rates follow the command through the lag; zero rates are held by u = -tau d = -J d
    assert np.allclose(model.f(np.zeros(6), u)[3:], u / model.tau)
    assert np.array_equal(model.J, model.tau)
    held = model.f(np.array([0.2, 0.1, 0.0, 0, 0, 0]), -model.J * d, d)
    assert np.allclose(held, 0.0)


def test_plant_delays_the_command_by_whole_integration_steps() -> None:
    plant = RateLoopPlant(RateResponse((0.05, 0.05, 0.05), (0.05, 0.0, 0.1)), Ts=0.05)
    plant.step(np.array([1.0, 1.0, 1.0]))
    p, q, r = plant.x[3:]
    assert p == 0.0 and r == 0.0  # still in flight
    assert q == pytest.approx(1.0 - np.exp(-1.0), rel=1e-4)  # one lag constant of response
    plant.step(np.array([1.0, 1.0, 1.0]))
    assert plant.x[3] == pytest.approx(1.0 - np.exp(-1.0), rel=1e-4) and plant.x[5] == 0.0


def _fly(
    ctrl: RateEsoMpcController, plant: RateLoopPlant, d: np.ndarray, seconds: float
) -> dict[str, np.ndarray]:
    n = round(seconds / ctrl.sample_time_s)
    t = np.arange(n) * ctrl.sample_time_s
    ref = np.zeros((n, 3))
    ref[t >= 1.0, 0] = 0.2  # a roll step at 1 s
    x, cmd, d_hat, ok = np.zeros((n, 6)), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n, bool)
    for k in range(n):
        x[k] = plant.x
        out = ctrl.step(Measurement(plant.x[:3].copy(), plant.x[3:].copy()), ref[k])
        cmd[k], d_hat[k], ok[k] = out.rate_cmd_rad_s, out.d_hat, out.ok
        plant.step(out.rate_cmd_rad_s, d)
    return {"t": t, "ref": ref, "x": x, "cmd": cmd, "d_hat": d_hat, "ok": ok}


@pytest.mark.parametrize(
    ("plant_response", "label"),
    [
        (RateResponse((0.05, 0.05, 0.08), (0.05, 0.05, 0.05)), "as modelled"),
        # the vehicle 30 % slower than its profile and a delay of 0.4 periods the model rounds
        # away: the ESO takes up the mismatch as disturbance and the loop stays offset-free
        (RateResponse((0.065, 0.065, 0.104), (0.07, 0.07, 0.07)), "mismatched"),
    ],
)
def test_closed_loop_tracks_a_roll_step_offset_free_under_a_constant_disturbance(
    plant_response: RateResponse, label: str
) -> None:
    cfg = ControllerConfig()
    profile = RateResponse((0.05, 0.05, 0.08), (0.05, 0.05, 0.05), (3.0, 3.0, 1.5))
    ctrl = RateEsoMpcController(profile, cfg)
    assert ctrl.delay_steps == (1, 1, 1)
    plant = RateLoopPlant(plant_response, cfg.sample_time_s)
    d = np.array([3.0, -2.0, 1.0])  # rad/s² on the rate rows (a constant fan)
    run = _fly(ctrl, plant, d, seconds=8.0)
    late = run["t"] >= 6.0
    err = run["x"][late, :3] - run["ref"][late]
    assert np.max(np.abs(err)) < 1e-3, (label, np.max(np.abs(err), axis=0))
    assert np.all(run["ok"]) and ctrl.failures == 0
    assert np.all(np.isfinite(run["cmd"]))
    assert np.all(np.abs(run["cmd"]) <= np.array(profile.rate_limit_rad_s) + 1e-9)
    # it really moved: 90 % of the step within 1.5 s of the step
    rose = run["t"][(run["t"] >= 1.0) & (run["x"][:, 0] >= 0.18)]
    assert rose.size and rose[0] - 1.0 < 1.5
    if label == "as modelled":
        # the estimate is the true disturbance once settled (no other mismatch to absorb)
        assert np.allclose(run["d_hat"][late].mean(axis=0), d, rtol=0.02)


def test_without_the_disturbance_estimate_the_same_loop_keeps_an_offset() -> None:
    # The check on the previous test: with the plan blind to d (the model-based baseline: the
    # observer runs, the MPC is told zero), the same disturbance leaves a steady roll error.
    cfg = ControllerConfig()
    profile = RateResponse((0.05, 0.05, 0.08), (0.05, 0.05, 0.05))
    ctrl = RateEsoMpcController(profile, cfg, use_disturbance_estimate=False)
    plant = RateLoopPlant(profile, cfg.sample_time_s)
    d = np.array([3.0, 0.0, 0.0])
    run = _fly(ctrl, plant, d, seconds=8.0)
    late = run["t"] >= 6.0
    assert np.min(np.abs(run["x"][late, 0] - 0.2)) > 5e-3
    assert np.allclose(run["d_hat"][late, 0].mean(), 3.0, rtol=0.05)  # it saw d, unused


def test_bad_measurement_gives_the_fallback_within_bounds() -> None:
    cfg = dataclasses.replace(ControllerConfig(), sample_time_s=0.02)
    ctrl = RateEsoMpcController(RateResponse(), cfg)
    out = ctrl.step(Measurement(np.array([np.nan, 0, 0]), np.zeros(3)), np.zeros(3))
    assert not out.ok and "invalid measurement" in out.status
    assert np.all(np.isfinite(out.rate_cmd_rad_s))
    assert np.all(np.abs(out.rate_cmd_rad_s) <= np.array(RateResponse().rate_limit_rad_s))


def test_a_disturbance_beyond_what_the_bounds_hold_keeps_the_soft_terminal_feasible() -> None:
    # ArduPilot's coax SITL (2026-12-20): yaw lag 0.5 s and commands bounded to 0.5 rad/s hold
    # |d| < 0.98 rad/s² at most (u = -tau d). Under a 2 rad/s² yaw disturbance no command stops
    # the yaw, so Problem (10)'s terminal constraint (rates zero at N) cannot hold; but with
    # d_hat as it is the steady-state set was empty too, the soft-terminal fallback infeasible
    # as well, and old shifted plans were sent. Planned against the holdable part, the soft
    # terminal solves every step and the yaw command sits at its bound (the best the vehicle
    # can do; spinning at 0.5 rad/s, the roll step is not held: that is not asked here). On the
    # rate model's exact steady-state set (zero rates, u_s = -tau d): the paper's linearized set
    # at a state spinning at 0.5 rad/s carries the kinematics' affine term, and still sends
    # shifted plans there.
    cfg = ControllerConfig()
    profile = RateResponse((0.07, 0.08, 0.5), (0.05, 0.05, 0.1), (3.0, 3.0, 0.5))
    for steady_state_set in ("exact",):
        c = dataclasses.replace(
            cfg, mpc=dataclasses.replace(cfg.mpc, steady_state_set=steady_state_set)
        )
        ctrl = RateEsoMpcController(profile, c)
        plant = RateLoopPlant(profile, c.sample_time_s)
        d = np.array([0.0, 0.0, 2.0])
        n = round(6.0 / c.sample_time_s)
        fallbacks: set[str | None] = set()
        cmd, roll, d_hat = np.zeros((n, 3)), np.zeros(n), np.zeros((n, 3))
        for k in range(n):
            ref = np.array([0.2 if k * c.sample_time_s >= 1.0 else 0.0, 0.0, 0.0])
            out = ctrl.step(Measurement(plant.x[:3].copy(), plant.x[3:].copy()), ref)
            assert ctrl.last_solution is not None
            if k * c.sample_time_s >= 0.5:  # the observer has seen the disturbance
                fallbacks.add(ctrl.last_solution.fallback)
            cmd[k], d_hat[k] = out.rate_cmd_rad_s, out.d_hat
            plant.step(out.rate_cmd_rad_s, d)
            roll[k] = plant.x[0]
        assert fallbacks <= {None, "soft_terminal"}, (steady_state_set, fallbacks)
        assert np.all(np.abs(cmd) <= np.array(profile.rate_limit_rad_s) + 1e-9)
        late = slice(round(4.0 / c.sample_time_s), n)
        assert np.allclose(cmd[late, 2], -0.5, atol=1e-3)  # yaw held back at the bound
        assert np.all(np.isfinite(roll))
        assert d_hat[late, 2].mean() == pytest.approx(2.0, rel=0.05)  # reported unclipped


def test_holdable_disturbance_clips_to_the_steady_input_bound() -> None:
    from controller.rate_eso_mpc import holdable_disturbance

    tau, limit = np.array([0.1, 0.1, 0.5]), np.array([3.0, 3.0, 0.5])
    d = np.array([10.0, -40.0, 2.0])
    out = holdable_disturbance(d, tau, limit, 0.98)
    assert np.allclose(out, [10.0, -29.4, 0.98])
    nan = holdable_disturbance(np.array([np.nan, 0.0, 0.0]), tau, limit, 0.98)
    assert np.isnan(nan[0])  # left for the MPC to refuse, not turned into a number
