"""The simulated airframe: rigid-body attitude (Eq. 3), servos, PWM mapping and sensors.

The physics runs at a fixed step (1 kHz by default) with classic RK4 on the nonlinear model of
:class:`controller.model.CoaxialAttitudeModel`, hand-unrolled on Python floats: numpy's per-call
overhead would cost more than the arithmetic at this size (a test checks the two agree).

Signal chain, per axis: commanded torque -> clipped to the torque limit -> PWM
``neutral + us_per_Nm * torque`` clipped to ``[min_us, max_us]`` (what SERVO_OUTPUT_RAW reports)
-> the torque that PWM stands for -> servo: first-order lag ``time_constant_s`` with slew limit
``rate_limit_Nm_s`` -> applied torque, held over each physics step.
"""

from __future__ import annotations

import collections
import math
import random
from dataclasses import dataclass

from coaxgcs.sitl.disturbance import DisturbanceModel
from controller.params import Actuator, PwmMapping

Vec3 = tuple[float, float, float]
State6 = tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class OutputMapping:
    """Torque limits and PWM mapping of the vehicle's output stage (parameters AF_*, PWM_*)."""

    torque_limit_Nm: Vec3
    pwm: PwmMapping

    def pwm_us(self, torque_Nm: Vec3) -> Vec3:
        """PWM per axis for a commanded torque: clipped to the torque limit, then to the range."""
        out = []
        for i in range(3):
            lim = self.torque_limit_Nm[i]
            tq = min(lim, max(-lim, torque_Nm[i]))
            us = self.pwm.neutral_us[i] + self.pwm.us_per_Nm[i] * tq
            out.append(min(self.pwm.max_us, max(self.pwm.min_us, us)))
        return (out[0], out[1], out[2])

    def torque_of_pwm(self, pwm_us: Vec3) -> Vec3:
        """The torque a PWM value commands (inverse of the linear map)."""
        p = self.pwm
        return (
            (pwm_us[0] - p.neutral_us[0]) / p.us_per_Nm[0],
            (pwm_us[1] - p.neutral_us[1]) / p.us_per_Nm[1],
            (pwm_us[2] - p.neutral_us[2]) / p.us_per_Nm[2],
        )


