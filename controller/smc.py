"""Sliding-mode baseline (Section 4.1, item 4): one sliding surface per axis, boundary layer.

Per axis ``i`` with ``e = y - y_r`` (rad) and ``e_dot`` the Euler-angle rate (rad/s, from the
measured angles and body rates through the kinematic rows of Eq. (3); the reference is a step,
so its derivative is zero)::

    s_i   = e_dot_i + lambda_i e_i
    u_i   = J_i (-lambda_i e_dot_i - g_i(x) - k_i sat(s_i / phi_i))
    u     = clip(u, -u_max, u_max)

``g_i(x)`` is the gyroscopic term of the rate row (``(Iy - Iz)/Ix q r`` for roll, and so on), so
the first two terms are the equivalent control of the nominal per-axis model ``e_ddot ≈ w_dot``;
the switching term ``k sat(s / phi)`` with gain ``k`` (rad/s², larger than the disturbance it
must reject) and boundary layer ``phi`` (rad/s) replaces ``sign(s)`` to limit chattering. No
disturbance observer: inside the layer a constant disturbance ``d`` leaves ``s = phi d / k``, a
steady error ``phi d / (k lambda)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from controller.model import CoaxialAttitudeModel
from controller.params import ControllerConfig, RigidBody, SmcConfig
from controller.types import ControlOutput, Measurement

FloatArray = NDArray[np.float64]


class SlidingModeController:
    """Per-axis sliding-mode attitude controller; implements ``AttitudeController``."""

    def __init__(
        self,
        model: CoaxialAttitudeModel,
        cfg: SmcConfig,
        *,
        sample_time_s: float,
        input_limit_Nm: FloatArray,
        name: str = "smc",
    ) -> None:
        self.name = name
        self.sample_time_s = float(sample_time_s)
        self.model = model
        self.lam: FloatArray = np.asarray(cfg.lambda_per_s, dtype=float)
        self.k: FloatArray = np.asarray(cfg.gain_rad_s2, dtype=float)
        self.phi: FloatArray = np.asarray(cfg.boundary_layer_rad_s, dtype=float)
        self.u_max: FloatArray = np.asarray(input_limit_Nm, dtype=float)

    @classmethod
    def from_config(
        cls, rigid_body: RigidBody, cfg: ControllerConfig, *, name: str = "smc"
    ) -> SlidingModeController:
        """The SMC of ``cfg.smc`` with the MPC's input bounds and ``cfg.sample_time_s``."""
        return cls(
            CoaxialAttitudeModel.from_rigid_body(rigid_body),
            cfg.smc,
            sample_time_s=cfg.sample_time_s,
            input_limit_Nm=np.asarray(cfg.mpc.input_limit_Nm, dtype=float),
            name=name,
        )

    def reset(self, x0: FloatArray) -> None:
        """Stateless between samples: nothing to reset."""

    def sliding_surface(self, x: FloatArray, reference_rad: FloatArray) -> FloatArray:
        """``s = e_dot + lambda e`` (rad/s) at the state ``x``."""
        return self._surface(x, reference_rad)[1]

    def _surface(self, x: FloatArray, reference_rad: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(f(x, 0), s)``: the unforced dynamics (step needs their rates too) and ``s``."""
        f0 = self.model.f(x, np.zeros(3))
        s: FloatArray = f0[:3] + self.lam * (x[:3] - reference_rad)
        return f0, s

    def step(self, measurement: Measurement, reference_rad: FloatArray) -> ControlOutput:
        """One sample of the control law in the module docstring."""
        x = np.concatenate([measurement.angles_rad, measurement.rates_rad_s]).astype(float)
        ref = np.asarray(reference_rad, dtype=float)
        if not (np.isfinite(x).all() and np.isfinite(ref).all()):
            return ControlOutput(
                u_Nm=np.zeros(3),
                ok=False,
                status="invalid input: measurement or reference not finite",
            )
        f0, s = self._surface(x, ref)
        e_dot, gyro = f0[:3], f0[3:]
        accel = -self.lam * e_dot - gyro - self.k * np.clip(s / self.phi, -1.0, 1.0)
        u = np.clip(self.model.J * accel, -self.u_max, self.u_max)
        return ControlOutput(u_Nm=u, ok=True, status="solved", x_hat=x)
