"""The ESO-LTV-MPC baseline: its QP against a direct KKT solve, tracking, and infeasibility."""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np
import pytest

from controller import metrics
from controller.ltv_mpc import EsoLtvMpcController, LtvTrackingMpc
from controller.model import CoaxialAttitudeModel, discretize
from controller.params import ControllerConfig, MpcConfig, RigidBody, SolverConfig
from controller.sim import simulate

MODEL = CoaxialAttitudeModel(RigidBody().inertia_kg_m2)
TIGHT = SolverConfig(eps_abs=1e-9, eps_rel=1e-9, max_iter=100000)
TS = 0.05


def condensed_kkt_first_input(
    x_t: np.ndarray, d_hat: np.ndarray, y_ref: np.ndarray, mpc: MpcConfig
) -> np.ndarray:
    """The same problem written over the inputs only, solved with one KKT system (no bounds)."""
    N = mpc.horizon
    dm = discretize(MODEL.linearize(x_t), TS)
    w = dm.c + dm.Gd @ d_hat
    Q, R = np.diag(mpc.q_diag), np.diag(mpc.r_diag)
    x_r = np.concatenate([y_ref, np.zeros(3)])
    u_r = -MODEL.J * d_hat
    # x_k = F[k] x_t + G[k] U + h[k]
    F, G, h = [np.eye(6)], [np.zeros((6, 3 * N))], [np.zeros(6)]
    for k in range(N):
        Gk = dm.Ad @ G[k]
        Gk[:, 3 * k : 3 * k + 3] += dm.Bd
        F.append(dm.Ad @ F[k])
        G.append(Gk)
        h.append(dm.Ad @ h[k] + w)
    H = np.kron(np.eye(N), R)
    f = -np.kron(np.eye(N), R) @ np.tile(u_r, N)
    for k in range(N):
        off = F[k] @ x_t + h[k] - x_r
        H += G[k].T @ Q @ G[k]
        f += G[k].T @ Q @ off
    Aeq = G[N]
    beq = x_r - F[N] @ x_t - h[N]
    kkt = np.block([[H, Aeq.T], [Aeq, np.zeros((6, 6))]])
    sol = np.linalg.solve(kkt, np.concatenate([-f, beq]))
    return sol[:3]


def test_qp_matches_a_direct_kkt_solve_when_bounds_are_inactive() -> None:
    mpc = MpcConfig()
    x_t = np.array([0.02, -0.01, 0.03, 0.1, -0.05, 0.02])
    d_hat = np.array([0.3, -0.2, 0.1])
    y_ref = np.array([0.05, 0.02, 0.04])
    sol = LtvTrackingMpc(MODEL, mpc, TIGHT, TS).solve(x_t, d_hat, y_ref)
    assert sol.ok and sol.status == "solved"
    want = condensed_kkt_first_input(x_t, d_hat, y_ref, mpc)
    assert np.all(np.abs(want) < 0.5 * np.array(mpc.input_limit_Nm))  # bounds inactive
    np.testing.assert_allclose(sol.u, want, atol=1e-6)
    np.testing.assert_allclose(sol.x_plan[-1], np.concatenate([y_ref, np.zeros(3)]), atol=1e-7)
    np.testing.assert_allclose(sol.u_r, -MODEL.J * d_hat)


def test_bounds_hold_when_active() -> None:
    mpc = MpcConfig(input_limit_Nm=(3.0, 3.0, 3.0))
    sol = LtvTrackingMpc(MODEL, mpc, TIGHT, TS).solve(
        np.zeros(6), np.zeros(3), np.array([0.3, 0.0, 0.0])
    )
    assert sol.ok
    assert np.all(np.abs(sol.u_plan) <= 3.0 + 1e-9)
    assert np.max(np.abs(sol.u_plan[:, 0])) > 3.0 - 1e-3  # the bound is reached


