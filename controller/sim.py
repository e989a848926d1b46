"""The closed-loop simulator: the nonlinear plant of Eq. (3) under a sampled attitude controller.

Each sample of period ``Ts = controller.sample_time_s``: the controller gets the exact angles and
body rates at ``t_k`` (the controller decides which it uses) and returns ``u_k``; the plant holds
``u_k`` (clipped to ``input_limit_Nm``) over ``[t_k, t_k + Ts)`` and is integrated with
``substeps`` RK4 steps of the model's ``f`` (:func:`rk4_time_varying`: the same step as
:meth:`CoaxialAttitudeModel.rk4_step` but with the disturbance evaluated at the stage times),
the disturbance converted to rad/s² by its units.

Pure: no files, no threads, and the clock is injectable. The clock only *measures* each
controller step (``step_time_s``); simulated time never depends on it.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from controller.disturbance import Disturbance, no_disturbance
from controller.eso_mpc import EsoMpcController
from controller.ltv_mpc import EsoLtvMpcController
from controller.model import CoaxialAttitudeModel, disturbance_to_acceleration
from controller.scenario import ControllerName, Scenario
from controller.smc import SlidingModeController
from controller.types import AttitudeController, Measurement

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class SimResult:
    """One closed-loop run; ``K`` samples, states at ``K + 1`` instants.

    ``x[k]`` is the state at ``t[k]``; ``u[k]``, ``d[k]`` (the disturbance as rad/s² at ``t[k]``),
    ``d_hat[k]`` (NaN for controllers without an estimate), ``ok[k]``, ``status[k]`` and the
    times belong to the sample at ``t[k]``, ``k < K``.
    """

    name: str
    t: FloatArray  # (K+1,) s
    x: FloatArray  # (K+1, 6)
    reference_rad: FloatArray  # (K+1, 3)
    u: FloatArray  # (K, 3) N·m, as applied to the plant
    d: FloatArray  # (K, 3) rad/s²
    d_hat: FloatArray  # (K, 3) rad/s²
    ok: BoolArray  # (K,)
    status: tuple[str, ...]  # (K,)
    step_time_s: FloatArray  # (K,) wall time of controller.step
    solve_time_s: FloatArray  # (K,) the controller's own QP time
    diverged_at_s: float | None = None  # when the plant left the model's domain (then NaN)

    @property
    def t_u(self) -> FloatArray:
        """Sample instants of ``u``, ``d`` and the statuses: ``t[:-1]``."""
        return self.t[:-1]

    @property
    def error_rad(self) -> FloatArray:
        """Tracking error ``y - y_r`` (K+1, 3)."""
        out: FloatArray = self.x[:, :3] - self.reference_rad
        return out

    @property
    def failures(self) -> int:
        """Samples where the controller's input came from its fallback."""
        return int(np.count_nonzero(~self.ok))


def simulate(
    model: CoaxialAttitudeModel,
    controller: AttitudeController,
    *,
    reference_rad: ArrayLike | Callable[[float], FloatArray],
    duration_s: float,
    x0: ArrayLike | None = None,
    disturbance: Disturbance | None = None,
    input_limit_Nm: ArrayLike | None = None,
    substeps: int = 10,
    timer: Callable[[], float] = time.perf_counter,
) -> SimResult:
    """Run ``controller`` on ``model`` for ``duration_s`` from ``x0`` (default: rest at zero).

    ``reference_rad`` is a constant (3,) or a function of time. ``disturbance`` defaults to none;
    its ``units`` say how it enters (see :mod:`controller.disturbance`). ``input_limit_Nm`` (3,)
    saturates the plant's input; ``None`` applies the controller's input as is (it is bounded by
    the controller's own contract). A non-finite input is never applied: zero torque is, and the
    sample counts as a failure. If the plant leaves the model's domain (a non-finite state, or
    ``|theta| >= THETA_LIMIT_RAD`` near the Euler singularity), the run stops there:
    ``diverged_at_s`` says when, and every later sample is NaN.
    """
    Ts = float(controller.sample_time_s)
    K = round(duration_s / Ts)
    if K < 1:
        raise ValueError(f"duration_s: expected at least one sample of {Ts} s, got {duration_s}")
    if substeps < 1:
        raise ValueError(f"substeps: expected >= 1, got {substeps}")
    dist = disturbance if disturbance is not None else no_disturbance()
    ref_fn: Callable[[float], FloatArray]
    if callable(reference_rad):
        ref_fn = reference_rad
    else:
        ref_const = np.asarray(reference_rad, dtype=float).reshape(3)
        ref_fn = lambda _t: ref_const  # noqa: E731
    u_lim = None if input_limit_Nm is None else np.asarray(input_limit_Nm, dtype=float).reshape(3)
    x = np.zeros(6) if x0 is None else np.asarray(x0, dtype=float).reshape(6).copy()

    t: FloatArray = np.arange(K + 1, dtype=float) * Ts
    xs = np.empty((K + 1, 6))
    refs = np.empty((K + 1, 3))
    us = np.empty((K, 3))
    ds = np.empty((K, 3))
    d_hats = np.full((K, 3), np.nan)
    ok = np.empty(K, dtype=bool)
    status: list[str] = []
    step_time = np.empty(K)
    solve_time = np.empty(K)
    h = Ts / substeps
    diverged_at: float | None = None

    def accel(tt: float) -> FloatArray:
        return disturbance_to_acceleration(dist(tt), dist.units, model.J)

    controller.reset(x.copy())
    xs[0] = x
    for k in range(K):
        tk = float(t[k])
        ref = np.asarray(ref_fn(tk), dtype=float)
        refs[k] = ref
        meas = Measurement(angles_rad=x[:3].copy(), rates_rad_s=x[3:].copy())
        t0 = timer()
        out = controller.step(meas, ref)
        step_time[k] = timer() - t0
        solve_time[k] = out.solve_time_s
        u = np.asarray(out.u_Nm, dtype=float)
        ok[k], st = out.ok, out.status
        if u.shape != (3,) or not np.isfinite(u).all():
            u, ok[k], st = np.zeros(3), False, "controller returned a non-finite input"
        if u_lim is not None:
            u = np.clip(u, -u_lim, u_lim)
        us[k] = u
        status.append(st)
        if out.d_hat is not None:
            d_hats[k] = out.d_hat
        ds[k] = accel(tk)
        x_next = _plant_step(model, x, u, accel, tk, h, substeps)
        if x_next is None:
            diverged_at = tk + Ts
            xs[k + 1 :] = np.nan
            refs[k + 1 :] = ref
            us[k + 1 :] = np.nan
            ds[k + 1 :] = np.nan
            d_hats[k + 1 :] = np.nan
            ok[k + 1 :] = True
            status.extend(["not run: the plant diverged"] * (K - k - 1))
            step_time[k + 1 :] = np.nan
            solve_time[k + 1 :] = np.nan
            break
        x = x_next
        xs[k + 1] = x
    else:
        refs[K] = np.asarray(ref_fn(float(t[K])), dtype=float)
    return SimResult(
        name=controller.name,
        t=t,
        x=xs,
        reference_rad=refs,
        u=us,
        d=ds,
        d_hat=d_hats,
        ok=ok,
        status=tuple(status),
        step_time_s=step_time,
        solve_time_s=solve_time,
        diverged_at_s=diverged_at,
    )