class Plant:
    """Attitude state, servo state and the physics step.

    ``x = (phi, theta, psi, p, q, r)`` in rad and rad/s; ``servo_target_Nm`` is what the PWM
    asks for, ``applied_Nm`` what the servos deliver now.
    """

    def __init__(
        self,
        inertia_kg_m2: Vec3,
        actuator: Actuator,
        physics_rate_hz: int,
        disturbance: DisturbanceModel,
        history_steps: int = 0,
    ) -> None:
        self.dt_s = 1.0 / physics_rate_hz
        Ix, Iy, Iz = (float(v) for v in inertia_kg_m2)
        self.inertia_kg_m2 = (Ix, Iy, Iz)
        self._a = ((Iy - Iz) / Ix, (Iz - Ix) / Iy, (Ix - Iy) / Iz)
        self._inv_j = (1.0 / Ix, 1.0 / Iy, 1.0 / Iz)
        tc = actuator.time_constant_s
        self._lag = 1.0 if tc <= 0 else 1.0 - math.exp(-self.dt_s / tc)
        self._slew = tuple(r * self.dt_s for r in actuator.rate_limit_Nm_s)
        self.disturbance = disturbance
        self.x: State6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self.servo_target_Nm: Vec3 = (0.0, 0.0, 0.0)
        self.applied_Nm: Vec3 = (0.0, 0.0, 0.0)
        self.last_disturbance: Vec3 = (0.0, 0.0, 0.0)
        # States of the last ``history_steps`` steps, newest last, for a delayed sensor.
        self.history: collections.deque[State6] | None = None
        self.set_history(history_steps)

    def set_history(self, history_steps: int) -> None:
        """Delay the sensor by ``history_steps`` physics steps from now on."""
        if history_steps <= 0:
            self.history = None
        else:
            self.history = collections.deque(
                [self.x] * (history_steps + 1), maxlen=history_steps + 1
            )

    def hold_level(self) -> None:
        """Disarmed: level and at rest (yaw kept), servos at neutral."""
        self.x = (0.0, 0.0, self.x[2], 0.0, 0.0, 0.0)
        self.servo_target_Nm = (0.0, 0.0, 0.0)
        self.applied_Nm = (0.0, 0.0, 0.0)
        if self.history is not None:
            for _ in range(len(self.history)):
                self.history.append(self.x)

    def run(self, steps: int, t0_s: float) -> None:
        """Integrate ``steps`` physics steps starting at time ``t0_s``."""
        dt = self.dt_s
        h2 = 0.5 * dt
        h6 = dt / 6.0
        a1, a2, a3 = self._a
        jx, jy, jz = self._inv_j
        lag = self._lag
        sx, sy, sz = self._slew
        gx, gy, gz = self.servo_target_Nm
        tx, ty, tz = self.applied_Nm
        phi, theta, psi, p, q, r = self.x
        dist = self.disturbance
        dist_zero = dist.is_zero
        dx = dy = dz = 0.0
        hist = self.history
        sin, cos = math.sin, math.cos
        for k in range(steps):
            # servo: first-order lag with slew limit, output held over the step
            e = (gx - tx) * lag
            tx += sx if e > sx else (-sx if e < -sx else e)
            e = (gy - ty) * lag
            ty += sy if e > sy else (-sy if e < -sy else e)
            e = (gz - tz) * lag
            tz += sz if e > sz else (-sz if e < -sz else e)
            if not dist_zero:
                dx, dy, dz = dist.sample(t0_s + k * dt)
            ux = tx * jx + dx
            uy = ty * jy + dy
            uz = tz * jz + dz
            # RK4; psi does not enter the derivatives
            sp, cp, ct = sin(phi), cos(phi), cos(theta)
            tt = sin(theta) / ct
            s = sp * q + cp * r
            k1a, k1b, k1c = p + tt * s, cp * q - sp * r, s / ct
            k1p, k1q, k1r = a1 * q * r + ux, a2 * p * r + uy, a3 * p * q + uz
            f0, f1, f3, f4, f5 = (
                phi + h2 * k1a,
                theta + h2 * k1b,
                p + h2 * k1p,
                q + h2 * k1q,
                r + h2 * k1r,
            )
            sp, cp, ct = sin(f0), cos(f0), cos(f1)
            tt = sin(f1) / ct
            s = sp * f4 + cp * f5
            k2a, k2b, k2c = f3 + tt * s, cp * f4 - sp * f5, s / ct
            k2p, k2q, k2r = a1 * f4 * f5 + ux, a2 * f3 * f5 + uy, a3 * f3 * f4 + uz
            f0, f1, f3, f4, f5 = (
                phi + h2 * k2a,
                theta + h2 * k2b,
                p + h2 * k2p,
                q + h2 * k2q,
                r + h2 * k2r,
            )
            sp, cp, ct = sin(f0), cos(f0), cos(f1)
            tt = sin(f1) / ct
            s = sp * f4 + cp * f5
            k3a, k3b, k3c = f3 + tt * s, cp * f4 - sp * f5, s / ct
            k3p, k3q, k3r = a1 * f4 * f5 + ux, a2 * f3 * f5 + uy, a3 * f3 * f4 + uz
            f0, f1, f3, f4, f5 = (
                phi + dt * k3a,
                theta + dt * k3b,
                p + dt * k3p,
                q + dt * k3q,
                r + dt * k3r,
            )
            sp, cp, ct = sin(f0), cos(f0), cos(f1)
            tt = sin(f1) / ct
            s = sp * f4 + cp * f5
            k4a, k4b, k4c = f3 + tt * s, cp * f4 - sp * f5, s / ct
            k4p, k4q, k4r = a1 * f4 * f5 + ux, a2 * f3 * f5 + uy, a3 * f3 * f4 + uz
            phi += h6 * (k1a + 2.0 * (k2a + k3a) + k4a)
            theta += h6 * (k1b + 2.0 * (k2b + k3b) + k4b)
            psi += h6 * (k1c + 2.0 * (k2c + k3c) + k4c)
            p += h6 * (k1p + 2.0 * (k2p + k3p) + k4p)
            q += h6 * (k1q + 2.0 * (k2q + k3q) + k4q)
            r += h6 * (k1r + 2.0 * (k2r + k3r) + k4r)
            if hist is not None:
                hist.append((phi, theta, psi, p, q, r))
        self.x = (phi, theta, psi, p, q, r)
        self.applied_Nm = (tx, ty, tz)
        self.last_disturbance = (dx, dy, dz)


class Sensor:
    """Angles and body rates as the flight controller reads them: delayed, biased, noisy.

    The noise is drawn once per physics step (and plant state), so the controller and the
    telemetry see the same sample when they read at the same instant.
    """

    def __init__(
        self,
        angle_noise_rad: float,
        rate_noise_rad_s: float,
        angle_bias_rad: Vec3,
        rate_bias_rad_s: Vec3,
        seed: int,
    ) -> None:
        self.angle_noise_rad = angle_noise_rad
        self.rate_noise_rad_s = rate_noise_rad_s
        self.angle_bias_rad = angle_bias_rad
        self.rate_bias_rad_s = rate_bias_rad_s
        self._rng = random.Random(seed)
        self._tick = -1
        self._cached: State6 = (0.0,) * 6
        self._source: State6 | None = None

    def read(self, plant: Plant, tick: int) -> State6:
        """The measurement at physics step ``tick`` (delay given by the plant's history)."""
        x = plant.history[0] if plant.history is not None else plant.x
        if tick == self._tick and x is self._source:
            return self._cached
        g = self._rng.gauss
        na, nr = self.angle_noise_rad, self.rate_noise_rad_s
        ab, rb = self.angle_bias_rad, self.rate_bias_rad_s
        m = (
            x[0] + ab[0] + (g(0.0, na) if na > 0 else 0.0),
            x[1] + ab[1] + (g(0.0, na) if na > 0 else 0.0),
            x[2] + ab[2] + (g(0.0, na) if na > 0 else 0.0),
            x[3] + rb[0] + (g(0.0, nr) if nr > 0 else 0.0),
            x[4] + rb[1] + (g(0.0, nr) if nr > 0 else 0.0),
            x[5] + rb[2] + (g(0.0, nr) if nr > 0 else 0.0),
        )
        self._tick = tick
        self._source = x
        self._cached = m
        return m
