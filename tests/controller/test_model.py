"""The model of Eq. (3): analytic Jacobians and the exact ZOH discretization."""

from __future__ import annotations

import numpy as np
import pytest

from controller.model import B_DIST, CoaxialAttitudeModel, discretize, disturbance_to_acceleration

J = (0.0768, 0.0775, 0.0361)
RNG = np.random.default_rng(7)
POINTS = [np.zeros(6)] + [
    np.concatenate([RNG.uniform(-0.6, 0.6, 3), RNG.uniform(-2.0, 2.0, 3)]) for _ in range(5)
]


@pytest.mark.parametrize("x", POINTS)
def test_jacobian_matches_central_differences(x: np.ndarray) -> None:
    model = CoaxialAttitudeModel(J)
    u = np.array([0.3, -0.7, 0.2])
    eps = 1e-6
    fd = np.column_stack(
        [(model.f(x + eps * e, u) - model.f(x - eps * e, u)) / (2 * eps) for e in np.eye(6)]
    )
    np.testing.assert_allclose(model.jacobian_x(x), fd, atol=1e-7)
    fd_u = np.column_stack(
        [(model.f(x, u + eps * e) - model.f(x, u - eps * e)) / (2 * eps) for e in np.eye(3)]
    )
    np.testing.assert_allclose(model.B, fd_u, atol=1e-7)


@pytest.mark.parametrize("x", POINTS)
def test_affine_term_reproduces_f_at_the_linearization_point(x: np.ndarray) -> None:
    model = CoaxialAttitudeModel(J)
    u = np.array([1.0, 2.0, -0.5])
    lin = model.linearize(x)
    np.testing.assert_allclose(lin.A @ x + lin.B @ u + lin.E, model.f(x, u), atol=1e-12)


def test_zoh_matches_fine_rk4_of_the_affine_model() -> None:
    model = CoaxialAttitudeModel(J)
    x0 = np.array([0.2, -0.1, 0.3, 1.0, -0.8, 0.5])
    u = np.array([0.4, -0.3, 0.1])
    d = np.array([4.0 * np.sin(0.3), 4.0, 4.0])
    lin = model.linearize(x0)
    Ts = 0.05
    dm = discretize(lin, Ts)

    def affine(x: np.ndarray) -> np.ndarray:
        return lin.A @ x + lin.B @ u + B_DIST @ d + lin.E

    x = x0.copy()
    n = 2000
    h = Ts / n
    for _ in range(n):
        k1 = affine(x)
        k2 = affine(x + 0.5 * h * k1)
        k3 = affine(x + 0.5 * h * k2)
        k4 = affine(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(dm.Ad @ x0 + dm.Bd @ u + dm.Gd @ d + dm.c, x, atol=1e-10)


def test_rk4_substeps_converge_on_the_nonlinear_model() -> None:
    model = CoaxialAttitudeModel(J)
    x0 = np.array([0.2, -0.1, 0.3, 2.0, -1.5, 1.0])
    u = np.array([0.4, -0.3, 0.1])
    coarse = model.rk4_step(x0, u, None, 0.05, substeps=5)
    fine = model.rk4_step(x0, u, None, 0.05, substeps=500)
    assert np.max(np.abs(coarse - fine)) < 1e-6
    assert np.max(np.abs(coarse - x0)) > 1e-2  # it actually moved


def test_disturbance_units() -> None:
    Jv = np.array(J)
    d = np.array([4.0, 4.0, 4.0])
    np.testing.assert_allclose(disturbance_to_acceleration(d, "rad_s2", Jv), d)
    np.testing.assert_allclose(disturbance_to_acceleration(d, "N_m", Jv), d / Jv)
    with pytest.raises(ValueError, match="disturbance units"):
        disturbance_to_acceleration(d, "deg", Jv)  # type: ignore[arg-type]


def test_bad_inertia_is_refused() -> None:
    with pytest.raises(ValueError, match="inertia_kg_m2"):
        CoaxialAttitudeModel((0.1, -0.1, 0.1))
