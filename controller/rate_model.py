"""The rate-commanded attitude model: an autopilot's rate loop seen from outside.

Autopilots such as ArduPilot and PX4 take body-rate setpoints, not torques, and close their
own rate loop. Seen from the ground station the vehicle is then::

    angles_dot = W(phi, theta) omega                  (Euler kinematics, as in Eq. 3)
    omega_dot  = (u(t - delay) - omega) / tau + d     (per axis)

with ``u`` the commanded body rate (rad/s), ``tau`` the rate loop's first-order lag and
``delay`` its pure delay, both per axis (:class:`RateResponse`), and ``d`` the lumped
disturbance in rad/s² on the rate rows, where the ESO estimates it as in the torque model.

:class:`RateCommandedModel` has the interface of :class:`~controller.model.CoaxialAttitudeModel`
(``f``, ``jacobian_x``, ``linearize``, ``B``, ``J``), so the ESO and the steady-state MPC of
Problem (10) run on it unchanged. Its ``J`` is ``tau``: the input that holds a rate at zero
under ``d`` is ``-tau d``, as ``-J d`` is for torques, so the "exact" steady-state set and the
MPC's safe input keep their meaning. The delay is not in the model: the controller
(:mod:`controller.rate_eso_mpc`) predicts over it, and :class:`RateLoopPlant` simulates it.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from controller.model import CoaxialAttitudeModel, FloatArray

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class RateResponse:
    """How a vehicle's rate loop follows a commanded body rate, per axis (roll, pitch, yaw).

    The defaults are placeholders of the right order for ArduPilot's and PX4's multicopter
    rate loops (a 20 Hz-bandwidth lag, one 400 Hz loop plus the link), to be replaced by the
    values fitted from a rate step on the vehicle. ``rate_limit_rad_s`` bounds the commands.
    """

    time_constant_s: Vec3 = (0.05, 0.05, 0.08)
    delay_s: Vec3 = (0.02, 0.02, 0.02)
    rate_limit_rad_s: Vec3 = (3.0, 3.0, 1.5)

    def __post_init__(self) -> None:
        for name in ("time_constant_s", "delay_s", "rate_limit_rad_s"):
            v = getattr(self, name)
            if len(v) != 3 or not all(math.isfinite(float(x)) for x in v):
                raise ValueError(f"{name}: expected 3 finite numbers, got {v!r}")
        if min(self.time_constant_s) <= 0:
            raise ValueError(f"time_constant_s: expected positive lags, got {self.time_constant_s}")
        if min(self.delay_s) < 0:
            raise ValueError(f"delay_s: expected delays >= 0, got {self.delay_s}")
        if min(self.rate_limit_rad_s) <= 0:
            raise ValueError(
                f"rate_limit_rad_s: expected positive limits, got {self.rate_limit_rad_s}"
            )

    def delay_samples(self, Ts: float) -> tuple[int, int, int]:
        """Each axis' delay in whole control periods (rounded to the nearest)."""
        n = tuple(round(d / Ts) for d in self.delay_s)
        return n[0], n[1], n[2]


class RateCommandedModel(CoaxialAttitudeModel):
    """``x = [phi, theta, psi, p, q, r]``, ``u`` = commanded body rates (module docstring)."""

    def __init__(self, time_constant_s: Vec3 | FloatArray) -> None:
        tau = np.asarray(time_constant_s, dtype=float)
        # The parent checks tau as it checks an inertia: three positive finite numbers.
        super().__init__(tau)
        self.tau: FloatArray = tau
        self._inv_tau = 1.0 / tau
        self.B = np.vstack([np.zeros((3, 3)), np.diag(self._inv_tau)])

    def f(self, x: FloatArray, u: FloatArray, d: FloatArray | None = None) -> FloatArray:
        """``x_dot`` under the commanded rate ``u`` acting now (d in rad/s², default zero)."""
        phi, theta, _psi, p, q, r = np.asarray(x, dtype=float).tolist()
        sphi, cphi = math.sin(phi), math.cos(phi)
        ttheta, ctheta = math.tan(theta), math.cos(theta)
        s = sphi * q + cphi * r
        rates = np.array([p, q, r])
        xdot = np.concatenate(
            [
                [p + ttheta * s, cphi * q - sphi * r, s / ctheta],
                (np.asarray(u, dtype=float) - rates) * self._inv_tau,
            ]
        )
        if d is not None:
            xdot[3:] += d
        return xdot

    def jacobian_x(self, x: FloatArray) -> FloatArray:
        """``A = df/dx``: the kinematic rows of Eq. (3), ``-1/tau`` on the rate diagonal."""
        A = super().jacobian_x(x)
        A[3:, :] = 0.0  # no gyroscopic terms: the autopilot's rate loop absorbs them
        A[3:, 3:] = np.diag(-self._inv_tau)
        return A


class RateLoopPlant:
    """A simulated vehicle under rate commands: the model with each axis' delay, integrated
    with RK4 in ``substeps`` per control period (pure numerics, for tests and studies).

    The delay is a queue of the commands of past integration steps, so it is exact for delays
    that are multiples of ``Ts / substeps``.
    """

    def __init__(
        self,
        response: RateResponse,
        Ts: float,
        x0: FloatArray | None = None,
        substeps: int = 10,
    ) -> None:
        self.model = RateCommandedModel(response.time_constant_s)
        self.Ts, self.substeps = float(Ts), int(substeps)
        self.x: FloatArray = np.zeros(6) if x0 is None else np.asarray(x0, dtype=float).copy()
        h = self.Ts / self.substeps
        lags = [round(d / h) for d in response.delay_s]
        self._queues = [deque([0.0] * n) for n in lags]

    def step(self, u_cmd: FloatArray, d: FloatArray | None = None) -> FloatArray:
        """Hold the command ``u_cmd`` (rad/s) for one period; returns the new state."""
        h = self.Ts / self.substeps
        u = np.asarray(u_cmd, dtype=float)
        for _ in range(self.substeps):
            acting = np.empty(3)
            for i, queue in enumerate(self._queues):
                queue.append(float(u[i]))
                acting[i] = queue.popleft()
            self.x = self.model.rk4_step(self.x, acting, d, h)
        return self.x
