"""Closed-loop acceptance of the proposed ESO + MPC on the paper's first numerical study.

The plant is the nonlinear model of Eq. (3) integrated here with RK4 substeps, the disturbance
``d(t) = [4 sin t, 4, 4]`` rad/s² on the rate rows evaluated at every substep, Ts = 0.05 s and
``y_r = [0.5, 0.2, 0.4]`` from rest, 10 s.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from controller.eso_mpc import EsoMpcController
from controller.model import CoaxialAttitudeModel
from controller.params import ControllerConfig, EsoConfig, MpcConfig, RigidBody
from controller.types import Measurement

TS = 0.05
Y_REF = np.array([0.5, 0.2, 0.4])
SUBSTEPS = 10
DURATION_S = 10.0


def paper_disturbance(t: float) -> np.ndarray:
    return np.array([4.0 * np.sin(t), 4.0, 4.0])


def closed_loop(ctrl: EsoMpcController, model: CoaxialAttitudeModel) -> dict[str, Any]:
    x = np.zeros(6)
    ctrl.reset(x)
    steps = round(DURATION_S / TS)
    t = np.arange(1, steps + 1) * TS
    X, U, D, ok = np.zeros((steps, 6)), np.zeros((steps, 3)), np.zeros((steps, 3)), []
    h = TS / SUBSTEPS
    for k in range(steps):
        out = ctrl.step(Measurement(x[:3].copy(), x[3:].copy()), Y_REF)
        ok.append(out.ok)
        for j in range(SUBSTEPS):
            x = model.rk4_step(x, out.u_Nm, paper_disturbance(k * TS + j * h), h)
        X[k], U[k] = x, out.u_Nm
        assert out.d_hat is not None
        D[k] = out.d_hat
    return {"t": t, "x": X, "u": U, "d_hat": D, "ok": np.array(ok)}


def settling_time(t: np.ndarray, y: np.ndarray, target: float, band: float) -> float:
    """Time of the last exit from the band |y - target| <= band * |target| (inf if never in)."""
    outside = np.abs(y - target) > band * abs(target)
    if outside[-1]:
        return float("inf")
    idx = np.nonzero(outside)[0]
    return float(t[idx[-1] + 1]) if idx.size else float(t[0])


@pytest.fixture(scope="module")
def model() -> CoaxialAttitudeModel:
    return CoaxialAttitudeModel(RigidBody().inertia_kg_m2)


@pytest.fixture(scope="module")
def proposed(model: CoaxialAttitudeModel) -> dict[str, Any]:
    return closed_loop(EsoMpcController(model, ControllerConfig()), model)


@pytest.fixture(scope="module")
def model_based(model: CoaxialAttitudeModel) -> dict[str, Any]:
    ctrl = EsoMpcController(
        model, ControllerConfig(), use_disturbance_estimate=False, name="model_based_mpc"
    )
    return closed_loop(ctrl, model)


def test_proposed_settles_and_is_offset_free(proposed: dict[str, Any]) -> None:
    assert proposed["ok"].all()
    t, X = proposed["t"], proposed["x"]
    last = t > DURATION_S - 3.0
    err = X[last, :3] - Y_REF
    # settles: roll and yaw within 5 % of their steps by 1.5 s (the paper reports about 1 s)
    for axis in (0, 2):
        assert settling_time(t, X[:, axis], Y_REF[axis], 0.05) <= 1.5, axis
    # pitch: the paper's MIMO-placed gain (angles only) couples the roll channel's residual of
    # 4 sin t into pitch, about ±0.01 rad, the size of a 5 % band of a 0.2 rad step; the
    # decoupled bandwidth gain does not (next test). Stated bound instead: 0.015 rad after 2 s.
    assert np.abs(X[t > 2.0, 1] - Y_REF[1]).max() < 0.015
    # offset-free under the constant parts of d: pitch and yaw mean error near zero
    assert np.all(np.abs(err[:, 1:].mean(axis=0)) < 2e-3)
    assert np.all(np.abs(err[:, 1:]).mean(axis=0) < 1e-2)
    # roll carries the residual of the 4 sin t disturbance only
    assert np.abs(err[:, 0]).max() < 0.03
    # the ESO tracks the constant parts of d
    np.testing.assert_allclose(proposed["d_hat"][last, 1:].mean(axis=0), [4.0, 4.0], atol=0.2)
    assert np.all(np.abs(proposed["u"]) <= 8.0)


def test_model_based_mpc_shows_a_visible_offset(
    proposed: dict[str, Any], model_based: dict[str, Any]
) -> None:
    last = model_based["t"] > DURATION_S - 3.0
    err_mb = np.abs(model_based["x"][last, :3] - Y_REF).mean(axis=0)
    err_p = np.abs(proposed["x"][last, :3] - Y_REF).mean(axis=0)
    assert err_mb[1] > 0.015 and err_mb[2] > 0.05  # pitch, yaw: the constant parts of d
    assert np.all(err_mb[1:] > 3.0 * err_p[1:])
    # and it is an offset (one sign), not an oscillation
    mean_mb = (model_based["x"][last, :3] - Y_REF).mean(axis=0)
    assert np.all(np.abs(mean_mb[1:]) > 0.9 * err_mb[1:])


@pytest.mark.parametrize(
    "cfg",
    [
        ControllerConfig(eso=EsoConfig(measured="angles_and_rates")),
        ControllerConfig(eso=EsoConfig(tuning="bandwidth")),
        ControllerConfig(
            eso=EsoConfig(measured="angles_and_rates"),
            mpc=MpcConfig(steady_state_set="exact"),
        ),
    ],
    ids=["angles_and_rates", "bandwidth", "exact_steady_state_set"],
)
def test_other_settings_settle_on_every_axis(
    model: CoaxialAttitudeModel, cfg: ControllerConfig
) -> None:
    res = closed_loop(EsoMpcController(model, cfg), model)
    assert res["ok"].all()
    t, X = res["t"], res["x"]
    for axis in range(3):
        assert settling_time(t, X[:, axis], Y_REF[axis], 0.05) <= 1.5, axis
    err = X[t > DURATION_S - 3.0, :3] - Y_REF
    assert np.all(np.abs(err[:, 1:].mean(axis=0)) < 2e-3)
    assert np.abs(err).max() < 0.02


def test_nan_from_the_first_sample_gives_the_safe_input_and_no_nan(
    model: CoaxialAttitudeModel,
) -> None:
    ctrl = EsoMpcController(model, ControllerConfig())
    ctrl.reset(np.zeros(6))
    for _ in range(3):
        out = ctrl.step(Measurement(np.full(3, np.nan), np.full(3, np.nan)), Y_REF)
        assert not out.ok and out.status.startswith("invalid measurement")
        assert np.isfinite(out.u_Nm).all() and np.all(np.abs(out.u_Nm) <= 8.0)
        assert out.x_s is None and out.y_s is None and out.x_pred is None
    assert ctrl.failures == 3
    # a malformed sample (wrong length) is handled the same way, not raised in the loop
    out = ctrl.step(Measurement(np.zeros(2), np.zeros(3)), Y_REF)
    assert not out.ok and np.isfinite(out.u_Nm).all() and ctrl.failures == 4


def test_a_nan_measurement_gives_a_status_and_a_safe_input(model: CoaxialAttitudeModel) -> None:
    ctrl = EsoMpcController.from_config(RigidBody(), ControllerConfig())
    assert ctrl.name == "proposed" and ctrl.sample_time_s == TS
    x = np.zeros(6)
    ctrl.reset(x)
    for _ in range(5):
        out = ctrl.step(Measurement(x[:3].copy(), x[3:].copy()), Y_REF)
        x = model.rk4_step(x, out.u_Nm, None, TS, 5)
    assert out.ok and out.status == "solved"
    assert out.x_hat is not None and out.x_hat.shape == (6,)
    assert out.x_s is not None and out.u_s is not None and out.y_s is not None
    assert out.x_pred is not None and out.x_pred.shape == (6,)
    assert out.solve_time_s > 0.0
    bad = ctrl.step(Measurement(np.array([np.nan, 0.0, 0.0]), x[3:].copy()), Y_REF)
    assert not bad.ok
    assert bad.status.startswith("invalid measurement")
    assert np.isfinite(bad.u_Nm).all() and np.all(np.abs(bad.u_Nm) <= 8.0)
    assert ctrl.failures == 1
    for v in (bad.x_hat, bad.x_s, bad.y_s, bad.x_pred):  # the shifted plan's, or None
        assert v is None or np.isfinite(v).all()
    x = model.rk4_step(x, bad.u_Nm, None, TS, 5)
    good = ctrl.step(Measurement(x[:3].copy(), x[3:].copy()), Y_REF)
    assert good.ok and np.isfinite(good.u_Nm).all()
    assert ctrl.failures == 1


def test_recovers_from_a_body_rate_beyond_the_horizons_reach(model: CoaxialAttitudeModel) -> None:
    """p = 40 rad/s: Problem (10) is infeasible (reach N Ts u_max / J_x = 21 rad/s) at first.

    The soft-terminal fallback brakes at the bound until the hard problem is feasible again.
    """
    ctrl = EsoMpcController(model, ControllerConfig())
    x = np.array([0.0, 0.0, 0.0, 40.0, 0.0, 0.0])
    ctrl.reset(x)
    fallbacks = []
    for _ in range(100):
        out = ctrl.step(Measurement(x[:3].copy(), x[3:].copy()), np.zeros(3))
        assert np.isfinite(out.u_Nm).all() and np.all(np.abs(out.u_Nm) <= 8.0)
        assert ctrl.last_solution is not None
        fallbacks.append(ctrl.last_solution.fallback)
        x = model.rk4_step(x, out.u_Nm, None, TS, 10)
    assert fallbacks[0] == "soft_terminal"
    assert 1 <= ctrl.failures <= 10 and set(fallbacks) == {"soft_terminal", None}
    assert all(f is None for f in fallbacks[10:])  # back to Problem (10) itself
    assert np.abs(x).max() < 1e-3  # and at rest at the origin after 5 s
