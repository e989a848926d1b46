"""ESO-LTV-MPC, the paper's classic baseline (Section 4.1, item 3), in one stated form.

The problem solved at each sample ``t`` (``x_r = [y_r, 0, 0, 0]``, ``u_r = -J d_hat`` kept within
``steady_state_margin`` of the bounds: the reference's steady state under the held disturbance
estimate, exact for this plant because zero body rates make the gyroscopic and kinematic terms
vanish)::

    min   sum_{k=0}^{N-1} |x_k - x_r|_Q^2 + |u_k - u_r|_R^2   (+ |x_N - x_r|_Q^2 if no terminal)
    s.t.  x_0 = x_t
          x_{k+1} = Ad_k x_k + Bd_k u_k + Gd_k d_hat + c_k,   k = 0..N-1
          x_N = x_r                                     (terminal = "reference_steady_state")
          -u_max <= u_k <= u_max

``(Ad_k, Bd_k, Gd_k, c_k)`` is the exact ZOH of the model linearized (with its affine term) at the
candidate ``x̄_k``: ``x̄_0 = x_t`` and ``x̄_k = x*_{k+1}`` of the previous solution for ``k >= 1``
(the previous plan shifted by one sample; at the first sample every ``x̄_k = x_t``). The cost on
the angle rows is ``|y_k - y_r|`` weighted by Q's angle entries; N, Q, R and the bounds are the
proposed MPC's. Unlike Problem (10), there is no artificial steady state: the terminal state is the
reference itself, which is what makes the problem infeasible when the reference cannot be reached
in N samples within the bounds.

Fallback when OSQP does not return "solved" (counted, ``ok = False``, the status says why): the
next input of the last solved plan while it lasts (N - 1 samples), then ``u_r``; the candidate for
the next linearization is the shifted plan too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from controller.eso import ExtendedStateObserver
from controller.model import N_INPUT, N_STATE, CoaxialAttitudeModel, DiscreteModel, discretize
from controller.params import ControllerConfig, MpcConfig, RigidBody, SolverConfig
from controller.qp import FixedPatternQP, SparsityPattern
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


class LtvTrackingMpc:
    """The QP above, set up once on OSQP; each sample updates A's values, q, l and u only."""

    def __init__(
        self,
        model: CoaxialAttitudeModel,
        mpc: MpcConfig,
        solver: SolverConfig,
        sample_time_s: float,
        *,
        terminal: bool = True,
    ) -> None:
        self.model = model
        self.Ts = float(sample_time_s)
        self.N = N = mpc.horizon
        self.terminal = terminal
        self.u_max: FloatArray = np.asarray(mpc.input_limit_Nm, dtype=float)
        self._u_r_max = mpc.steady_state_margin * self.u_max
        n, m = N_STATE, N_INPUT
        self._nx = n * (N + 1)
        nz = self._nx + m * N
        self._Q = np.asarray(mpc.q_diag, dtype=float)
        self._R = np.asarray(mpc.r_diag, dtype=float)
        # Constraint rows: x_0, N dynamics blocks, (terminal), input bounds.
        self._row_dyn = n
        self._row_term = n + n * N
        self._row_u = self._row_term + (n if terminal else 0)
        n_con = self._row_u + m * N
        pattern = SparsityPattern((n_con, nz))
        pattern.add("x0", 0, 0, np.eye(n), np.eye(n, dtype=bool))
        lin0 = discretize(model.linearize(np.zeros(n)), self.Ts)
        for k in range(N):
            r = self._row_dyn + n * k
            pattern.add(f"I{k}", r, n * (k + 1), np.eye(n), np.eye(n, dtype=bool))
            pattern.add(f"A{k}", r, n * k, -lin0.Ad)  # dense: every entry structural
            pattern.add(f"B{k}", r, self._x_col_u(k), -lin0.Bd)
        if terminal:
            pattern.add("xN", self._row_term, n * N, np.eye(n), np.eye(n, dtype=bool))
        pattern.add("u", self._row_u, self._nx, np.eye(m * N), np.eye(m * N, dtype=bool))
        A = pattern.build()
        self._idx_A = [pattern.indices(f"A{k}") for k in range(N)]
        self._idx_B = [pattern.indices(f"B{k}") for k in range(N)]
        x_weights = [self._Q] * N + [self._Q if not terminal else np.zeros(n)]
        self._p_diag = np.concatenate([*x_weights, np.tile(self._R, N)])
        P = sp.diags(self._p_diag, format="csc")
        lo, hi = self._bounds(np.zeros(n), np.zeros((N, n)), np.zeros(n))
        self._qp = FixedPatternQP(P, np.zeros(nz), A, lo, hi, solver)
        self._Ax = self._qp.a_data
        self._plan_x: FloatArray | None = None
        self._plan_u: FloatArray | None = None
        self._plan_age = 0  # samples since the stored plan was solved

    def _x_col_u(self, k: int) -> int:
        return self._nx + N_INPUT * k

    def _bounds(
        self, x_t: FloatArray, affine: FloatArray, x_r: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        rhs = [x_t, affine.ravel()]
        if self.terminal:
            rhs.append(x_r)
        eq = np.concatenate(rhs)
        ub = np.tile(self.u_max, self.N)
        return np.concatenate([eq, -ub]), np.concatenate([eq, ub])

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

    def solve(self, x_t: FloatArray, d_hat: FloatArray, y_ref: FloatArray) -> LtvMpcSolution:
        """One sample: never raises for a solver outcome; a failure gives the fallback."""
        x_t = np.asarray(x_t, dtype=float)
        d_hat = np.asarray(d_hat, dtype=float)
        x_r, u_r = self.steady_state(np.asarray(y_ref, dtype=float), d_hat)
        N, n = self.N, N_STATE
        reason: str | None = None
        if not (np.isfinite(x_t).all() and np.isfinite(d_hat).all() and np.isfinite(x_r).all()):
            reason = "invalid input: x_t, d_hat and y_ref must be finite"
        result = None
        first: DiscreteModel | None = None
        if reason is None:
            affine = np.empty((N, n))
            for k, point in enumerate(self._candidate(x_t)):
                dm = discretize(self.model.linearize(point), self.Ts)
                if k == 0:
                    first = dm
                self._Ax[self._idx_A[k]] = -dm.Ad.ravel()
                self._Ax[self._idx_B[k]] = -dm.Bd.ravel()
                affine[k] = dm.c + dm.Gd @ d_hat
            q = -self._p_diag * np.concatenate([np.tile(x_r, N + 1), np.tile(u_r, N)])
            lo, hi = self._bounds(x_t, affine, x_r)
            reason = self._qp.update(q=q, lower=lo, upper=hi, Ax=self._Ax)
            if reason is None:
                result = self._qp.solve()
        elapsed = 0.0 if result is None else result.solve_time_s
        if result is not None and result.ok:
            z = result.x
            x_plan = z[: self._nx].reshape(N + 1, n)
            u_plan = np.clip(z[self._nx :].reshape(N, N_INPUT), -self.u_max, self.u_max)
            self._plan_x, self._plan_u, self._plan_age = x_plan, u_plan, 0
            return LtvMpcSolution(
                u_plan[0].copy(), True, "solved", x_plan, u_plan, x_r, u_r, elapsed, first
            )
        status = result.status if result is not None else (reason or "not solved")
        return self._fallback(status, x_t, x_r, u_r, elapsed, first)

    def _fallback(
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
        if self._plan_x is not None and self._plan_u is not None and self._plan_age + 1 < N:
            self._plan_age += 1
            s = self._plan_age
            u_plan = np.vstack([self._plan_u[s:], np.tile(u_r, (s, 1))])
            x_plan = np.vstack([self._plan_x[s:], np.tile(self._plan_x[-1], (s, 1))])
        else:
            self.reset()
            u_plan = np.tile(u_r, (N, 1))
            x_plan = np.tile(x_t if np.isfinite(x_t).all() else x_r, (N + 1, 1))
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
        gain = (
            eso_gain
            if eso_gain is not None
            else ExtendedStateObserver.place_gain(model, cfg.sample_time_s, cfg.eso)
        )
        self.eso = ExtendedStateObserver(model, cfg.sample_time_s, gain, cfg.eso.measured)
        self.mpc = LtvTrackingMpc(
            model,
            cfg.mpc,
            cfg.solver,
            cfg.sample_time_s,
            terminal=cfg.ltv_mpc.terminal == "reference_steady_state",
        )
        mode = cfg.mpc.initial_state
        self._x_t_measured = mode == "measured" or (
            mode == "auto" and cfg.eso.measured == "angles_and_rates"
        )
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
