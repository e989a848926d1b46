"""ESO-LTV-MPC, the paper's classic baseline (Section 4.1, item 3), in one stated form.

The problem solved at each sample ``t`` (``x_r = [y_r, 0, 0, 0]``, ``u_r = -J d_hat`` kept within
``steady_state_margin`` of the bounds: the reference's steady state under the held disturbance
estimate, exact for this plant because zero body rates make the gyroscopic and kinematic terms
vanish)::

    min   sum_{k=0}^{N-1} |x_k - x_r|_Q^2 + |u_k - u_r|_R^2   + terminal term
    s.t.  x_0 = x_t
          x_{k+1} = Ad_k x_k + Bd_k u_k + Gd_k d_hat + c_k,   k = 0..N-1
          x_N = x_r                                     (terminal = "reference_steady_state")
          -u_max <= u_k <= u_max

Terminal forms (``[ltv_mpc] terminal``): "reference_steady_state" imposes ``x_N = x_r`` (no
terminal term; the default, the form whose loss of feasibility the paper's Section 4.2 is
about); "riccati" drops the constraint and weights ``|x_N - x_r|_P^2`` with ``P`` the solution
of the discrete algebraic Riccati equation of the hover linearization (``Ad, Bd`` at the origin,
``Q``, ``R``): the classic stabilizing terminal cost, the infinite-horizon LQR cost-to-go near
hover; "none" weights ``x_N`` by ``Q`` like the other stages.

``(Ad_k, Bd_k, Gd_k, c_k)`` is the exact ZOH of the model linearized (with its affine term) at the
candidate ``x̄_k``: ``x̄_0 = x_t`` and ``x̄_k = x*_{k+1}`` of the previous solution for ``k >= 1``
(the previous plan shifted by one sample; at the first sample every ``x̄_k = x_t``). The cost on
the angle rows is ``|y_k - y_r|`` weighted by Q's angle entries; N, Q, R and the bounds are the
proposed MPC's. Unlike Problem (10), there is no artificial steady state: the terminal state is the
reference itself, which is what makes the problem infeasible when the reference cannot be reached
in N samples within the bounds.

Fallback when OSQP does not return "solved" (counted, ``ok = False``, the status says why): the
proposed MPC's chain, ``mpc.fallback`` (:class:`LtvTrackingMpc`); the candidate for the next
linearization is then the plan the fallback used.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg
import scipy.sparse as sp
from numpy.typing import NDArray

from controller.eso import ExtendedStateObserver
from controller.model import N_INPUT, N_STATE, CoaxialAttitudeModel, DiscreteModel, discretize
from controller.params import ControllerConfig, MpcConfig, RigidBody, SolverConfig
from controller.qp import FixedPatternQP, QpResult, SparsityPattern
from controller.types import ControlOutput, Measurement

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class LtvMpcSolution:
    """One sample of the LTV-MPC: ``u`` is always finite and within bounds."""

    u: FloatArray  # (3,) N·m, the input to apply
    ok: bool  # False when u is the fallback
    status: str  # "solved" or OSQP's status (or the validation failure)
    x_plan: FloatArray  # (N+1, 6) the plan the input came from (solved or shifted)
    u_plan: FloatArray  # (N, 3)
    x_r: FloatArray  # (6,) the reference steady state
    u_r: FloatArray  # (3,) its input, N·m
    solve_time_s: float  # OSQP's own solve time (0 when the QP was not solved)
    model_0: DiscreteModel | None  # the first stage's model (linearized at x_t), for the ESO


TerminalKind = Literal["hard", "soft", "none", "riccati"]


def riccati_terminal_weight(model: CoaxialAttitudeModel, mpc: MpcConfig, Ts: float) -> FloatArray:
    """``P`` (6x6) of the DARE ``P = Ad'PAd - Ad'PBd (R + Bd'PBd)^-1 Bd'PAd + Q`` at hover."""
    dm = discretize(model.linearize(np.zeros(N_STATE)), Ts)
    Q = np.diag(np.asarray(mpc.q_diag, dtype=float))
    R = np.diag(np.asarray(mpc.r_diag, dtype=float))
    P = scipy.linalg.solve_discrete_are(dm.Ad, dm.Bd, Q, R)
    return np.asarray(0.5 * (P + P.T), dtype=float)


class _LtvQp:
    """One OSQP problem of the form above: terminal "hard" (x_N = x_r), "soft", "none" or
    "riccati" (``|x_N - x_r|_P^2``, :func:`riccati_terminal_weight`)."""

    def __init__(
        self,
        model: CoaxialAttitudeModel,
        mpc: MpcConfig,
        solver: SolverConfig,
        Ts: float,
        terminal: TerminalKind,
    ) -> None:
        n, m = N_STATE, N_INPUT
        self.N = N = mpc.horizon
        self.terminal = terminal
        self.nx = n * (N + 1)
        nz = self.nx + m * N
        self.u_max = np.asarray(mpc.input_limit_Nm, dtype=float)
        Q = np.asarray(mpc.q_diag, dtype=float)
        R = np.asarray(mpc.r_diag, dtype=float)
        # Constraint rows: x_0, N dynamics blocks, (x_N = x_r), input bounds.
        row_term = n + n * N
        row_u = row_term + (n if terminal == "hard" else 0)
        pattern = SparsityPattern((row_u + m * N, nz))
        pattern.add("x0", 0, 0, np.eye(n), np.eye(n, dtype=bool))
        dm0 = discretize(model.linearize(np.zeros(n)), Ts)
        for k in range(N):
            r = n + n * k
            pattern.add(f"I{k}", r, n * (k + 1), np.eye(n), np.eye(n, dtype=bool))
            pattern.add(f"A{k}", r, n * k, -dm0.Ad)  # no mask: every entry structural
            pattern.add(f"B{k}", r, self.nx + m * k, -dm0.Bd)
        if terminal == "hard":
            pattern.add("xN", row_term, n * N, np.eye(n), np.eye(n, dtype=bool))
        pattern.add("u", row_u, self.nx, np.eye(m * N), np.eye(m * N, dtype=bool))
        A = pattern.build()
        self._idx = [(pattern.indices(f"A{k}"), pattern.indices(f"B{k}")) for k in range(N)]
        w_N = {
            "hard": np.zeros(n),
            "soft": np.full(n, mpc.soft_terminal_weight),
            "none": Q,
            "riccati": np.zeros(n),  # the full P block is added below
        }[terminal]
        self.p_diag = np.concatenate([*([Q] * N), w_N, np.tile(R, N)])
        P = sp.diags(self.p_diag, format="lil")
        if terminal == "riccati":
            P[n * N : n * (N + 1), n * N : n * (N + 1)] = riccati_terminal_weight(model, mpc, Ts)
        self.P: sp.csc_matrix = sp.csc_matrix(P)
        lo, hi = self._bounds(np.zeros(n), np.zeros((N, n)), np.zeros(n))
        self.qp = FixedPatternQP(self.P, np.zeros(nz), A, lo, hi, solver)
        self._Ax = self.qp.a_data

    def _bounds(
        self, x_t: FloatArray, affine: FloatArray, x_r: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        eq = [x_t, affine.ravel()] + ([x_r] if self.terminal == "hard" else [])
        ub = np.tile(self.u_max, self.N)
        return np.concatenate([*eq, -ub]), np.concatenate([*eq, ub])

    def solve(
        self,
        x_t: FloatArray,
        stages: list[DiscreteModel],
        d_hat: FloatArray,
        x_r: FloatArray,
        u_r: FloatArray,
    ) -> tuple[QpResult | None, str | None]:
        """Load this sample's values (validated) and solve: ``(result, refusal reason)``."""
        affine = np.empty((self.N, N_STATE))
        for k, dm in enumerate(stages):
            idx_A, idx_B = self._idx[k]
            self._Ax[idx_A] = -dm.Ad.ravel()
            self._Ax[idx_B] = -dm.Bd.ravel()
            affine[k] = dm.c + dm.Gd @ d_hat
        q = -(self.P @ np.concatenate([np.tile(x_r, self.N + 1), np.tile(u_r, self.N)]))
        lo, hi = self._bounds(x_t, affine, x_r)
        reason = self.qp.update(q=q, lower=lo, upper=hi, Ax=self._Ax)
        if reason is not None:
            return None, reason
        return self.qp.solve(), None


class LtvTrackingMpc:
    """The QP above on OSQP, set up once; each sample updates A's values, q, l and u only.

    Fallback chain when the QP is not solved, the proposed MPC's (``mpc.fallback``): "soft_terminal"
    re-solves with ``x_N = x_r`` replaced by ``soft_terminal_weight * |x_N - x_r|^2``, then
    "shifted_plan" (the last solved plan's next input, for N - 1 samples), then "safe_input"
    (``u_r``). Each such sample is reported with ``ok = False``.
    """

    def __init__(
        self,
        model: CoaxialAttitudeModel,
        mpc: MpcConfig,
        solver: SolverConfig,
        sample_time_s: float,
        *,
        terminal: bool | Literal["reference_steady_state", "riccati", "none"] = True,
    ) -> None:
        """``terminal``: the ``[ltv_mpc] terminal`` form (True: "reference_steady_state",
        False: "none")."""
        if terminal is True:
            terminal = "reference_steady_state"
        elif terminal is False:
            terminal = "none"
        self.model = model
        self.Ts = float(sample_time_s)
        self.N = mpc.horizon
        hard = terminal == "reference_steady_state"
        self.terminal = hard
        self.terminal_form = terminal
        self.fallback = mpc.fallback
        self.u_max: FloatArray = np.asarray(mpc.input_limit_Nm, dtype=float)
        self._u_r_max = mpc.steady_state_margin * self.u_max
        kind: TerminalKind = "hard" if hard else ("riccati" if terminal == "riccati" else "none")
        self._primary = _LtvQp(model, mpc, solver, self.Ts, kind)
        self._soft = (
            _LtvQp(model, mpc, solver, self.Ts, "soft")
            if hard and mpc.fallback == "soft_terminal"
            else None
        )
        self._plan_x: FloatArray | None = None
        self._plan_u: FloatArray | None = None
        self._plan_age = 0  # samples since the stored plan was solved

    def reset(self) -> None:
        """Forget the previous plan (the next sample linearizes at ``x_t`` throughout)."""
        self._plan_x = None
        self._plan_u = None
        self._plan_age = 0

    def _candidate(self, x_t: FloatArray) -> FloatArray:
        """Linearization points x̄_0..x̄_{N-1}: x_t, then the stored plan shifted to now."""
        pts = np.tile(x_t, (self.N, 1))
        if self._plan_x is not None:
            shift = self._plan_age + 1
            for k in range(1, self.N):
                pts[k] = self._plan_x[min(k + shift, self.N)]
        return pts

    def steady_state(self, y_ref: FloatArray, d_hat: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(x_r, u_r)``: the reference's steady state under the held ``d_hat`` (rad/s²)."""
        x_r = np.concatenate([np.asarray(y_ref, dtype=float), np.zeros(3)])
        u_r = np.clip(-self.model.J * d_hat, -self._u_r_max, self._u_r_max)
        return x_r, u_r

    def _plan(self, result: QpResult, nx: int) -> tuple[FloatArray, FloatArray]:
        x_plan = result.x[:nx].reshape(self.N + 1, N_STATE)
        u_plan = np.clip(result.x[nx:].reshape(self.N, N_INPUT), -self.u_max, self.u_max)
        return x_plan, u_plan

    def solve(self, x_t: FloatArray, d_hat: FloatArray, y_ref: FloatArray) -> LtvMpcSolution:
        """One sample: never raises for a solver outcome; a failure gives the fallback."""
        x_t = np.asarray(x_t, dtype=float)
        d_hat = np.asarray(d_hat, dtype=float)
        x_r, u_r = self.steady_state(np.asarray(y_ref, dtype=float), d_hat)
        if not (np.isfinite(x_t).all() and np.isfinite(d_hat).all() and np.isfinite(x_r).all()):
            return self._shifted_or_safe(
                "invalid input: x_t, d_hat and y_ref must be finite", x_t, x_r, u_r, 0.0, None
            )
        stages = [discretize(self.model.linearize(p), self.Ts) for p in self._candidate(x_t)]
        result, reason = self._primary.solve(x_t, stages, d_hat, x_r, u_r)
        elapsed = 0.0 if result is None else result.solve_time_s
        if result is not None and result.ok:
            x_plan, u_plan = self._plan(result, self._primary.nx)
            self._plan_x, self._plan_u, self._plan_age = x_plan, u_plan, 0
            return LtvMpcSolution(
                u_plan[0].copy(), True, "solved", x_plan, u_plan, x_r, u_r, elapsed, stages[0]
            )
        status = result.status if result is not None else (reason or "not solved")
        if self._soft is not None:
            soft, soft_reason = self._soft.solve(x_t, stages, d_hat, x_r, u_r)
            elapsed += 0.0 if soft is None else soft.solve_time_s
            if soft is not None and soft.ok:
                x_plan, u_plan = self._plan(soft, self._soft.nx)
                self._plan_x, self._plan_u, self._plan_age = x_plan, u_plan, 0
                return LtvMpcSolution(
                    u_plan[0].copy(),
                    False,
                    f"{status}; soft terminal",
                    x_plan,
                    u_plan,
                    x_r,
                    u_r,
                    elapsed,
                    stages[0],
                )
            status += f"; soft terminal: {soft.status if soft is not None else soft_reason}"
        return self._shifted_or_safe(status, x_t, x_r, u_r, elapsed, stages[0])

    def _shifted_or_safe(
        self,
        status: str,
        x_t: FloatArray,
        x_r: FloatArray,
        u_r: FloatArray,
        elapsed: float,
        first: DiscreteModel | None,
    ) -> LtvMpcSolution:
        N = self.N
        if not np.isfinite(u_r).all():
            u_r = np.zeros(N_INPUT)
        use_plan = self.fallback != "safe_input" and self._plan_x is not None
        if use_plan and self._plan_u is not None and self._plan_age + 1 < N:
            assert self._plan_x is not None
            self._plan_age += 1
            s = self._plan_age
            u_plan = np.vstack([self._plan_u[s:], np.tile(u_r, (s, 1))])
            x_plan = np.vstack([self._plan_x[s:], np.tile(self._plan_x[-1], (s, 1))])
            status += "; shifted plan"
        else:
            self.reset()
            u_plan = np.tile(u_r, (N, 1))
            x_plan = np.tile(x_t if np.isfinite(x_t).all() else x_r, (N + 1, 1))
            status += "; safe input"
        u = np.clip(u_plan[0], -self.u_max, self.u_max)
        return LtvMpcSolution(u, False, status, x_plan, u_plan, x_r, u_r, elapsed, first)


class EsoLtvMpcController:
    """ESO + :class:`LtvTrackingMpc`; implements ``AttitudeController``.

    Each sample: the ESO (the proposed controller's, same gain and measured outputs) is updated
    with this sample's measurement and the input applied over the last period, under the model
    the MPC used for it; ``d_hat`` is held over the horizon. ``x_t`` follows
    ``cfg.mpc.initial_state`` as for the proposed controller: the measured angles and rates
    ("measured", or "auto" when the ESO measures rates), else the ESO's estimate.
    """

    def __init__(
        self,
        model: CoaxialAttitudeModel,
        cfg: ControllerConfig,
        *,
        eso_gain: FloatArray | None = None,
        name: str = "eso_ltv_mpc",
    ) -> None:
        self.name = name
        self.sample_time_s = cfg.sample_time_s
        self.model = model
        self.eso = ExtendedStateObserver.from_config(model, cfg, eso_gain)
        self.mpc = LtvTrackingMpc(
            model,
            cfg.mpc,
            cfg.solver,
            cfg.sample_time_s,
            terminal=cfg.ltv_mpc.terminal,
        )
        self._x_t_measured = cfg.x_t_measured
        self._u_prev = np.zeros(N_INPUT)
        self._model_prev: DiscreteModel | None = None

    @classmethod
    def from_config(
        cls, rigid_body: RigidBody, cfg: ControllerConfig, **kw: object
    ) -> EsoLtvMpcController:
        """The baseline for an airframe's rigid body and ``cfg`` (``kw`` as in ``__init__``)."""
        return cls(CoaxialAttitudeModel.from_rigid_body(rigid_body), cfg, **kw)  # type: ignore[arg-type]

    def reset(self, x0: FloatArray) -> None:
        """Start from ``x0`` with zero disturbance estimate, zero last input and no plan."""
        self.eso.reset(np.asarray(x0, dtype=float))
        self.mpc.reset()
        self._u_prev = np.zeros(N_INPUT)
        self._model_prev = None

    def step(self, measurement: Measurement, reference_rad: FloatArray) -> ControlOutput:
        """One sample (class docstring); the output's ``u_Nm`` is always finite and bounded."""
        angles = np.asarray(measurement.angles_rad, dtype=float)
        rates = np.asarray(measurement.rates_rad_s, dtype=float)
        y = angles if self.eso.measured == "angles" else np.concatenate([angles, rates])
        est = self.eso.update(y, self._u_prev, self._model_prev)
        x_t = np.concatenate([angles, rates]) if self._x_t_measured else est.x_hat
        sol = self.mpc.solve(x_t, est.d_hat, np.asarray(reference_rad, dtype=float))
        self._u_prev = sol.u
        self._model_prev = sol.model_0
        return ControlOutput(
            u_Nm=sol.u,
            ok=sol.ok,
            status=sol.status,
            solve_time_s=sol.solve_time_s,
            x_hat=x_t,
            d_hat=est.d_hat,
            x_s=sol.x_r,
            u_s=sol.u_r,
            y_s=sol.x_r[:3].copy(),
            x_pred=sol.x_plan[1].copy(),
        )
