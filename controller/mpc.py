"""The paper's steady-state MPC, Problem (10), on OSQP.

Decision variables ``z = [x_0..x_N, u_0..u_{N-1}, x^s, u^s, y^s]``. Cost (10a)::

    sum_{k<N} |x_k - x^s|_Q^2 + |u_k - u^s|_R^2 + |y^s - y^r|_S^2

subject to the discrete affine model with the disturbance estimate held (10b)
``x_{k+1} = Ad x_k + Bd u_k + c + Gd d_hat``, ``x_0 = x_t`` and ``x_N = x^s`` (10c), the
steady-state set (10d), ``y^s = C x^s`` (10e) and the input bounds on every ``u_k`` and on ``u^s``
(the latter within ``steady_state_margin`` of them).

The steady-state set (``mpc.steady_state_set``): "linearized" (the paper's ``Z^s_Lin(x_t)``) is
``x^s = Ad x^s + Bd u^s + c + Gd d_hat`` with the same discrete model as the prediction; "exact"
is the nonlinear plant's set, zero body rates and ``u^s = -J d_hat`` (docs/paper-notes.md).

The problem is built once: every step writes new values into the same sparsity pattern
(:mod:`controller.qp`), and OSQP is warm-started from the previous solution. In the form given to
OSQP, ``x_0``, ``y^s`` and (with the hard terminal constraint) ``x_N`` are substituted: the same
optimum with 39 variables and 45 rows instead of 54 and 60 at N = 4.

When the QP is not solved (infeasible, iteration limit, invalid data), :meth:`SteadyStateMPC.solve`
never raises and never returns a non-finite input: it counts the failure in ``failures`` and
returns the input of the configured fallback chain (``mpc.fallback``):

1. ``"soft_terminal"``: the same problem with ``x_N = x^s`` replaced by
   ``soft_terminal_weight * |x_N - x^s|^2`` (the paper's own alternative to (10c)), a second QP
   built at set-up; it stays feasible when a body rate is too large to stop within the horizon
   (about ``N Ts u_max / J``, 21 rad/s on roll with the defaults). Not tried for invalid data.
2. ``"shifted_plan"``: the last solved plan, one step further along per failed step, then its
   ``u^s`` once the plan is used up.
3. ``"safe_input"``: ``-J d_hat`` (the input that holds the model still), clipped to the bounds;
   zero when ``d_hat`` is not finite.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from controller.model import (
    B_DIST,
    C_OUT,
    N_INPUT,
    N_STATE,
    CoaxialAttitudeModel,
    DiscreteModel,
    FloatArray,
    discretize,
)
from controller.params import ControllerConfig, MpcConfig, SolverConfig
from controller.qp import FixedPatternQP, IntArray, QpResult, SparsityPattern

NX, NU, NY = N_STATE, N_INPUT, 3


@dataclass(frozen=True)
class MpcSolution:
    """One MPC step.

    ``u`` (N·m) is always finite and within the input bounds. ``ok`` is True when Problem (10)
    itself was solved; otherwise ``status`` says why (OSQP's status text, or the reason the data
    was refused) and ``fallback`` names the fallback that produced ``u``. ``x_plan``/``u_plan``
    are the plan behind ``u`` (NaN where none exists, e.g. for the safe input with invalid data).
    ``solve_time_s`` is the wall time of the step's QP work (update, solve and any fallback);
    ``iterations`` OSQP's count for the QP that produced ``u`` (0 for the non-QP fallbacks).
    """

    u: FloatArray
    x_s: FloatArray
    u_s: FloatArray
    y_s: FloatArray
    status: str
    ok: bool
    fallback: str | None
    solve_time_s: float
    iterations: int
    x_plan: FloatArray
    u_plan: FloatArray


def structural_masks(model: CoaxialAttitudeModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cells of ``Ad``, ``Bd`` and ``Gd`` that can be non-zero anywhere in the state space.

    From the Jacobian's pattern at a generic point: ``Ad = expm(A Ts)`` can only be non-zero
    where the transitive closure of ``I + pattern(A)`` is, and ``Bd``, ``Gd`` where that closure
    reaches the input columns.
    """
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(0.1, 0.5, 3), rng.uniform(0.5, 2.0, 3)])
    reach = (model.jacobian_x(x) != 0) | np.eye(NX, dtype=bool)
    while True:
        nxt = (reach.astype(int) @ reach.astype(int)) > 0
        if (nxt == reach).all():
            break
        reach = nxt
    ad = reach
    bd = (reach.astype(int) @ (model.B != 0).astype(int)) > 0
    gd = (reach.astype(int) @ (B_DIST != 0).astype(int)) > 0
    return ad, bd, gd


