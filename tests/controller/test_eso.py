"""The discrete ESO: placed poles, both measurement sets, bandwidth tuning, disturbance recovery."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from controller.eso import (
    ExtendedStateObserver,
    continuous_poles,
    error_matrix,
    extended_model,
    output_matrix,
)
from controller.model import CoaxialAttitudeModel, discretize
from controller.params import ControllerConfig, EsoConfig

J = (0.0768, 0.0775, 0.0361)
TS = 0.05
MEASURED = ["angles", "angles_and_rates"]


@pytest.fixture(scope="module")
def model() -> CoaxialAttitudeModel:
    return CoaxialAttitudeModel(J)


@pytest.mark.parametrize("measured", MEASURED)
def test_error_poles_are_the_configured_poles_mapped_by_exp(
    model: CoaxialAttitudeModel, measured: str
) -> None:
    cfg = EsoConfig(measured=measured)  # type: ignore[arg-type]
    L = ExtendedStateObserver.place_gain(model, TS, cfg)
    assert L.shape == (9, 3 if measured == "angles" else 6)
    Phi = extended_model(model, TS)
    got = np.sort_complex(np.linalg.eigvals(error_matrix(L, Phi, measured)))  # type: ignore[arg-type]
    want = np.sort_complex(np.exp(continuous_poles(cfg) * TS))
    np.testing.assert_allclose(got, want, atol=1e-8)
    # It is the current-estimator gain: the predictor form Phi - L C with L_c would not place them.
    C = output_matrix(measured)  # type: ignore[arg-type]
    wrong = np.sort_complex(np.linalg.eigvals(Phi - L @ C))
    assert np.max(np.abs(wrong - want)) > 1e-2
    # ... while the predictor gain L_p = Phi L_c does.
    pred = np.sort_complex(np.linalg.eigvals(Phi - (Phi @ L) @ C))
    np.testing.assert_allclose(pred, want, atol=1e-8)


@pytest.mark.parametrize("measured", MEASURED)
def test_bandwidth_tuning_places_a_triple_pole_per_axis(
    model: CoaxialAttitudeModel, measured: str
) -> None:
    omega = (10.0, 20.0, 30.0)
    cfg = EsoConfig(tuning="bandwidth", bandwidth_rad_s=omega, measured=measured)  # type: ignore[arg-type]
    L = ExtendedStateObserver.place_gain(model, TS, cfg)
    Phi = extended_model(model, TS)
    M = error_matrix(L, Phi, measured)  # type: ignore[arg-type]
    for axis, w in enumerate(omega):
        idx = [axis, 3 + axis, 6 + axis]
        block = M[np.ix_(idx, idx)]
        # characteristic polynomial of the axis block equals (z - exp(-w Ts))^3
        np.testing.assert_allclose(
            np.poly(block), np.poly(np.repeat(np.exp(-w * TS), 3)), atol=1e-9
        )
        # and the axes do not couple: no gain from one axis' measurements to another's states
        others = [i for i in range(9) if i not in idx]
        cols = [axis] if measured == "angles" else [axis, 3 + axis]
        assert np.all(L[np.ix_(others, cols)] == 0.0)
    eig = np.linalg.eigvals(M)
    for w in omega:  # a triple root is sensitive: eps^(1/3) sized errors are expected
        assert np.sum(np.abs(eig - np.exp(-w * TS)) < 1e-3) == 3


@pytest.mark.parametrize("measured", MEASURED)
@pytest.mark.parametrize("tuning", ["poles", "bandwidth"])
def test_recovers_a_constant_disturbance_on_the_nonlinear_plant(
    model: CoaxialAttitudeModel, measured: str, tuning: str
) -> None:
    """Closed loop under an independent PD law on the true state, plant by RK4 substeps.

    The ESO predicts with the model linearized at its previous estimate (affine term included),
    as the controller does. Stated tolerance: |d_hat - d| < 0.01 rad/s² from t = 2 s on.
    """
    cfg = EsoConfig(measured=measured, tuning=tuning)  # type: ignore[arg-type]
    eso = ExtendedStateObserver(
        model,
        TS,
        ExtendedStateObserver.place_gain(model, TS, cfg),
        measured,  # type: ignore[arg-type]
    )
    d = np.array([1.5, -2.0, 3.0])
    x = np.array([0.1, -0.1, 0.2, 0.0, 0.0, 0.0])
    eso.reset(np.zeros(6))
    u = np.zeros(3)
    dm = None
    err = []
    x_err = []
    for k in range(80):
        y = x[:3] if measured == "angles" else x.copy()
        est = eso.update(y, u, dm)
        assert est.corrected
        err.append(np.max(np.abs(est.d_hat - d)))
        x_err.append(np.max(np.abs(est.x_hat - x)))
        dm = discretize(model.linearize(est.x_hat), TS)
        ref = 0.3 * np.sin(2.0 * k * TS + np.arange(3))  # keeps the rates moving
        u = model.J * (-25.0 * (x[:3] - ref) - 10.0 * x[3:])
        x = model.rk4_step(x, u, d, TS, substeps=10)
    assert err[0] > 1.0  # starts from zero: it has something to recover
    assert max(err[40:]) < 1e-2
    assert max(x_err[40:]) < 1e-3


def test_non_finite_measurement_only_predicts(model: CoaxialAttitudeModel) -> None:
    eso = ExtendedStateObserver.from_config(model, ControllerConfig())
    x0 = np.array([0.1, 0.0, 0.0, 0.5, 0.0, 0.0])
    eso.reset(x0, np.array([0.0, 1.0, 0.0]))
    u = np.array([0.1, 0.0, 0.0])
    first = eso.update(x0[:3], u)  # x0 is the state at this sample: corrected, not predicted
    np.testing.assert_allclose(first.x_hat, x0, atol=1e-12)
    expect = eso.predict(u)
    est = eso.update(np.array([np.nan, 0.0, 0.0]), u)
    assert not est.corrected
    np.testing.assert_allclose(est.x_hat, expect)
    np.testing.assert_allclose(est.d_hat, [0.0, 1.0, 0.0])
    assert eso.update(np.zeros(3), u).corrected  # a good sample corrects again


def test_a_diverged_or_non_finite_prediction_restarts_from_the_measurement(
    model: CoaxialAttitudeModel,
) -> None:
    eso = ExtendedStateObserver.from_config(model, ControllerConfig())
    eso.reset(np.zeros(6))
    eso.update(np.zeros(3), np.zeros(3))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning either
        est = eso.update(np.array([0.1, 0.2, 0.3]), np.array([np.inf, 0.0, 0.0]))
    assert est.reinitialized and est.corrected
    np.testing.assert_array_equal(est.x_hat, [0.1, 0.2, 0.3, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(est.d_hat, np.zeros(3))
    eso.x_hat = np.array([0.0, 0.0, 0.0, 5e3, 0.0, 0.0])  # a run-away estimate
    est = eso.update(np.zeros(3), np.zeros(3))
    assert est.reinitialized and np.abs(est.x_hat).max() == 0.0
    # and with nothing to restart from, the estimate is kept
    eso.x_hat = np.full(6, 2e4)
    est = eso.update(np.full(3, np.nan), np.zeros(3))
    assert not est.corrected and not est.reinitialized


def test_reset_state_with_body_rates_is_the_first_samples_estimate(
    model: CoaxialAttitudeModel,
) -> None:
    """After reset(x0) the first measurement belongs to x0 itself: no spurious innovation."""
    eso = ExtendedStateObserver.from_config(model, ControllerConfig())
    x0 = np.array([0.0, 0.0, 0.0, 10.0, -5.0, 3.0])
    eso.reset(x0)
    est = eso.update(x0[:3], np.zeros(3))
    np.testing.assert_allclose(est.x_hat, x0, atol=1e-12)
    np.testing.assert_allclose(est.d_hat, np.zeros(3), atol=1e-12)


def test_bad_gain_and_state_are_refused(model: CoaxialAttitudeModel) -> None:
    with pytest.raises(ValueError, match=r"gain: expected shape \(9, 6\)"):
        ExtendedStateObserver(model, TS, np.zeros((9, 3)), "angles_and_rates")
    with pytest.raises(ValueError, match="gain: not finite"):
        ExtendedStateObserver(model, TS, np.full((9, 3), np.nan))
    eso = ExtendedStateObserver(model, TS, np.zeros((9, 3)))
    with pytest.raises(ValueError, match="x0"):
        eso.reset(np.full(6, np.nan))
    with pytest.raises(ValueError, match="y: expected shape"):
        eso.update(np.zeros(6), np.zeros(3))


def _disturbance_leak(L: np.ndarray, Phi: np.ndarray, omega: float = 1.0) -> np.ndarray:
    """(3, 3) |d_hat_j error| per unit sine on d_i at ``omega`` (linear error dynamics, hover).

    The error obeys ``e_k = M e_{k-1} + (I - L C) w_k`` with ``w = [0; 0; d_k - d_{k-1}]``.
    """
    C = output_matrix("angles")
    M = (np.eye(9) - L @ C) @ Phi
    z = np.exp(1j * omega * TS)
    B = np.zeros((9, 3))
    B[6:] = np.eye(3)
    E = np.linalg.solve(z * np.eye(9) - M, (np.eye(9) - L @ C) @ B) * (z - 1.0)
    return np.abs(E[6:])


def test_axis_assigned_gain_keeps_the_roll_disturbance_out_of_pitch_and_yaw(
    model: CoaxialAttitudeModel,
) -> None:
    """The default placement confines roll's observer modes to roll: a disturbance on roll
    leaves pitch's and yaw's estimates alone (at hover), where YT's gain leaks it into both."""
    Phi = extended_model(model, TS)
    axis = ExtendedStateObserver.place_gain(model, TS, EsoConfig())
    yt = ExtendedStateObserver.place_gain(model, TS, EsoConfig(placement="yt"))
    assert not np.allclose(axis, yt)
    leak_axis, leak_yt = _disturbance_leak(axis, Phi), _disturbance_leak(yt, Phi)
    assert leak_axis[1:, 0].max() < 1e-9  # roll -> pitch, yaw
    assert leak_yt[1:, 0].max() > 1e-2
    # Both place the same poles (the default's are checked by the test above too).
    for L in (axis, yt):
        got = np.sort_complex(np.linalg.eigvals(error_matrix(L, Phi, "angles")))
        want = np.sort_complex(np.exp(continuous_poles(EsoConfig()) * TS))
        np.testing.assert_allclose(got, want, atol=1e-8)


@pytest.mark.parametrize(
    ("pole_axes", "match"),
    [
        (("roll",) * 9, "not independent"),
        (("roll", "roll", "pitch", "pitch", "pitch", "yaw", "yaw", "yaw", "roll"), "same axes"),
    ],
)
def test_impossible_pole_assignments_are_refused(
    model: CoaxialAttitudeModel, pole_axes: tuple[str, ...], match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        ExtendedStateObserver.place_gain(model, TS, EsoConfig(pole_axes=pole_axes))


def test_pole_axes_are_validated() -> None:
    from controller.params import InvalidParameter

    with pytest.raises(InvalidParameter, match="pole_axes"):
        EsoConfig(pole_axes=("roll",) * 8)
    with pytest.raises(InvalidParameter, match="pole_axes"):
        EsoConfig(pole_axes=("roll",) * 8 + ("heave",))
