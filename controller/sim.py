"""The closed-loop simulator: the nonlinear plant of Eq. (3) under a sampled attitude controller.

Each sample of period ``Ts = controller.sample_time_s``: the controller gets the angles and body
rates at ``t_k`` (exact, or delayed and noisy per :class:`MeasurementModel`; the controller
decides which it uses) and returns ``u_k``; the plant holds ``u_k`` (clipped to
``input_limit_Nm``) over ``[t_k, t_k + Ts)`` and is integrated with ``substeps`` RK4 steps of
Eq. (3) with the disturbance evaluated at the stage times (:func:`rk4_time_varying`'s step,
unrolled on floats in :func:`_integrate_sample`: about 3x faster, equal to 1e-13), the
disturbance converted to rad/s² by its units.

Pure: no files, no threads, and the clock is injectable. The clock only *measures* each
controller step (``step_time_s``); simulated time never depends on it.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from controller.disturbance import Disturbance, no_disturbance, sample_disturbance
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


@dataclass(frozen=True)
class MeasurementModel:
    """What the controller sees instead of the exact state.

    ``noise_std`` (6,): white Gaussian noise on ``[phi, theta, psi, p, q, r]`` (rad, rad/s),
    drawn once per run from ``seed``; ``delay_s``: the measurement at ``t_k`` is the state at
    ``t_k - delay_s`` (linear interpolation between integration steps; the initial state before
    ``t = 0``).
    """

    noise_std: tuple[float, float, float, float, float, float] = (0.0,) * 6
    delay_s: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if len(self.noise_std) != 6 or not all(math.isfinite(v) and v >= 0 for v in self.noise_std):
            raise ValueError(f"noise_std: expected 6 non-negative numbers, got {self.noise_std}")
        if not (math.isfinite(self.delay_s) and self.delay_s >= 0):
            raise ValueError(f"delay_s: expected a non-negative number, got {self.delay_s}")

    @property
    def exact(self) -> bool:
        """No noise and no delay."""
        return self.delay_s == 0.0 and not any(self.noise_std)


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
    measurement: MeasurementModel | None = None,
    timer: Callable[[], float] = time.perf_counter,
) -> SimResult:
    """Run ``controller`` on ``model`` for ``duration_s`` from ``x0`` (default: rest at zero).

    ``reference_rad`` is a constant (3,) or a function of time. ``disturbance`` defaults to none;
    its ``units`` say how it enters (see :mod:`controller.disturbance`). ``input_limit_Nm`` (3,)
    saturates the plant's input; ``None`` applies the controller's input as is (it is bounded by
    the controller's own contract). ``measurement`` adds noise and delay to what the controller
    is given (default: the exact state). A non-finite input is never applied: zero torque is,
    and the sample counts as a failure. If the plant leaves the model's domain (a non-finite
    state, or ``|theta| >= THETA_LIMIT_RAD`` near the Euler singularity), the run stops there:
    ``diverged_at_s`` says when, and every later sample is NaN.

    The plant is integrated by :func:`_integrate_sample` (RK4 on Python floats, the disturbance
    sampled once for the whole run at every stage instant): the same arithmetic as
    :func:`rk4_time_varying`, several times faster than its numpy form for a 6-state model.
    """
    Ts = float(controller.sample_time_s)
    K = round(duration_s / Ts)
    if K < 1:
        raise ValueError(f"duration_s: expected at least one sample of {Ts} s, got {duration_s}")
    if substeps < 1:
        raise ValueError(f"substeps: expected >= 1, got {substeps}")
    dist = disturbance if disturbance is not None else no_disturbance()
    meas_model = measurement if measurement is not None else MeasurementModel()
    ref_fn: Callable[[float], FloatArray] | None = None
    ref_const = np.zeros(3)
    if callable(reference_rad):
        ref_fn = reference_rad
    else:
        ref_const = np.asarray(reference_rad, dtype=float).reshape(3)
    u_lim = None if input_limit_Nm is None else np.asarray(input_limit_Nm, dtype=float).reshape(3)
    x = np.zeros(6) if x0 is None else np.asarray(x0, dtype=float).reshape(6).copy()

    t: FloatArray = np.arange(K + 1, dtype=float) * Ts
    xs = np.empty((K + 1, 6))
    refs = np.empty((K + 1, 3))
    us = np.empty((K, 3))
    d_hats = np.full((K, 3), np.nan)
    ok = np.empty(K, dtype=bool)
    status: list[str] = []
    step_time = np.empty(K)
    solve_time = np.empty(K)
    h = Ts / substeps
    diverged_at: float | None = None
    # The disturbance (as rad/s²) at every RK4 stage instant of the run: t_k + i h / 2.
    stage_t = (np.arange(K * substeps * 2 + 1, dtype=float) * (0.5 * h)).reshape(-1)
    stage_t = np.minimum(stage_t, K * Ts)
    accel_table = disturbance_to_acceleration(
        sample_disturbance(dist, stage_t), dist.units, model.J
    )
    ds = accel_table[0 : 2 * K * substeps : 2 * substeps].copy()
    rows = accel_table.tolist()
    noise = _measurement_noise(meas_model, K)
    delayed = meas_model.delay_s > 0.0
    # States at every integration step (for the delayed measurement): (K * substeps + 1, 6).
    fine = np.empty((K * substeps + 1, 6)) if delayed else None
    if fine is not None:
        fine[0] = x
    J = model.J.tolist()
    a = model._a

    controller.reset(x.copy())
    xs[0] = x
    for k in range(K):
        tk = float(t[k])
        ref = np.asarray(ref_fn(tk), dtype=float) if ref_fn is not None else ref_const
        refs[k] = ref
        seen = x
        if fine is not None:
            seen = _delayed_state(fine, k * substeps, tk - meas_model.delay_s, h, xs[0])
        if noise is not None:
            seen = seen + noise[k]
        meas = Measurement(angles_rad=seen[:3].copy(), rates_rad_s=seen[3:].copy())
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
        x_next = _integrate_sample(
            x.tolist(), u.tolist(), J, a, rows, 2 * k * substeps, h, substeps, fine, k * substeps
        )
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
        refs[K] = np.asarray(ref_fn(float(t[K])), dtype=float) if ref_fn is not None else ref_const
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


def _measurement_noise(meas: MeasurementModel, K: int) -> FloatArray | None:
    """(K, 6) noise for every sample, drawn at once from the run's seed (None: no noise)."""
    if not any(meas.noise_std):
        return None
    rng = np.random.default_rng(meas.seed)
    out: FloatArray = rng.standard_normal((K, 6)) * np.asarray(meas.noise_std, dtype=float)
    return out