class _Problem10:
    """The sparse QP of Problem (10) for one terminal treatment, with its value maps.

    ``x_0 = x_t`` and ``y^s = C x^s`` are substituted, and with the hard terminal constraint so
    is ``x_N = x^s``: the variables are ``[x_1..x_{N-1} (..x_N when soft), u_0..u_{N-1}, x^s,
    u^s]`` — the same problem with fewer variables, which OSQP solves faster. Equality rows come
    first (dynamics, then the steady-state set), the input bounds last.
    """

    def __init__(
        self,
        model: CoaxialAttitudeModel,
        Ts: float,
        cfg: MpcConfig,
        solver: SolverConfig,
        *,
        soft_terminal: bool,
    ) -> None:
        N = cfg.horizon
        self.N = N
        self.soft = soft_terminal
        self.exact = cfg.steady_state_set == "exact"
        self.J = model.J.copy()
        n_xvar = NX * (N if soft_terminal else N - 1)
        self.n_xvar = n_xvar
        self.sl_u = slice(n_xvar, n_xvar + NU * N)
        self.sl_xs = slice(n_xvar + NU * N, n_xvar + NU * N + NX)
        self.sl_us = slice(self.sl_xs.stop, self.sl_xs.stop + NU)
        n = self.sl_us.stop
        self.n = n
        ixs = np.arange(self.sl_xs.start, self.sl_xs.stop)
        ius = np.arange(self.sl_us.start, self.sl_us.stop)
        ix: list[IntArray | None] = [None] + [NX * (k - 1) + np.arange(NX) for k in range(1, N)]
        ix.append(NX * (N - 1) + np.arange(NX) if soft_terminal else ixs)
        iu = [n_xvar + NU * k + np.arange(NU) for k in range(N)]

        # Cost z'Hz + g'z; OSQP minimises 1/2 z'Pz + q'z, so P = 2 H and q = g.
        Q, R, S = np.diag(cfg.q_diag), np.diag(cfg.r_diag), np.diag(cfg.s_diag)
        H = np.zeros((n, n))
        H[np.ix_(ixs, ixs)] += Q + C_OUT.T @ S @ C_OUT  # k = 0 term and |C x^s - y^r|_S^2
        for k in range(1, N):
            xk = ix[k]
            assert xk is not None
            _add_difference_cost(H, xk, ixs, Q)
        for k in range(N):
            _add_difference_cost(H, iu[k], ius, R)
        if soft_terminal:
            xN = ix[N]
            assert xN is not None
            _add_difference_cost(H, xN, ixs, cfg.soft_terminal_weight * np.eye(NX))
        self.P = sp.csc_matrix(np.triu(2.0 * H))
        self._minus_2q = -2.0 * np.asarray(cfg.q_diag, dtype=float)
        self._2s = 2.0 * np.asarray(cfg.s_diag, dtype=float)
        self.q = np.zeros(n)

        # Constraints: dynamics (6N), steady state (6), bounds on u_k (3N) and u^s (3).
        self.n_eq = NX * N + NX
        m = self.n_eq + NU * N + NU
        self.m = m
        dm0 = discretize(model.linearize(np.zeros(NX)), Ts)
        ad_mask, bd_mask, _ = structural_masks(model)
        eye6, eye3 = np.eye(NX), np.eye(NU)
        pat = SparsityPattern((m, n))
        for k in range(N):
            r = NX * k
            xk, xk1 = ix[k], ix[k + 1]
            assert xk1 is not None
            pat.add(f"I{k}", r, int(xk1[0]), eye6, eye6 != 0)
            if xk is not None:
                pat.add(f"Ad{k}", r, int(xk[0]), -dm0.Ad, ad_mask)
            pat.add(f"Bd{k}", r, int(iu[k][0]), -dm0.Bd, bd_mask)
        r_ss = NX * N
        ss_ad_mask = ad_mask | (eye6 != 0)
        if self.exact:
            sel = np.zeros((NX, NX))
            sel[np.arange(3), 3 + np.arange(3)] = 1.0  # the rates of x^s ...
            pat.add("ss_x", r_ss, int(ixs[0]), sel, sel != 0)
            sel_u = np.vstack([np.zeros((3, NU)), eye3])  # ... and u^s, fixed by the bounds
            pat.add("ss_u", r_ss, int(ius[0]), sel_u, sel_u != 0)
        else:
            pat.add("ss_x", r_ss, int(ixs[0]), dm0.Ad - eye6, ss_ad_mask)
            pat.add("ss_u", r_ss, int(ius[0]), dm0.Bd, bd_mask)
        for k in range(N):
            pat.add(f"u{k}", self.n_eq + NU * k, int(iu[k][0]), eye3, eye3 != 0)
        pat.add("us", self.n_eq + NU * N, int(ius[0]), eye3, eye3 != 0)
        A = pat.build()

        # Each step's A values are  coef * v[gather] + const,  v = [Ad.ravel(), Bd.ravel()].
        ad_pos = np.flatnonzero(ad_mask)
        bd_pos = NX * NX + np.flatnonzero(bd_mask)
        gather = np.zeros(A.nnz, dtype=np.int64)
        coef = np.zeros(A.nnz)
        const = A.data.copy()

        def varying(name: str, pos: IntArray, sign: float, offset: FloatArray) -> None:
            idx = pat.indices(name)
            gather[idx], coef[idx], const[idx] = pos, sign, offset

        for k in range(N):
            if ix[k] is not None:
                varying(f"Ad{k}", ad_pos, -1.0, np.zeros(ad_pos.size))
            varying(f"Bd{k}", bd_pos, -1.0, np.zeros(bd_pos.size))
        if not self.exact:
            ss_pos = np.flatnonzero(ss_ad_mask)
            varying("ss_x", ss_pos, 1.0, -eye6.ravel()[ss_pos])
            varying("ss_u", bd_pos, 1.0, np.zeros(bd_pos.size))
        self._gather, self._coef, self._const = gather, coef, const

        umax = np.asarray(cfg.input_limit_Nm, dtype=float)
        self.lower = np.zeros(m)
        self.upper = np.zeros(m)
        self.lower[self.n_eq :] = np.concatenate(
            [np.tile(-umax, N), -cfg.steady_state_margin * umax]
        )
        self.upper[self.n_eq :] = -self.lower[self.n_eq :]
        self._eq = np.zeros(self.n_eq)
        self._eq_mid = self._eq[NX : NX * N].reshape(N - 1, NX)
        self.qp = FixedPatternQP(self.P, self.q, A, self.lower, self.upper, solver)

    def load(
        self, x: FloatArray, d_hat: FloatArray, y_ref: FloatArray, dm: DiscreteModel
    ) -> str | None:
        """Write one step's values; None when accepted, else the reason (nothing applied).

        Every value that reaches OSQP is checked there (finite, bounds ordered), so bad data in
        ``x``, ``d_hat``, ``y_ref`` or ``dm`` is refused here without separate checks.
        """
        Ad = dm.Ad
        Ax = np.concatenate((Ad.ravel(), dm.Bd.ravel()))[self._gather]
        Ax *= self._coef
        Ax += self._const
        w = dm.c + dm.Gd @ d_hat
        eq = self._eq
        eq[:NX] = Ad @ x + w
        self._eq_mid[:] = w
        if self.exact:
            eq[-NX:-NU] = 0.0
            eq[-NU:] = -self.J * d_hat
        else:
            eq[-NX:] = -w
        n_eq = self.n_eq
        self.lower[:n_eq] = eq
        self.upper[:n_eq] = eq
        q_xs = self._minus_2q * x  # -2 (Q x_t + C' S y_r), Q and S diagonal
        q_xs[:NY] -= self._2s * y_ref
        self.q[self.sl_xs] = q_xs
        return self.qp.update(q=self.q, lower=self.lower, upper=self.upper, Ax=Ax)

    def solve(self) -> QpResult:
        return self.qp.solve()

    def plan(self, x: FloatArray, z: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(x_plan (N+1, 6), u_plan (N, 3))`` from a solution ``z`` starting at ``x``."""
        parts = [x, z[: self.n_xvar]] if self.soft else [x, z[: self.n_xvar], z[self.sl_xs]]
        return np.concatenate(parts).reshape(self.N + 1, NX), z[self.sl_u].reshape(self.N, NU)


def _add_difference_cost(H: np.ndarray, ia: IntArray, ib: IntArray, W: np.ndarray) -> None:
    """H += the Hessian of (a - b)' W (a - b) over the variables ia, ib."""
    H[np.ix_(ia, ia)] += W
    H[np.ix_(ib, ib)] += W
    H[np.ix_(ia, ib)] -= W
    H[np.ix_(ib, ia)] -= W


def _check(name: str, v: FloatArray, n: int) -> str | None:
    if v.shape != (n,):
        return f"invalid input: {name} has shape {v.shape}, expected ({n},)"
    if not np.isfinite(v).all():
        return f"invalid input: {name} not finite"
    return None


class SteadyStateMPC:
    """Problem (10) with OSQP, set up once and updated in place each step.

    ``solve(x, d_hat, y_ref)`` returns an :class:`MpcSolution`; see the module docstring for the
    problem and the fallbacks. ``failures`` counts the steps where Problem (10) was not solved.
    """

    def __init__(
        self, model: CoaxialAttitudeModel, Ts: float, mpc: MpcConfig, solver: SolverConfig
    ) -> None:
        self.model = model
        self.Ts = float(Ts)
        self.cfg = mpc
        self.horizon = mpc.horizon
        self.umax = np.asarray(mpc.input_limit_Nm, dtype=float)
        self._primary = _Problem10(model, Ts, mpc, solver, soft_terminal=False)
        self._soft = (
            _Problem10(model, Ts, mpc, solver, soft_terminal=True)
            if mpc.fallback == "soft_terminal"
            else None
        )
        self.failures = 0
        self._last_plan: MpcSolution | None = None
        self._plan_age = 0

    @classmethod
    def from_config(cls, model: CoaxialAttitudeModel, cfg: ControllerConfig) -> SteadyStateMPC:
        """The MPC of ``configs/controller.toml``'s ``[mpc]`` and ``[solver]`` tables."""
        return cls(model, cfg.sample_time_s, cfg.mpc, cfg.solver)

    def reset(self) -> None:
        """Forget the previous plan (the fallback's shifted plan); keeps the failure count."""
        self._last_plan = None
        self._plan_age = 0

    def solve(
        self,
        x: FloatArray,
        d_hat: FloatArray,
        y_ref: FloatArray,
        discrete: DiscreteModel | None = None,
    ) -> MpcSolution:
        """One step from the state ``x`` (6,), with ``d_hat`` (3,, rad/s²) and ``y_ref`` (3,, rad).

        ``discrete`` is the model linearized at ``x`` (affine term included) and discretized;
        it is computed here when not given. Never raises or warns for bad values.
        """
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            return self._solve(x, d_hat, y_ref, discrete)

    def _solve(
        self,
        x: FloatArray,
        d_hat: FloatArray,
        y_ref: FloatArray,
        discrete: DiscreteModel | None,
    ) -> MpcSolution:
        """:meth:`solve` without its floating-point guard (the caller holds one)."""
        x = np.asarray(x, dtype=float)
        d_hat = np.asarray(d_hat, dtype=float)
        y_ref = np.asarray(y_ref, dtype=float)
        t0 = time.perf_counter()
        reason = None
        if x.shape != (NX,) or d_hat.shape != (3,) or y_ref.shape != (NY,):
            reason = self._explain(x, d_hat, y_ref, discrete)
        elif discrete is None:
            reason = _check("x", x, NX)
            if reason is None:
                discrete = discretize(self.model.linearize(x), self.Ts)
        elif abs(discrete.Ts - self.Ts) > 1e-12:
            reason = self._explain(x, d_hat, y_ref, discrete)
        if reason is None:
            assert discrete is not None
            # The QP layer checks every value it receives; a refusal is explained afterwards.
            if self._primary.load(x, d_hat, y_ref, discrete) is None:
                res = self._primary.solve()
                if res.ok:
                    sol = self._solution(self._primary, res, x, "solved", True, None, t0)
                    self._remember(sol)
                    return sol
                reason = res.status
            else:
                reason = self._explain(x, d_hat, y_ref, discrete)
        self.failures += 1
        return self._fallback(reason, x, d_hat, y_ref, discrete, t0)

    def _explain(
        self, x: FloatArray, d_hat: FloatArray, y_ref: FloatArray, dm: DiscreteModel | None
    ) -> str:
        """Why the data of a step was refused (the slow, detailed checks)."""
        reason = _check("x", x, NX) or _check("d_hat", d_hat, 3) or _check("y_ref", y_ref, NY)
        if reason is None and dm is not None:
            reason = self._check_model(dm)
        return reason or "invalid input: values out of range"

    def _check_model(self, dm: DiscreteModel) -> str | None:
        if abs(dm.Ts - self.Ts) > 1e-12:
            return f"invalid input: discrete model Ts {dm.Ts} differs from the MPC's {self.Ts}"
        for name in ("Ad", "Bd", "Gd", "c"):
            if not np.isfinite(getattr(dm, name)).all():
                return f"invalid input: discrete model {name} not finite"
        return None

    def _solution(
        self,
        prob: _Problem10,
        res: QpResult,
        x: FloatArray,
        status: str,
        ok: bool,
        fallback: str | None,
        t0: float,
    ) -> MpcSolution:
        z = res.x
        x_plan, u_plan = prob.plan(x, z)
        x_s = z[prob.sl_xs]
        return MpcSolution(
            u=np.minimum(np.maximum(u_plan[0], -self.umax), self.umax),  # solver tolerance
            x_s=x_s,
            u_s=z[prob.sl_us],
            y_s=x_s[:NY].copy(),
            status=status,
            ok=ok,
            fallback=fallback,
            solve_time_s=time.perf_counter() - t0,
            iterations=res.iterations,
            x_plan=x_plan,
            u_plan=u_plan,
        )

    def _remember(self, sol: MpcSolution) -> None:
        self._last_plan = sol
        self._plan_age = 0

    def _fallback(
        self,
        reason: str,
        x: FloatArray,
        d_hat: FloatArray,
        y_ref: FloatArray,
        dm: DiscreteModel | None,
        t0: float,
    ) -> MpcSolution:
        data_ok = not reason.startswith("invalid")
        soft = self._soft
        if (
            soft is not None
            and data_ok
            and dm is not None
            and soft.load(x, d_hat, y_ref, dm) is None
        ):
            res = soft.solve()
            if res.ok:
                sol = self._solution(soft, res, x, reason, False, "soft_terminal", t0)
                self._remember(sol)
                return sol
        if self._last_plan is not None:
            self._plan_age += 1
            plan = self._last_plan
            N = self.horizon
            k = self._plan_age
            u_plan = np.vstack([plan.u_plan[min(k, N) :], np.tile(plan.u_s, (min(k, N), 1))])
            x_plan = np.vstack([plan.x_plan[min(k, N) :], np.tile(plan.x_s, (min(k, N), 1))])
            u = np.clip(u_plan[0], -self.umax, self.umax)
            if np.isfinite(u).all():
                return MpcSolution(
                    u=u,
                    x_s=plan.x_s,
                    u_s=plan.u_s,
                    y_s=plan.y_s,
                    status=reason,
                    ok=False,
                    fallback="shifted_plan",
                    solve_time_s=time.perf_counter() - t0,
                    iterations=0,
                    x_plan=x_plan,
                    u_plan=u_plan,
                )
        safe = -self.model.J * d_hat if d_hat.shape == (3,) else np.zeros(NU)
        if not np.isfinite(safe).all():
            safe = np.zeros(NU)
        u = np.clip(safe, -self.umax, self.umax)
        nan_x = np.full((self.horizon + 1, NX), np.nan)
        return MpcSolution(
            u=u,
            x_s=np.full(NX, np.nan),
            u_s=u.copy(),
            y_s=np.full(NY, np.nan),
            status=reason,
            ok=False,
            fallback="safe_input",
            solve_time_s=time.perf_counter() - t0,
            iterations=0,
            x_plan=nan_x,
            u_plan=np.tile(u, (self.horizon, 1)),
        )
