"""The proposed controller: the ESO feeding the steady-state MPC (the paper's Figure 2).

One :meth:`EsoMpcController.step` per sample:

1. the ESO predicts with the model and input of the previous step and corrects with the
   measured angles (and rates, if configured);
2. ``x_t`` is chosen (``mpc.initial_state``: "auto" takes the measurement when the ESO measures
   rates, else the estimate; "measured" the measured angles and rates; "estimated" the estimate);
3. the model is linearized at ``x_t`` (affine term included) and discretized once; the same
   :class:`~controller.model.DiscreteModel` serves the MPC now and the ESO's prediction at the
   next step, so ``d_hat`` holds only what that model leaves out;
4. the MPC solves Problem (10) with ``d_hat`` (or zero, for the paper's model-based baseline).

``input_delay_s`` (default 0) is the time from the sample to when a command acts: the airframe's
servo lag (a first-order lag ``T`` is, to first order in frequency, a delay ``T``) plus any
transport latency. With it the ESO predicts with the inputs that *acted* over the last period
(their time-weighted mean, exact for the rates) and ``x_t`` is carried over the delay with the
commands already sent (a Smith predictor on the model linearized at ``x_t``), so the MPC plans
the command for when it acts. Without it, at 20 Hz a 20 ms servo lag leaves the loop with a
model of the right inertia about 10 ms of delay margin (``benchmarks/sysid_truth.py``).

A non-finite measurement never reaches the solver: the ESO only predicts and the MPC's fallback
gives the input (``ok`` False, ``status`` says why). The input is always finite and within bounds;
the other outputs are None where the fallback has no such value (no plan, no steady state).
``d_hat`` is always the ESO's estimate (also for the model-based baseline, which does not use it).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from controller.eso import ExtendedStateObserver
from controller.model import (
    CoaxialAttitudeModel,
    DiscreteModel,
    FloatArray,
    Linearization,
    discretize,
)
from controller.mpc import MpcSolution, SteadyStateMPC
from controller.params import ControllerConfig, RigidBody
from controller.types import ControlOutput, Measurement


class EsoMpcController:
    """ESO + steady-state MPC; implements :class:`controller.types.AttitudeController`.

    ``eso_gain`` overrides the placed gain (e.g. parameters read back from a vehicle);
    ``use_disturbance_estimate=False`` gives the paper's "model-based MPC": the ESO still runs
    (for the state estimate, and ``d_hat`` is still reported) but the prediction uses zero.
    ``input_delay_s``: see the module docstring.
    """

    name = "proposed"

    def __init__(
        self,
        model: CoaxialAttitudeModel,
        cfg: ControllerConfig,
        *,
        eso_gain: FloatArray | None = None,
        use_disturbance_estimate: bool = True,
        name: str = "proposed",
        input_delay_s: float = 0.0,
    ) -> None:
        if not (math.isfinite(input_delay_s) and 0.0 <= input_delay_s <= 10.0):
            raise ValueError(f"input_delay_s: expected 0 to 10 s, got {input_delay_s!r}")
        self.name = name
        self.model = model
        self.cfg = cfg
        self.sample_time_s = cfg.sample_time_s
        self.eso = ExtendedStateObserver.from_config(model, cfg, eso_gain)
        self.mpc = SteadyStateMPC.from_config(model, cfg)
        self.use_disturbance_estimate = use_disturbance_estimate
        self._x_from_measurement = cfg.x_t_measured
        self._rates_measured = cfg.eso.measured == "angles_and_rates"
        self._zero_d = np.zeros(3)
        self._u_prev = np.zeros(3)
        self._dm_prev: DiscreteModel | None = None
        self.last_solution: MpcSolution | None = None
        self.input_delay_s = float(input_delay_s)
        # The inputs sent, newest last: enough to cover the delay and the period before it.
        self._depth = math.ceil(self.input_delay_s / self.sample_time_s) + 2
        self._sent: deque[FloatArray] = deque([np.zeros(3)] * self._depth, maxlen=self._depth)

    @classmethod
    def from_config(
        cls,
        rigid_body: RigidBody,
        cfg: ControllerConfig,
        *,
        eso_gain: FloatArray | None = None,
        use_disturbance_estimate: bool = True,
        name: str = "proposed",
        input_delay_s: float = 0.0,
    ) -> EsoMpcController:
        """The controller of ``configs/controller.toml`` for an airframe's rigid body."""
        return cls(
            CoaxialAttitudeModel.from_rigid_body(rigid_body),
            cfg,
            eso_gain=eso_gain,
            use_disturbance_estimate=use_disturbance_estimate,
            name=name,
            input_delay_s=input_delay_s,
        )

    @property
    def failures(self) -> int:
        """Steps where Problem (10) was not solved (the MPC's count)."""
        return self.mpc.failures

    def reset(self, x0: FloatArray) -> None:
        """Start again from ``x0`` with zero disturbance estimate and zero previous input."""
        self.eso.reset(np.asarray(x0, dtype=float))
        self.mpc.reset()
        self._u_prev = np.zeros(3)
        self._dm_prev = None
        self.last_solution = None
        self._sent = deque([np.zeros(3)] * self._depth, maxlen=self._depth)

    def step(self, measurement: Measurement, reference_rad: FloatArray) -> ControlOutput:
        """One sample; see the module docstring. Never raises or warns for bad values."""
        # One floating-point guard for the whole step: an overflow becomes a non-finite value
        # that the checks turn into a status, never a warning (an error under the test suite).
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            return self._step(measurement, reference_rad)

    def _step(self, measurement: Measurement, reference_rad: FloatArray) -> ControlOutput:
        angles = np.asarray(measurement.angles_rad, dtype=float)
        rates = np.asarray(measurement.rates_rad_s, dtype=float)
        if angles.shape != (3,) or rates.shape != (3,):  # treated as not finite, not raised
            angles, rates = np.full(3, np.nan), np.full(3, np.nan)
        y = np.concatenate([angles, rates]) if self._rates_measured else angles
        delayed = self.input_delay_s > 0.0
        u_acted = self._acted_mean() if delayed else self._u_prev
        est = self.eso._update(y, u_acted, self._dm_prev)
        x_t = np.concatenate([angles, rates]) if self._x_from_measurement else est.x_hat
        d_hat = est.d_hat
        d_used = d_hat if self.use_disturbance_estimate else self._zero_d
        dm: DiscreteModel | None = None
        if est.corrected and math.isfinite(float(x_t @ x_t)):
            lin = self.model.linearize(x_t)
            dm = discretize(lin, self.sample_time_s)
            x0 = x_t
            if delayed:
                # The plan keeps the model linearized at x_t: x0 is one delay (a few periods at
                # most) away, carried on that same linearization.
                x0 = self._over_the_delay(x_t, d_used, lin, dm)
                if not math.isfinite(float(x0 @ x0)):  # an overflow: plan from x_t, not refuse
                    x0 = x_t
            sol = self.mpc._solve(x0, d_used, reference_rad, dm)
            status = sol.status
            if est.reinitialized:
                status = "observer re-initialized from the measurement; " + status
        else:
            # Never plan from a bad measurement: the MPC refuses the state, counts the failure
            # and gives its fallback input.
            sol = self.mpc._solve(np.full(6, np.nan), d_used, reference_rad, None)
            status = "invalid measurement: not finite; " + sol.status
        self.last_solution = sol
        self._u_prev = sol.u
        self._sent.append(sol.u)
        # The model the ESO predicts with next: the MPC's, or (None) its own at x_hat.
        self._dm_prev = dm
        if sol.ok:  # a solved plan and the state it started from are finite (checked)
            return ControlOutput(
                u_Nm=sol.u,
                ok=True,
                status=status,
                solve_time_s=sol.solve_time_s,
                x_hat=x_t,
                d_hat=d_hat,
                x_s=sol.x_s,
                u_s=sol.u_s,
                y_s=sol.y_s,
                x_pred=sol.x_plan[1],
            )
        return ControlOutput(
            u_Nm=sol.u,
            ok=False,
            status=status,
            solve_time_s=sol.solve_time_s,
            x_hat=_finite_or_none(x_t),
            d_hat=d_hat,
            x_s=_finite_or_none(sol.x_s),
            u_s=sol.u_s,
            y_s=_finite_or_none(sol.y_s),
            x_pred=_finite_or_none(sol.x_plan[1]),
        )

    def _acting(self, s: float) -> tuple[FloatArray, float]:
        """The input acting at ``t_k + s`` (``t_k`` this sample's instant, ``s`` from one period
        before it to the end of the delay after it) and the time from there until the next one
        takes over. The input sent at ``t_j`` acts over ``[t_j + delay, t_{j+1} + delay)``; the
        one being computed now is not among them (it acts from ``t_k + delay``)."""
        Ts, D = self.sample_time_s, self.input_delay_s
        j = math.floor((s - D) / Ts + 1e-9)  # sent at t_{k+j}, j <= -1; self._sent[-1] is k-1
        return self._sent[j], (j + 1) * Ts + D - s

    def _acted_mean(self) -> FloatArray:
        """The time-weighted mean of the inputs that acted over the last period."""
        Ts = self.sample_time_s
        total = np.zeros(3)
        s = -Ts
        while s < -1e-9:
            u, left = self._acting(s)
            dt = min(left, -s)
            total += dt * u
            s += dt
        out: FloatArray = total / Ts
        return out

    def _over_the_delay(
        self, x_t: FloatArray, d: FloatArray, lin: Linearization, dm: DiscreteModel
    ) -> FloatArray:
        """``x_t`` carried over the delay with the inputs sent but not yet acting, on the model
        linearized at ``x_t`` (``lin``; ``dm`` its discretization over one period).

        A stretch one period long is the MPC's own ``dm``; only a shorter one (a delay that is
        not a whole number of periods) costs a discretization. Re-linearizing at every stretch
        cost one linearization and one discretization each: five per step at 250 Hz with the
        20 ms servo lag, +0.44 ms on the off-board loop's median latency, for a state that moves
        a few milliradians over the delay.
        """
        x = x_t
        s = 0.0
        Ts = self.sample_time_s
        while s < self.input_delay_s - 1e-9:
            u, left = self._acting(s)
            dt = min(left, self.input_delay_s - s)
            dd = dm if abs(dt - Ts) <= 1e-12 * Ts else discretize(lin, dt)
            x = dd.Ad @ x + dd.Bd @ u + dd.Gd @ d + dd.c
            s += dt
        return x


def _finite_or_none(v: FloatArray) -> FloatArray | None:
    """``v``, or None where a fallback has no such value (a NaN would reach the log)."""
    return v if math.isfinite(float(v @ v)) else None
