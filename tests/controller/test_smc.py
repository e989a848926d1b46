"""The sliding-mode baseline: tracks a step, clips to bounds, predictable boundary-layer error."""

from __future__ import annotations

import numpy as np

from controller import metrics
from controller.disturbance import ConstantDisturbance
from controller.model import CoaxialAttitudeModel
from controller.params import ControllerConfig, RigidBody, SmcConfig
from controller.sim import simulate
from controller.smc import SlidingModeController
from controller.types import Measurement

MODEL = CoaxialAttitudeModel(RigidBody().inertia_kg_m2)
REF = np.array([0.5, 0.2, 0.4])


def test_tracks_a_step_without_disturbance() -> None:
    smc = SlidingModeController.from_config(RigidBody(), ControllerConfig())
    r = simulate(MODEL, smc, reference_rad=REF, duration_s=6.0, input_limit_Nm=np.full(3, 8.0))
    for i in range(3):
        ts = metrics.settling_time(r.t, r.x[:, i], REF[i], 0.0, 0.02)
        assert ts is not None and ts < 4.0
    np.testing.assert_allclose(r.x[-1, :3], REF, atol=2e-3)
    assert r.failures == 0


def test_constant_disturbance_leaves_the_boundary_layer_error() -> None:
    """Inside the layer s = phi d / k, so e = phi d / (k lambda): 0.2 * 4 / (6 * 3)."""
    cfg = SmcConfig(
        lambda_per_s=(3.0,) * 3, gain_rad_s2=(6.0,) * 3, boundary_layer_rad_s=(0.2,) * 3
    )
    smc = SlidingModeController(MODEL, cfg, sample_time_s=0.01, input_limit_Nm=np.full(3, 8.0))
    d = ConstantDisturbance(np.array([4.0, -2.0, 0.0]))
    r = simulate(MODEL, smc, reference_rad=np.zeros(3), duration_s=6.0, disturbance=d)
    np.testing.assert_allclose(r.error_rad[-1], [0.2 * 4 / 18, -0.2 * 2 / 18, 0.0], atol=2e-3)


def test_input_is_clipped_to_the_bounds_and_bad_input_is_refused() -> None:
    smc = SlidingModeController(
        MODEL,
        SmcConfig(gain_rad_s2=(500.0,) * 3),
        sample_time_s=0.05,
        input_limit_Nm=np.array([1.0, 2.0, 0.5]),
    )
    out = smc.step(Measurement(np.array([-1.0, 1.0, -1.0]), np.zeros(3)), np.zeros(3))
    np.testing.assert_allclose(np.abs(out.u_Nm), [1.0, 2.0, 0.5])
    assert out.ok
    bad = smc.step(Measurement(np.array([np.nan, 0.0, 0.0]), np.zeros(3)), np.zeros(3))
    assert not bad.ok and np.array_equal(bad.u_Nm, np.zeros(3))
    assert "not finite" in bad.status


def test_sliding_surface_uses_euler_angle_rates() -> None:
    smc = SlidingModeController.from_config(RigidBody(), ControllerConfig())
    x = np.array([0.3, 0.2, 0.0, 0.0, 1.0, 0.0])  # q = 1 rad/s at phi = 0.3
    s = smc.sliding_surface(x, np.zeros(3))
    e_dot = MODEL.f(x, np.zeros(3))[:3]
    np.testing.assert_allclose(s, e_dot + 3.0 * x[:3])
    assert e_dot[0] != 0.0  # the kinematic coupling, not just the body rate