def _delayed_state(
    fine: FloatArray, last: int, t_seen: float, h: float, x0: FloatArray
) -> FloatArray:
    """The state at ``t_seen`` from the integration-step history ``fine[: last + 1]``."""
    if t_seen <= 0.0:
        return x0.copy()
    pos = min(t_seen / h, float(last))
    i = min(int(pos), last - 1) if last > 0 else 0
    if last == 0:
        return fine[0].copy()
    w = pos - i
    out: FloatArray = (1.0 - w) * fine[i] + w * fine[i + 1]
    return out


def _integrate_sample(
    x: list[float],
    u: list[float],
    J: list[float],
    a: tuple[float, float, float],
    accel_rows: list[list[float]],
    row0: int,
    h: float,
    substeps: int,
    fine: FloatArray | None,
    fine0: int,
) -> FloatArray | None:
    """``substeps`` RK4 steps of Eq. (3) on floats; ``accel_rows[row0 + 2 j + {0,1,2}]`` holds the
    disturbance (rad/s²) at ``t_j``, ``t_j + h/2`` and ``t_j + h``. None when the plant leaves the
    model's domain. Writes each step's state into ``fine[fine0 + j + 1]`` when given.
    """
    phi, th, psi, p, q, r = x
    a1, a2, a3 = a
    bx, by, bz = u[0] / J[0], u[1] / J[1], u[2] / J[2]
    sin, cos, tan = math.sin, math.cos, math.tan
    h2, h6 = 0.5 * h, h / 6.0
    try:
        for j in range(substeps):
            d0 = accel_rows[row0 + 2 * j]
            dm = accel_rows[row0 + 2 * j + 1]
            d1 = accel_rows[row0 + 2 * j + 2]
            # k1
            sf, cf, tt, ct = sin(phi), cos(phi), tan(th), cos(th)
            s = sf * q + cf * r
            k1 = (
                p + tt * s,
                cf * q - sf * r,
                s / ct,
                a1 * q * r + bx + d0[0],
                a2 * p * r + by + d0[1],
                a3 * p * q + bz + d0[2],
            )
            # k2
            f2, t2, p2 = phi + h2 * k1[0], th + h2 * k1[1], p + h2 * k1[3]
            q2, r2 = q + h2 * k1[4], r + h2 * k1[5]
            sf, cf, tt, ct = sin(f2), cos(f2), tan(t2), cos(t2)
            s = sf * q2 + cf * r2
            k2 = (
                p2 + tt * s,
                cf * q2 - sf * r2,
                s / ct,
                a1 * q2 * r2 + bx + dm[0],
                a2 * p2 * r2 + by + dm[1],
                a3 * p2 * q2 + bz + dm[2],
            )
            # k3
            f3, t3, p3 = phi + h2 * k2[0], th + h2 * k2[1], p + h2 * k2[3]
            q3, r3 = q + h2 * k2[4], r + h2 * k2[5]
            sf, cf, tt, ct = sin(f3), cos(f3), tan(t3), cos(t3)
            s = sf * q3 + cf * r3
            k3 = (
                p3 + tt * s,
                cf * q3 - sf * r3,
                s / ct,
                a1 * q3 * r3 + bx + dm[0],
                a2 * p3 * r3 + by + dm[1],
                a3 * p3 * q3 + bz + dm[2],
            )
            # k4
            f4, t4, p4 = phi + h * k3[0], th + h * k3[1], p + h * k3[3]
            q4, r4 = q + h * k3[4], r + h * k3[5]
            sf, cf, tt, ct = sin(f4), cos(f4), tan(t4), cos(t4)
            s = sf * q4 + cf * r4
            k4 = (
                p4 + tt * s,
                cf * q4 - sf * r4,
                s / ct,
                a1 * q4 * r4 + bx + d1[0],
                a2 * p4 * r4 + by + d1[1],
                a3 * p4 * q4 + bz + d1[2],
            )
            phi += h6 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
            th += h6 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
            psi += h6 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
            p += h6 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
            q += h6 * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4])
            r += h6 * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5])
            if fine is not None:
                fine[fine0 + j + 1] = (phi, th, psi, p, q, r)
    except (ValueError, OverflowError, ZeroDivisionError):
        return None
    out = np.array([phi, th, psi, p, q, r])
    if not np.isfinite(out).all() or abs(th) >= THETA_LIMIT_RAD:
        return None
    return out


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
    """Every controller of ``scenario`` in closed loop, in the scenario's order.

    The plant's inertia is the airframe's scaled by ``plant_inertia_scale``; the controllers are
    built on the airframe's own.
    """
    inertia = np.asarray(scenario.airframe.rigid_body.inertia_kg_m2, dtype=float)
    model = CoaxialAttitudeModel(inertia * np.asarray(scenario.plant_inertia_scale, dtype=float))
    disturbance = scenario.disturbance.build()
    m = scenario.measurement
    measurement = MeasurementModel(
        noise_std=(*m.noise_std_rad, *m.noise_std_rad_s), delay_s=m.delay_s, seed=m.seed
    )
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
            measurement=measurement,
            timer=timer,
        )
    return results
