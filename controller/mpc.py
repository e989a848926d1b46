"""The paper's steady-state MPC, Problem (10), on OSQP.

Decision variables ``z = [x_0..x_N, u_0..u_{N-1}, x^s, u^s, y^s]``. Cost (10a)::

    sum_{k<N} |x_k - x^s|_Q^2 + |u_k - u^s|_R^2 + |y^s - y^r|_S^2

subject to the discrete affine model with the disturbance estimate held (10b)
``x_{k+1} = Ad x_k + Bd u_k + c + Gd d_hat``, ``x_0 = x_t`` and ``x_N = x^s`` (10c), the
steady-state set (10d), ``y^s = C x^s`` (10e) and the input bounds on every ``u_k`` and on ``u^s``
(the latter within ``steady_state_margin`` of them).

The steady-state set (``mpc.steady_state_set``): "linearized" (the paper's ``Z^s_Lin(x_t)``) is
``x^s = Ad x^s + Bd u^s + c + Gd d_hat`` with the same discrete model as the prediction; "exact"
is the nonlinear plant's set, zero body rates and ``u^s = -J d_hat`` (NOTES.md).

The problem is built once: every step writes new values into the same sparsity pattern
(:mod:`controller.qp`), and OSQP is warm-started from the previous solution.

When the QP is not solved (infeasible, iteration limit, invalid data), :meth:`SteadyStateMPC.solve`
never raises and never returns a non-finite input: it counts the failure in ``failures`` and
returns the input of the configured fallback chain (``mpc.fallback``):

1. ``"soft_terminal"``: the same problem with ``x_N = x^s`` replaced by
   ``soft_terminal_weight * |x_N - x^s|^2`` (the paper's own alternative to (10c)); it stays
   feasible when a body rate is too large to stop within the horizon.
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
    """The sparse QP of Problem (10) for one terminal treatment, with its value maps."""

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
        self.exact = cfg.steady_state_set == "exact"
        self.J = model.J.copy()
        ix = np.arange(NX * (N + 1)).reshape(N + 1, NX)
        iu = NX * (N + 1) + np.arange(NU * N).reshape(N, NU)
        off = NX * (N + 1) + NU * N
        ixs, ius, iys = off + np.arange(NX), off + NX + np.arange(NU), off + NX + NU + np.arange(NY)
        self.ix, self.iu, self.ixs, self.ius, self.iys = ix, iu, ixs, ius, iys
        n = iys[-1] + 1
        self.n = n

        # Cost: OSQP minimises 1/2 z'Pz + q'z, so P = 2 H and q = 2 g.
        Q, R, S = np.diag(cfg.q_diag), np.diag(cfg.r_diag), np.diag(cfg.s_diag)
        H = np.zeros((n, n))
        for k in range(N):
            _add_difference_cost(H, ix[k], ixs, Q)
            _add_difference_cost(H, iu[k], ius, R)
        if soft_terminal:
            _add_difference_cost(H, ix[N], ixs, cfg.soft_terminal_weight * np.eye(NX))
        H[np.ix_(iys, iys)] += S
        self.P = sp.csc_matrix(np.triu(2.0 * H))
        self._two_S = 2.0 * np.asarray(cfg.s_diag)
        self.q = np.zeros(n)

        # Constraints, in row blocks.
        dm0 = discretize(model.linearize(np.zeros(NX)), Ts)
        ad_mask, bd_mask, _ = structural_masks(model)
        rows: dict[str, int] = {}
        m = 0
        for name, size in (
            ("init", NX),
            ("dyn", NX * N),
            ("term", 0 if soft_terminal else NX),
            ("ss", NX),
            ("ys", NY),
            ("u", NU * N),
            ("us", NU),
        ):
            rows[name] = m
            m += size
        self.m = m
        pat = SparsityPattern((m, n))
        eye6, eye3 = np.eye(NX), np.eye(NU)
        pat.add("init", rows["init"], ix[0, 0], eye6, eye6 != 0)
        for k in range(N):
            r = rows["dyn"] + NX * k
            pat.add(f"Ad{k}", r, ix[k, 0], -dm0.Ad, ad_mask)
            pat.add(f"Bd{k}", r, iu[k, 0], -dm0.Bd, bd_mask)
            pat.add(f"I{k}", r, ix[k + 1, 0], eye6, eye6 != 0)
        if not soft_terminal:
            pat.add("termN", rows["term"], ix[N, 0], eye6, eye6 != 0)
            pat.add("terms", rows["term"], ixs[0], -eye6, eye6 != 0)
        if self.exact:
            # rates of x^s = 0 and u^s = -J d_hat: fixed coefficients, values in the bounds
            sel = np.zeros((NX, NX))
            sel[np.arange(3), 3 + np.arange(3)] = 1.0
            pat.add("ss_x", rows["ss"], ixs[0], sel, sel != 0)
            sel_u = np.vstack([np.zeros((3, NU)), eye3])
            pat.add("ss_u", rows["ss"], ius[0], sel_u, sel_u != 0)
        else:
            pat.add("ss_x", rows["ss"], ixs[0], dm0.Ad - eye6, ad_mask | (eye6 != 0))
            pat.add("ss_u", rows["ss"], ius[0], dm0.Bd, bd_mask)
        pat.add("ys_x", rows["ys"], ixs[0], -C_OUT, C_OUT != 0)
        pat.add("ys_y", rows["ys"], iys[0], eye3, eye3 != 0)
        for k in range(N):
            pat.add(f"u{k}", rows["u"] + NU * k, iu[k, 0], eye3, eye3 != 0)
        pat.add("us", rows["us"], ius[0], eye3, eye3 != 0)
        A = pat.build()

        # Value maps: where each step's Ad, Bd land in A's data array.
        self._ad_mask, self._bd_mask = ad_mask, bd_mask
        self._ad_idx = np.concatenate([pat.indices(f"Ad{k}") for k in range(N)])
        self._bd_idx = np.concatenate([pat.indices(f"Bd{k}") for k in range(N)])
        if not self.exact:
            self._ss_ad_idx = pat.indices("ss_x")
            self._ss_ad_mask = ad_mask | (eye6 != 0)
            self._ss_bd_idx = pat.indices("ss_u")
        self._Ax = A.data.copy()
        self.rows = rows

        umax = np.asarray(cfg.input_limit_Nm, dtype=float)
        self.umax = umax
        self.lower = np.zeros(m)
        self.upper = np.zeros(m)
        self.lower[rows["u"] : rows["u"] + NU * N] = np.tile(-umax, N)
        self.upper[rows["u"] : rows["u"] + NU * N] = np.tile(umax, N)
        self.lower[rows["us"] : rows["us"] + NU] = -cfg.steady_state_margin * umax
        self.upper[rows["us"] : rows["us"] + NU] = cfg.steady_state_margin * umax
        self._init = slice(rows["init"], rows["init"] + NX)
        self._dyn = slice(rows["dyn"], rows["dyn"] + NX * N)
        self._ss = slice(rows["ss"], rows["ss"] + NX)
        self.qp = FixedPatternQP(self.P, self.q, A, self.lower, self.upper, solver)

    def load(
        self, x: FloatArray, d_hat: FloatArray, y_ref: FloatArray, dm: DiscreteModel
    ) -> str | None:
        """Write one step's values; None when accepted, else the reason (nothing applied)."""
        Ax = self._Ax
        Ax[self._ad_idx] = np.tile(-dm.Ad[self._ad_mask], self.N)
        Ax[self._bd_idx] = np.tile(-dm.Bd[self._bd_mask], self.N)
        w = dm.c + dm.Gd @ d_hat
        lo, up = self.lower, self.upper
        lo[self._init] = x
        up[self._init] = x
        wN = np.tile(w, self.N)
        lo[self._dyn] = wN
        up[self._dyn] = wN
        if self.exact:
            ss = np.concatenate([np.zeros(3), -self.J * d_hat])
        else:
            Ax[self._ss_ad_idx] = (dm.Ad - np.eye(NX))[self._ss_ad_mask]
            Ax[self._ss_bd_idx] = dm.Bd[self._bd_mask]
            ss = -w
        lo[self._ss] = ss
        up[self._ss] = ss
        self.q[self.iys] = -self._two_S * y_ref
        return self.qp.update(q=self.q, lower=lo, upper=up, Ax=Ax)

    def solve(self) -> QpResult:
        return self.qp.solve()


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
        it is computed here when not given.
        """
        x = np.asarray(x, dtype=float)
        d_hat = np.asarray(d_hat, dtype=float)
        y_ref = np.asarray(y_ref, dtype=float)
        reason = _check("x", x, NX) or _check("d_hat", d_hat, 3) or _check("y_ref", y_ref, NY)
        if reason is None and discrete is None:
            discrete = discretize(self.model.linearize(x), self.Ts)
        if reason is None and discrete is not None:
            reason = self._check_model(discrete)
        t0 = time.perf_counter()
        if reason is None:
            assert discrete is not None
            reason = self._primary.load(x, d_hat, y_ref, discrete)
            if reason is None:
                res = self._primary.solve()
                if res.ok:
                    sol = self._solution(self._primary, res, "solved", True, None, t0)
                    self._remember(sol)
                    return sol
                reason = res.status
        self.failures += 1
        return self._fallback(reason, x, d_hat, y_ref, discrete, t0)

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
        status: str,
        ok: bool,
        fallback: str | None,
        t0: float,
    ) -> MpcSolution:
        z = res.x
        u_plan = z[prob.iu]
        u0 = np.clip(u_plan[0], -self.umax, self.umax)  # solver tolerance only
        return MpcSolution(
            u=u0,
            x_s=z[prob.ixs],
            u_s=z[prob.ius],
            y_s=z[prob.iys],
            status=status,
            ok=ok,
            fallback=fallback,
            solve_time_s=time.perf_counter() - t0,
            iterations=res.iterations,
            x_plan=z[prob.ix],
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
                sol = self._solution(soft, res, reason, False, "soft_terminal", t0)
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