#: |theta| beyond which the Euler-angle model is not valid (it is singular at pi/2).
THETA_LIMIT_RAD = 1.5


def rk4_time_varying(
    model: CoaxialAttitudeModel,
    x: FloatArray,
    u: FloatArray,
    accel: Callable[[float], FloatArray],
    t: float,
    h: float,
) -> FloatArray:
    """One classic RK4 step of ``x_dot = f(x, u) + Bdist d(t)``, ``u`` held, ``d`` at stage times.

    :meth:`CoaxialAttitudeModel.rk4_step` holds ``d`` over the step, which makes a time-varying
    disturbance first-order accurate in ``h``; evaluating it at ``t``, ``t + h/2`` and ``t + h``
    keeps fourth order. For a constant ``d`` the two are the same step.
    """
    d_mid = accel(t + 0.5 * h)
    k1 = model.f(x, u, accel(t))
    k2 = model.f(x + 0.5 * h * k1, u, d_mid)
    k3 = model.f(x + 0.5 * h * k2, u, d_mid)
    k4 = model.f(x + h * k3, u, accel(t + h))
    out: FloatArray = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return out


def _plant_step(
    model: CoaxialAttitudeModel,
    x: FloatArray,
    u: FloatArray,
    accel: Callable[[float], FloatArray],
    tk: float,
    h: float,
    substeps: int,
) -> FloatArray | None:
    """One sample of the plant, or None when it leaves the model's domain (diverged)."""
    try:
        with np.errstate(over="raise", invalid="raise"):
            for j in range(substeps):
                x = rk4_time_varying(model, x, u, accel, tk + j * h, h)
    except (ValueError, OverflowError, FloatingPointError, ZeroDivisionError):
        return None
    if not np.isfinite(x).all() or abs(x[1]) >= THETA_LIMIT_RAD:
        return None
    return x


def build_controller(name: ControllerName, scenario: Scenario) -> AttitudeController:
    """The scenario's controller ``name``, in the form documented in the README.

    - ``proposed``: ESO + steady-state MPC (Problem 10).
    - ``model_based_mpc``: the same MPC with ``d_hat = 0`` and ``x_t`` measured (no observer in
      the loop at all, as in the paper's references [24, 25]).
    - ``eso_ltv_mpc``: :class:`controller.ltv_mpc.EsoLtvMpcController`.
    - ``smc``: :class:`controller.smc.SlidingModeController`.
    """
    body = scenario.airframe.rigid_body
    cfg = scenario.controller
    if name == "proposed":
        return EsoMpcController.from_config(body, cfg, name="proposed")
    if name == "model_based_mpc":
        measured = dataclasses.replace(
            cfg, mpc=dataclasses.replace(cfg.mpc, initial_state="measured")
        )
        return EsoMpcController.from_config(
            body, measured, use_disturbance_estimate=False, name="model_based_mpc"
        )
    if name == "eso_ltv_mpc":
        return EsoLtvMpcController.from_config(body, cfg, name="eso_ltv_mpc")
    if name == "smc":
        return SlidingModeController.from_config(body, cfg, name="smc")
    raise ValueError(f"unknown controller {name!r}")


def run_scenario(
    scenario: Scenario, *, timer: Callable[[], float] = time.perf_counter
) -> dict[str, SimResult]:
    """Every controller of ``scenario`` in closed loop, in the scenario's order."""
    model = CoaxialAttitudeModel.from_rigid_body(scenario.airframe.rigid_body)
    disturbance = scenario.disturbance.build()
    results: dict[str, SimResult] = {}
    for name in scenario.controllers:
        results[name] = simulate(
            model,
            build_controller(name, scenario),
            reference_rad=np.asarray(scenario.reference_rad),
            duration_s=scenario.duration_s,
            x0=np.asarray(scenario.x0),
            disturbance=disturbance,
            input_limit_Nm=np.asarray(scenario.controller.mpc.input_limit_Nm),
            substeps=scenario.substeps,
            timer=timer,
        )
    return results
