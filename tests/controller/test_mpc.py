"""The steady-state MPC (Problem 10) on OSQP, and the fixed-pattern QP helpers under it."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
import scipy.sparse as sp

from controller.model import C_OUT, CoaxialAttitudeModel, DiscreteModel, discretize
from controller.mpc import SteadyStateMPC
from controller.params import ControllerConfig, MpcConfig, SolverConfig
from controller.qp import FixedPatternQP, SparsityPattern

J = (0.0768, 0.0775, 0.0361)
TS = 0.05
TIGHT = SolverConfig(eps_abs=1e-9, eps_rel=1e-9, max_iter=100000)
X_MOVING = np.array([0.05, -0.04, 0.1, 0.3, -0.2, 0.25])
D_HAT = np.array([0.4, -0.3, 0.2])


@pytest.fixture(scope="module")
def model() -> CoaxialAttitudeModel:
    return CoaxialAttitudeModel(J)


def kkt_solution(
    dm: DiscreteModel,
    cfg: MpcConfig,
    x0: np.ndarray,
    d: np.ndarray,
    y_ref: np.ndarray,
    Jv: np.ndarray,
) -> dict[str, np.ndarray]:
    """Problem (10) without the input bounds, solved from its KKT system with dense numpy.

    Built independently of controller.mpc: x_0 substituted, variables
    ``[u_0..u_{N-1}, x_1..x_N, x_s, u_s, y_s]``.
    """
    N = cfg.horizon
    nu, nx = 3, 6
    iu = [np.arange(nu) + nu * k for k in range(N)]
    ix: list[Any] = [None] + [nu * N + nx * (k - 1) + np.arange(nx) for k in range(1, N + 1)]
    base = nu * N + nx * N
    ixs, ius, iys = base + np.arange(6), base + 6 + np.arange(3), base + 9 + np.arange(3)
    n = base + 12
    Q, R, S = np.diag(cfg.q_diag), np.diag(cfg.r_diag), np.diag(cfg.s_diag)
    H = np.zeros((n, n))
    g = np.zeros(n)
    # k = 0 state term: |x0 - xs|_Q^2 = xs'Q xs - 2 x0'Q xs + const
    H[np.ix_(ixs, ixs)] += Q
    g[ixs] += -Q @ x0
    for k in range(1, N):
        a, b = ix[k], ixs
        H[np.ix_(a, a)] += Q
        H[np.ix_(b, b)] += Q
        H[np.ix_(a, b)] -= Q
        H[np.ix_(b, a)] -= Q
    for k in range(N):
        a, b = iu[k], ius
        H[np.ix_(a, a)] += R
        H[np.ix_(b, b)] += R
        H[np.ix_(a, b)] -= R
        H[np.ix_(b, a)] -= R
    H[np.ix_(iys, iys)] += S
    g[iys] += -S @ y_ref
    w = dm.c + dm.Gd @ d
    rows: list[np.ndarray] = []
    rhs: list[np.ndarray] = []

    def eq(blocks: list[tuple[np.ndarray, np.ndarray]], b: np.ndarray) -> None:
        Ab = np.zeros((len(b), n))
        for idx, M in blocks:
            Ab[:, idx] += M
        rows.append(Ab)
        rhs.append(b)

    eq([(ix[1], np.eye(6)), (iu[0], -dm.Bd)], dm.Ad @ x0 + w)
    for k in range(1, N):
        eq([(ix[k + 1], np.eye(6)), (ix[k], -dm.Ad), (iu[k], -dm.Bd)], w)
    eq([(ix[N], np.eye(6)), (ixs, -np.eye(6))], np.zeros(6))
    if cfg.steady_state_set == "linearized":
        eq([(ixs, dm.Ad - np.eye(6)), (ius, dm.Bd)], -w)
    else:
        eq([(ixs[3:], np.eye(3))], np.zeros(3))
        eq([(ius, np.eye(3))], -Jv * d)
    eq([(iys, np.eye(3)), (ixs, -C_OUT)], np.zeros(3))
    Aeq = np.vstack(rows)
    beq = np.concatenate(rhs)
    m = Aeq.shape[0]
    K = np.block([[2 * H, Aeq.T], [Aeq, np.zeros((m, m))]])
    z = np.linalg.solve(K, np.concatenate([-2 * g, beq]))[:n]
    return {"u0": z[iu[0]], "x_s": z[ixs], "u_s": z[ius], "y_s": z[iys], "x1": z[ix[1]]}


@pytest.mark.parametrize("steady_state_set", ["linearized", "exact"])
def test_matches_a_direct_kkt_solve_when_bounds_are_inactive(
    model: CoaxialAttitudeModel, steady_state_set: str
) -> None:
    cfg = MpcConfig(steady_state_set=steady_state_set)  # type: ignore[arg-type]
    mpc = SteadyStateMPC(model, TS, cfg, TIGHT)
    y_ref = np.array([0.12, 0.08, 0.15])
    dm = discretize(model.linearize(X_MOVING), TS)
    sol = mpc.solve(X_MOVING, D_HAT, y_ref, dm)
    ref = kkt_solution(dm, cfg, X_MOVING, D_HAT, y_ref, model.J)
    assert sol.ok and sol.status == "solved" and sol.fallback is None
    umax = np.array(cfg.input_limit_Nm)
    assert np.all(np.abs(sol.u_plan) < 0.9 * umax)  # the bounds are indeed inactive
    assert np.abs(ref["u0"]).max() > 0.1  # a non-trivial problem
    np.testing.assert_allclose(sol.u, ref["u0"], atol=1e-6)
    np.testing.assert_allclose(sol.x_s, ref["x_s"], atol=1e-7)
    np.testing.assert_allclose(sol.u_s, ref["u_s"], atol=1e-6)
    np.testing.assert_allclose(sol.y_s, ref["y_s"], atol=1e-7)
    np.testing.assert_allclose(sol.x_plan[1], ref["x1"], atol=1e-7)
    np.testing.assert_allclose(sol.x_plan[0], X_MOVING, atol=1e-8)
    # without a model given, solve() linearizes and discretizes at x itself: same answer
    again = mpc.solve(X_MOVING, D_HAT, y_ref)
    np.testing.assert_allclose(again.u, sol.u, atol=1e-7)


def test_input_bounds_hold_when_active(model: CoaxialAttitudeModel) -> None:
    cfg = MpcConfig(input_limit_Nm=(0.5, 0.4, 0.3), steady_state_margin=0.9)
    mpc = SteadyStateMPC(model, TS, cfg, TIGHT)
    sol = mpc.solve(np.zeros(6), np.array([0.0, 0.0, 3.0]), np.array([1.0, -1.0, 1.0]))
    assert sol.ok
    umax = np.array(cfg.input_limit_Nm)
    assert np.all(np.abs(sol.u_plan) <= umax + 1e-7)
    assert np.all(np.abs(sol.u_s) <= 0.9 * umax + 1e-7)
    assert np.all(np.abs(np.abs(sol.u) - umax) < 1e-6)  # saturated on every axis
    # yaw: holding d = 3 rad/s² needs J_z * 3 = 0.108 N·m of the 0.27 N·m steady-state room
    np.testing.assert_allclose(sol.u_s[2], -model.J[2] * 3.0, atol=1e-3)


def test_an_update_gives_the_same_solution_as_a_rebuild(model: CoaxialAttitudeModel) -> None:
    mpc = SteadyStateMPC(model, TS, MpcConfig(), TIGHT)
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = np.concatenate([rng.uniform(-0.3, 0.3, 3), rng.uniform(-2.0, 2.0, 3)])
        sol = mpc.solve(x, rng.uniform(-3, 3, 3), rng.uniform(-0.5, 0.5, 3))
        assert sol.ok
    fresh = SteadyStateMPC(model, TS, MpcConfig(), TIGHT)
    d, y_ref = rng.uniform(-3, 3, 3), rng.uniform(-0.5, 0.5, 3)
    a = mpc.solve(x, d, y_ref)
    b = fresh.solve(x, d, y_ref)
    assert a.ok and b.ok
    np.testing.assert_allclose(a.u, b.u, atol=1e-6)
    np.testing.assert_allclose(a.x_plan, b.x_plan, atol=1e-7)
    np.testing.assert_allclose(a.y_s, b.y_s, atol=1e-7)


def test_infeasible_body_rate_gives_the_soft_terminal_fallback(model: CoaxialAttitudeModel) -> None:
    cfg = MpcConfig()
    umax = np.array(cfg.input_limit_Nm)
    reach = cfg.horizon * TS * umax / model.J  # largest rate that can be stopped in N steps
    mpc = SteadyStateMPC(model, TS, cfg, SolverConfig())
    x = np.array([0.0, 0.0, 0.0, 2.0 * reach[0], 0.0, 0.0])
    sol = mpc.solve(x, np.zeros(3), np.zeros(3))
    assert not sol.ok
    assert sol.status != "solved" and "infeasible" in sol.status
    assert sol.fallback == "soft_terminal"
    assert np.isfinite(sol.u).all() and np.all(np.abs(sol.u) <= umax)
    assert sol.u[0] == pytest.approx(-umax[0], abs=1e-6)  # brakes the roll rate as hard as it can
    assert mpc.failures == 1
    ok = mpc.solve(np.zeros(6), np.zeros(3), np.array([0.1, 0.0, 0.0]))
    assert ok.ok and mpc.failures == 1


def test_shifted_plan_and_safe_input_fallbacks(model: CoaxialAttitudeModel) -> None:
    mpc = SteadyStateMPC(model, TS, MpcConfig(fallback="shifted_plan"), SolverConfig())
    d = np.array([0.0, 1.0, 2.0])
    first = mpc.solve(np.zeros(6), d, np.array([0.3, 0.0, 0.0]))
    assert first.ok
    fast = np.array([0.0, 0.0, 0.0, 60.0, 0.0, 0.0])
    for k in (1, 2):
        sol = mpc.solve(fast, d, np.zeros(3))
        assert sol.fallback == "shifted_plan" and not sol.ok
        np.testing.assert_allclose(sol.u, first.u_plan[k])
    for _ in range(5):  # past the horizon: the plan's steady-state input
        sol = mpc.solve(fast, d, np.zeros(3))
    np.testing.assert_allclose(sol.u, first.u_s)
    assert mpc.failures == 7

    safe = SteadyStateMPC(model, TS, MpcConfig(fallback="safe_input"), SolverConfig())
    sol = safe.solve(fast, np.array([0.0, 1.0, 500.0]), np.zeros(3))
    assert sol.fallback == "safe_input"
    np.testing.assert_allclose(sol.u, [0.0, -model.J[1], -8.0])  # -J d, clipped


@pytest.mark.parametrize("bad", ["x", "d_hat", "y_ref", "model", "shape"])
def test_non_finite_inputs_give_a_status_and_a_finite_input(
    model: CoaxialAttitudeModel, bad: str
) -> None:
    mpc = SteadyStateMPC(model, TS, MpcConfig(), TIGHT)
    x, d, y_ref = X_MOVING.copy(), D_HAT.copy(), np.array([0.1, 0.1, 0.1])
    dm = discretize(model.linearize(x), TS)
    good = mpc.solve(x, d, y_ref, dm)
    assert good.ok
    if bad == "x":
        x[2] = np.nan
    elif bad == "d_hat":
        d[0] = np.inf
    elif bad == "y_ref":
        y_ref[1] = np.nan
    elif bad == "model":
        Ad = dm.Ad.copy()
        Ad[3, 4] = np.nan
        dm = dataclasses.replace(dm, Ad=Ad)
    else:
        x = np.zeros(5)
    sol = mpc.solve(x, d, y_ref, dm)
    assert not sol.ok
    assert sol.status.startswith("invalid input")
    assert sol.fallback == "shifted_plan"  # the soft QP cannot help with bad data
    assert np.isfinite(sol.u).all() and np.all(np.abs(sol.u) <= 8.0)
    np.testing.assert_allclose(sol.u, good.u_plan[1])
    assert mpc.failures == 1
    # nothing bad reached OSQP: the next good step is what a fresh solver gives
    x2, d2, y2 = X_MOVING * 0.5, D_HAT, np.array([0.2, 0.0, -0.1])
    after = mpc.solve(x2, d2, y2)
    fresh = SteadyStateMPC(model, TS, MpcConfig(), TIGHT).solve(x2, d2, y2)
    assert after.ok
    np.testing.assert_allclose(after.u, fresh.u, atol=1e-6)


def test_first_call_with_bad_data_has_no_plan_and_uses_the_safe_input(
    model: CoaxialAttitudeModel,
) -> None:
    mpc = SteadyStateMPC.from_config(model, ControllerConfig())
    sol = mpc.solve(np.full(6, np.nan), np.full(3, np.nan), np.zeros(3))
    assert sol.fallback == "safe_input"
    np.testing.assert_array_equal(sol.u, np.zeros(3))
    assert mpc.failures == 1


# ---------------------------------------------------------------------------------------------
# controller.qp


def test_pattern_keeps_structural_zeros_and_maps_blocks() -> None:
    pat = SparsityPattern((4, 5))
    block = np.array([[0.0, 2.0], [3.0, 0.0]])
    pat.add("a", 1, 2, block)  # every cell structural, zeros included
    mask = np.array([[True, False, True]])
    pat.add("b", 0, 0, np.array([[5.0, 9.0, 0.0]]), mask)
    A = pat.build()
    assert A.nnz == 6 and pat.nnz == 6
    dense = A.toarray()
    assert dense[1, 3] == 2.0 and dense[2, 2] == 3.0 and dense[0, 0] == 5.0
    assert dense[0, 1] == 0.0  # outside the mask
    data = A.data.copy()
    data[pat.indices("a")] = [1.0, 2.0, 3.0, 4.0]
    data[pat.indices("b")] = [7.0, 8.0]
    got = sp.csc_matrix((data, A.indices, A.indptr), shape=A.shape).toarray()
    np.testing.assert_array_equal(got[1:3, 2:4], [[1.0, 2.0], [3.0, 4.0]])
    assert got[0, 0] == 7.0 and got[0, 2] == 8.0
    with pytest.raises(ValueError, match="overlapping"):
        p2 = SparsityPattern((2, 2))
        p2.add("x", 0, 0, np.eye(2))
        p2.add("y", 1, 1, np.eye(1))
        p2.build()


@pytest.mark.parametrize("own_scaling", [True, False])
def test_fixed_pattern_qp_refuses_bad_updates_and_keeps_its_data(own_scaling: bool) -> None:
    # min 1/2 |x|^2 - x0 - 2 x1  s.t.  x0 + x1 <= 1,  -5 <= x <= 5  -> x = (0, 1)
    P = sp.csc_matrix(np.eye(2))
    pat = SparsityPattern((3, 2))
    pat.add("row", 0, 0, np.array([[1.0, 1.0]]))
    pat.add("box", 1, 0, np.eye(2), np.eye(2) != 0)
    A = pat.build()
    lower = np.array([-np.inf, -5.0, -5.0])
    upper = np.array([1.0, 5.0, 5.0])
    qp = FixedPatternQP(P, np.array([-1.0, -2.0]), A, lower, upper, TIGHT, own_scaling=own_scaling)
    res = qp.solve()
    assert res.ok
    np.testing.assert_allclose(res.x, [0.0, 1.0], atol=1e-6)
    assert qp.update(q=np.array([np.nan, 0.0])) == "invalid q: not finite"
    assert "shape (2,)" in (qp.update(q=np.zeros(3)) or "")
    assert qp.update(Ax=np.ones(5)) is not None
    assert qp.update(upper=np.array([1.0, -6.0, 5.0])) == "invalid bounds: lower > upper"
    assert qp.update(lower=np.array([np.nan, -5.0, -5.0])) == "invalid bounds: not a number"
    assert qp.update(upper=np.array([1.0, 5.0, -np.inf])) is not None
    res = qp.solve()
    np.testing.assert_allclose(res.x, [0.0, 1.0], atol=1e-6)  # old data kept
    # a good update of the matrix: the coupling row becomes x0 - x1 <= 1
    data = qp.a_data
    data[pat.indices("row")] = [1.0, -1.0]
    assert qp.update(Ax=data) is None
    res = qp.solve()
    np.testing.assert_allclose(res.x, [1.0, 2.0], atol=1e-6)


def test_series_zoh_matches_scipy_expm_of_the_augmented_matrix(
    model: CoaxialAttitudeModel,
) -> None:
    """The MPC's and ESO's discretization (Taylor/Horner with scaling) against scipy's expm."""
    from controller.model import discretize_expm

    rng = np.random.default_rng(11)
    for Ts in (0.01, 0.05, 0.2):
        for _ in range(40):
            x = np.concatenate([rng.uniform(-1.2, 1.2, 3), rng.uniform(-20.0, 20.0, 3)])
            lin = model.linearize(x)
            ours, ref = discretize(lin, Ts), discretize_expm(lin, Ts)
            for name in ("Ad", "Bd", "Gd", "c"):
                a, b = getattr(ours, name), getattr(ref, name)
                assert np.abs(a - b).max() <= 1e-11 * np.abs(b).max(), (Ts, name)
    bad = dataclasses.replace(model.linearize(np.zeros(6)), A=np.full((6, 6), np.nan))
    assert np.isnan(discretize(bad, TS).Ad).all()  # refused downstream by the MPC's checks