def test_closed_loop_tracks_the_paper_step_from_the_offset_start() -> None:
    ctrl = EsoLtvMpcController.from_config(RigidBody(), ControllerConfig())
    ref = np.array([0.5, 0.2, 0.4])
    r = simulate(
        MODEL,
        ctrl,
        reference_rad=ref,
        duration_s=3.0,
        x0=np.array([-0.15, -0.05, 0.0, 0.0, 0.0, 0.0]),
        input_limit_Nm=np.full(3, 8.0),
    )
    assert r.failures == 0
    for i in range(3):
        ts = metrics.settling_time(r.t, r.x[:, i], ref[i], r.x[0, i], 0.02)
        assert ts is not None and ts < 1.0
    assert np.all(np.abs(r.u) <= 8.0)


def infeasible_setup(fallback: str) -> tuple[LtvTrackingMpc, np.ndarray, np.ndarray]:
    mpc = MpcConfig(input_limit_Nm=(2.0, 2.0, 2.0), fallback=fallback)  # type: ignore[arg-type]
    x0 = np.array([-0.15, -0.05, 0.0, 0.0, 0.0, 0.0])
    return LtvTrackingMpc(MODEL, mpc, SolverConfig(), TS), x0, np.array([0.5, 0.2, 0.4])


def test_infeasible_terminal_constraint_gives_status_and_safe_input() -> None:
    ltv, x0, ref = infeasible_setup("shifted_plan")
    d_hat = np.array([0.5, 0.0, -0.5])
    sol = ltv.solve(x0, d_hat, ref)
    assert not sol.ok
    assert "infeasible" in sol.status and sol.status.endswith("safe input")
    np.testing.assert_allclose(sol.u, -MODEL.J * d_hat)  # u_r: no plan to shift yet
    assert np.isfinite(sol.u).all() and np.all(np.abs(sol.u) <= 2.0)


def test_infeasible_after_a_plan_shifts_that_plan() -> None:
    ltv, x0, ref = infeasible_setup("shifted_plan")
    good = ltv.solve(np.concatenate([ref - 0.01, np.zeros(3)]), np.zeros(3), ref)
    assert good.ok
    bad = ltv.solve(x0, np.zeros(3), ref)
    assert not bad.ok and bad.status.endswith("shifted plan")
    np.testing.assert_allclose(bad.u, good.u_plan[1])


def test_soft_terminal_fallback_moves_towards_the_reference() -> None:
    ltv, x0, ref = infeasible_setup("soft_terminal")
    sol = ltv.solve(x0, np.zeros(3), ref)
    assert not sol.ok and sol.status.endswith("soft terminal")
    assert np.all(np.abs(sol.u) <= 2.0 + 1e-9)
    assert np.all(sol.u > 0.1)  # every axis pushed up towards the reference


def test_non_finite_state_never_reaches_the_solver() -> None:
    ltv, _x0, ref = infeasible_setup("soft_terminal")
    sol = ltv.solve(np.full(6, np.nan), np.zeros(3), ref)
    assert not sol.ok and sol.status.startswith("invalid input")
    assert np.isfinite(sol.u).all()
    ctrl = EsoLtvMpcController.from_config(RigidBody(), ControllerConfig())
    ctrl.reset(np.zeros(6))
    from controller.types import Measurement

    out = ctrl.step(Measurement(np.array([np.nan, 0.0, 0.0]), np.zeros(3)), ref)
    assert np.isfinite(out.u_Nm).all() and np.all(np.abs(out.u_Nm) <= 8.0)


def test_without_terminal_constraint_it_is_the_other_classic_form() -> None:
    mpc = MpcConfig()
    hard = LtvTrackingMpc(MODEL, mpc, TIGHT, TS, terminal=True)
    free = LtvTrackingMpc(MODEL, mpc, TIGHT, TS, terminal=False)
    ref = np.array([0.5, 0.2, 0.4])
    a, b = hard.solve(np.zeros(6), np.zeros(3), ref), free.solve(np.zeros(6), np.zeros(3), ref)
    assert a.ok and b.ok
    np.testing.assert_allclose(a.x_plan[-1][:3], ref, atol=1e-6)
    assert np.linalg.norm(b.x_plan[-1][:3] - ref) > 0.05  # not forced to the reference
    assert np.all(np.abs(b.u) < np.abs(a.u))  # gentler without the terminal equality


