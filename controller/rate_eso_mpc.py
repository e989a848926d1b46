"""ESO + steady-state MPC at rate level: the proposed controller for autopilots that take
body-rate setpoints (:mod:`controller.rate_model`).

The same observer and the same Problem (10) as :mod:`controller.eso_mpc`, on the
rate-commanded model, with the commanded rate as the input; the ESO's lumped disturbance sits
on the rate dynamics. One :meth:`RateEsoMpcController.step` per sample:

1. the ESO predicts with the command that *acted* over the last period (per axis, the one sent
   ``delay`` samples before: :meth:`RateResponse.delay_samples`) and corrects with the measured
   angles (and rates, if configured);
2. ``x_t`` (the estimate, or the measurement as ``mpc.initial_state`` says) is carried over the
   delay with the commands already sent but not yet acting (a Smith predictor on the model
   linearized at ``x_t``), so the MPC plans the command that acts ``delay`` from now;
3. Problem (10) is solved there with ``d_hat`` limited to what the bounded commands can hold
   (:func:`holdable_disturbance`); its first input is the rate to command, always finite and
   within ``RateResponse.rate_limit_rad_s`` (the MPC's fallback chain otherwise).

Why the limit: the steady input that holds a rate at zero under ``d`` is ``-tau d``, and
Problem (10) bounds it by ``steady_state_margin * rate_limit``. A disturbance estimate past
``margin * rate_limit / tau`` leaves the steady-state set empty, so Problem (10) *and* its
soft-terminal fallback are infeasible and the chain falls through to a shifted old plan. On
ArduPilot's coax SITL that was 42 % of the plans (yaw: ``tau`` 0.5 s, limit 0.5 rad/s, feasible
only for ``|d| < 1 rad/s²``). A disturbance the bounds cannot hold is one no command cancels:
planning against the holdable part keeps the plan (and its steady state at the bound) the best
the vehicle can do, and the estimate itself is reported unchanged.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from controller.eso import ExtendedStateObserver, extended_model, gain_on_extended_model
from controller.model import DiscreteModel, FloatArray, discretize
from controller.mpc import MpcSolution, SteadyStateMPC
from controller.params import ControllerConfig, EsoConfig
from controller.rate_model import RateCommandedModel, RateResponse
from controller.types import Measurement


@dataclass(frozen=True)
class RateControlOutput:
    """One step: ``rate_cmd_rad_s`` is always finite and within the rate limits.

    ``ok`` False: the MPC's fallback gave the command and ``status`` says why. ``x_hat`` is the
    state the plan started from (after the delay), ``x_pred`` the plan's next state (its rates
    are Figure 9's "expected rate"); None where the fallback has no such value.
    """

    rate_cmd_rad_s: FloatArray
    ok: bool
    status: str
    solve_time_s: float
    d_hat: FloatArray
    x_hat: FloatArray | None = None
    x_s: FloatArray | None = None
    u_s: FloatArray | None = None
    y_s: FloatArray | None = None
    x_pred: FloatArray | None = None


def holdable_disturbance(
    d_hat: FloatArray, tau: FloatArray, rate_limit: FloatArray, margin: float
) -> FloatArray:
    """``d_hat`` clipped per axis to ``±margin * rate_limit / tau``: the largest disturbance
    whose steady input ``-tau d`` is within Problem (10)'s steady-state bound (module
    docstring). A non-finite ``d_hat`` is returned as it is (the MPC refuses it)."""
    bound = margin * np.asarray(rate_limit, dtype=float) / np.asarray(tau, dtype=float)
    out: FloatArray = np.clip(np.asarray(d_hat, dtype=float), -bound, bound)
    return out


def rate_horizon(response: RateResponse, Ts: float, minimum: int) -> int:
    """Problem (10)'s horizon at rate level: at least ``minimum``, and long enough to cover the
    slowest axis' delay and two of its lags, ``ceil((max delay + 2 max tau) / Ts)``.

    The terminal constraint asks every body rate to be zero ``N`` periods after the delay;
    with ArduPilot's yaw (lag 0.2 s, delay 0.15 s: three periods at 20 Hz) the paper's N = 4
    left one period to do it in, and Problem (10) was infeasible whenever the yaw rate was
    more than the bound could stop (a quarter of the plans in a simulated ArduPilot flight, 1 %
    at N = 11).
    """
    need = (max(response.delay_s) + 2.0 * max(response.time_constant_s)) / Ts
    return max(int(minimum), math.ceil(need - 1e-9))


def place_rate_gain(model: RateCommandedModel, Ts: float, eso_cfg: EsoConfig) -> FloatArray:
    """``L_c`` of the ESO on the rate model at hover, placed as :mod:`controller.eso` places
    it (configured poles with scipy's YT method, or the per-axis bandwidth triple pole)."""
    return gain_on_extended_model(extended_model(model, Ts), Ts, eso_cfg, placement="yt")


class RateEsoMpcController:
    """ESO + Problem (10) on the rate-commanded model with a delay predictor (module docstring).

    ``cfg`` is the controller configuration (sample time, ESO, MPC weights and horizon, solver);
    its ``mpc.input_limit_Nm`` is replaced by ``response.rate_limit_rad_s``: the bounds here
    are commanded rates in rad/s. ``use_disturbance_estimate=False`` is the model-based
    baseline: the ESO still runs (and ``d_hat`` is reported) but the plan assumes zero.
    """

    name = "rate_eso_mpc"

    def __init__(
        self,
        response: RateResponse,
        cfg: ControllerConfig,
        *,
        eso_gain: FloatArray | None = None,
        use_disturbance_estimate: bool = True,
    ) -> None:
        self.response = response
        self.use_disturbance_estimate = use_disturbance_estimate
        self.sample_time_s = Ts = cfg.sample_time_s
        self.model = RateCommandedModel(response.time_constant_s)
        mpc_cfg = dataclasses.replace(cfg.mpc, input_limit_Nm=response.rate_limit_rad_s)
        self.cfg = dataclasses.replace(cfg, mpc=mpc_cfg)
        gain = place_rate_gain(self.model, Ts, cfg.eso) if eso_gain is None else eso_gain
        self.eso = ExtendedStateObserver(self.model, Ts, gain, cfg.eso.measured)
        self.mpc = SteadyStateMPC(self.model, Ts, mpc_cfg, cfg.solver)
        self.delay_steps = response.delay_samples(Ts)
        self._umax = np.asarray(response.rate_limit_rad_s, dtype=float)
        self._margin = float(mpc_cfg.steady_state_margin)
        self._x_from_measurement = self.cfg.x_t_measured
        self._rates_measured = cfg.eso.measured == "angles_and_rates"
        self._depth = max(self.delay_steps) + 1
        self._sent: deque[FloatArray] = deque([np.zeros(3)] * self._depth, maxlen=self._depth)
        self.last_solution: MpcSolution | None = None
        self._dm_prev: DiscreteModel | None = None

    @property
    def failures(self) -> int:
        """Steps where Problem (10) was not solved."""
        return self.mpc.failures

    def reset(self, x0: FloatArray) -> None:
        """Start again from ``x0`` (6,), zero disturbance estimate, no command in flight."""
        self.eso.reset(np.asarray(x0, dtype=float))
        self.mpc.reset()
        self._sent = deque([np.zeros(3)] * self._depth, maxlen=self._depth)
        self.last_solution = None
        self._dm_prev = None

    def _sent_ago(self, k: int) -> FloatArray:
        """The command sent ``k`` periods before the last one (0: the last one)."""
        return self._sent[-1 - k]

    def step(self, measurement: Measurement, reference_rad: FloatArray) -> RateControlOutput:
        """One sample; see the module docstring. Never raises or warns for bad values."""
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            return self._step(measurement, reference_rad)

    def _step(self, measurement: Measurement, reference_rad: FloatArray) -> RateControlOutput:
        angles = np.asarray(measurement.angles_rad, dtype=float)
        rates = np.asarray(measurement.rates_rad_s, dtype=float)
        if angles.shape != (3,) or rates.shape != (3,):
            angles, rates = np.full(3, np.nan), np.full(3, np.nan)
        y = np.concatenate([angles, rates]) if self._rates_measured else angles
        acted = np.array([self._sent_ago(n)[i] for i, n in enumerate(self.delay_steps)])
        # The ESO predicts with the model linearized at the previous x_t (as eso_mpc's does).
        est = self.eso._update(y, acted, self._dm_prev)
        x_t = np.concatenate([angles, rates]) if self._x_from_measurement else est.x_hat
        d_hat = est.d_hat
        d_used = (
            holdable_disturbance(d_hat, self.model.tau, self._umax, self._margin)
            if self.use_disturbance_estimate
            else np.zeros(3)
        )
        if est.corrected and math.isfinite(float(x_t @ x_t)):
            dm_t = discretize(self.model.linearize(x_t), self.sample_time_s)
            x0 = self._over_the_delay(x_t, d_used, dm_t)
            dm = dm_t if x0 is x_t else discretize(self.model.linearize(x0), self.sample_time_s)
            self._dm_prev = dm_t
            sol = self.mpc._solve(x0, d_used, np.asarray(reference_rad, dtype=float), dm)
            status = sol.status
        else:
            x0 = np.full(6, np.nan)
            self._dm_prev = None
            sol = self.mpc._solve(x0, d_used, np.asarray(reference_rad, dtype=float), None)
            status = "invalid measurement: not finite; " + sol.status
        self.last_solution = sol
        self._sent.append(sol.u)
        return RateControlOutput(
            rate_cmd_rad_s=sol.u,
            ok=sol.ok,
            status=status,
            solve_time_s=sol.solve_time_s,
            d_hat=d_hat,
            x_hat=_finite_or_none(x0),
            x_s=_finite_or_none(sol.x_s),
            u_s=_finite_or_none(sol.u_s),
            y_s=_finite_or_none(sol.y_s),
            x_pred=_finite_or_none(sol.x_plan[1]),
        )

    def _over_the_delay(self, x_t: FloatArray, d_hat: FloatArray, dm: DiscreteModel) -> FloatArray:
        """``x_t`` carried over each axis' delay with the commands sent but not yet acting,
        on ``dm`` (the model linearized at ``x_t``); ``x_t`` itself without a delay."""
        n_max = max(self.delay_steps)
        if n_max == 0:
            return x_t
        x = x_t.copy()
        for j in range(n_max):
            # At j periods from now axis i feels the command sent n_i - 1 - j periods ago.
            u = np.array(
                [
                    self._sent_ago(n - 1 - j)[i] if j < n else 0.0
                    for i, n in enumerate(self.delay_steps)
                ]
            )
            nxt = dm.Ad @ x + dm.Bd @ u + dm.Gd @ d_hat + dm.c
            for i, n in enumerate(self.delay_steps):
                if j < n:  # an axis with a shorter delay stays where its delay ends
                    x[i], x[3 + i] = nxt[i], nxt[3 + i]
        return x


def _finite_or_none(v: FloatArray) -> FloatArray | None:
    return v if math.isfinite(float(v @ v)) else None