@pytest.mark.parametrize("measured", ["angles", "angles_and_rates"])
def test_x_t_follows_initial_state(measured: Literal["angles", "angles_and_rates"]) -> None:
    cfg = ControllerConfig()
    cfg = dataclasses.replace(cfg, eso=dataclasses.replace(cfg.eso, measured=measured))
    ctrl = EsoLtvMpcController.from_config(RigidBody(), cfg)
    ctrl.reset(np.zeros(6))
    from controller.types import Measurement

    meas = Measurement(np.array([0.01, 0.0, 0.0]), np.array([0.5, 0.0, 0.0]))
    out = ctrl.step(meas, np.zeros(3))
    assert out.x_hat is not None
    if measured == "angles_and_rates":  # "auto": the measurement
        np.testing.assert_allclose(out.x_hat[3:], [0.5, 0.0, 0.0])
    else:  # "auto" with angles only: the ESO's estimate, not the (unmeasured) rate
        assert abs(out.x_hat[3] - 0.5) > 1e-3


def test_riccati_terminal_cost_is_the_lqr_near_hover() -> None:
    """With P from the DARE of the hover model and no active bound, the finite-horizon MPC's
    first input is the infinite-horizon LQR's, ``u = -K (x - x_r)``."""
    import scipy.linalg

    from controller.ltv_mpc import riccati_terminal_weight

    mpc = MpcConfig()
    P = riccati_terminal_weight(MODEL, mpc, TS)
    dm = discretize(MODEL.linearize(np.zeros(6)), TS)
    Q, R = np.diag(mpc.q_diag), np.diag(mpc.r_diag)
    A, B = dm.Ad, dm.Bd
    residual = A.T @ P @ A - A.T @ P @ B @ np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A) + Q - P
    assert np.abs(residual).max() < 1e-6 * np.abs(P).max()
    np.testing.assert_allclose(P, scipy.linalg.solve_discrete_are(A, B, Q, R), rtol=1e-9)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    ref = np.array([0.02, -0.01, 0.015])  # small: no bound is active
    lqr = LtvTrackingMpc(MODEL, mpc, TIGHT, TS, terminal="riccati")
    sol = lqr.solve(np.zeros(6), np.zeros(3), ref)
    assert sol.ok
    np.testing.assert_allclose(
        sol.u, -K @ (np.zeros(6) - np.concatenate([ref, np.zeros(3)])), atol=1e-5
    )
    # The equality form is a different (dead-beat like) law: larger first inputs.
    hard = LtvTrackingMpc(MODEL, mpc, TIGHT, TS, terminal=True).solve(np.zeros(6), np.zeros(3), ref)
    assert np.all(np.abs(hard.u) > np.abs(sol.u))


def test_riccati_form_in_study_1_settles_without_fallbacks() -> None:
    cfg = ControllerConfig()
    cfg = dataclasses.replace(cfg, ltv_mpc=dataclasses.replace(cfg.ltv_mpc, terminal="riccati"))
    ctrl = EsoLtvMpcController.from_config(RigidBody(), cfg)
    from controller.disturbance import paper_disturbance

    r = simulate(
        MODEL,
        ctrl,
        reference_rad=[0.5, 0.2, 0.4],
        duration_s=6.0,
        disturbance=paper_disturbance(),
        input_limit_Nm=cfg.mpc.input_limit_Nm,
    )
    assert r.failures == 0
    for i, y_r in enumerate((0.5, 0.2, 0.4)):
        ts = metrics.settling_time(r.t, r.x[:, i], y_r, 0.0, 0.05)
        assert ts is not None and 0.5 < ts < 1.5  # not dead-beat (the equality form: 0.25-0.4 s)
