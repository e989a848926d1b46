"""The coaxial attitude model of Eq. (3), its Jacobian linearization (Eq. 4) and exact ZOH.

State ``x = [phi, theta, psi, p, q, r]`` (rad, rad/s), input ``u = [Ux, Uy, Uz]`` (N·m), output
``y = [phi, theta, psi]``. The lumped disturbance ``d`` is an angular acceleration (rad/s²) added
to the rate rows: ``x_dot = f(x, u) + Bdist d`` with ``Bdist = [0; I3]``
(docs/paper-notes.md). A torque disturbance in N·m enters as ``d = tau / J``
(:func:`disturbance_to_acceleration`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from controller.params import RigidBody

FloatArray = NDArray[np.float64]

N_STATE = 6
N_INPUT = 3
N_OUTPUT = 3

#: Output matrix C = [I3, 0].
C_OUT: FloatArray = np.hstack([np.eye(3), np.zeros((3, 3))])
#: Disturbance input matrix on the rate rows, for d in rad/s².
B_DIST: FloatArray = np.vstack([np.zeros((3, 3)), np.eye(3)])

DisturbanceUnits = Literal["rad_s2", "N_m"]
_ZERO_INPUT: FloatArray = np.zeros(N_INPUT)


def disturbance_to_acceleration(
    d: FloatArray, units: DisturbanceUnits, inertia_kg_m2: FloatArray
) -> FloatArray:
    """A disturbance given in ``units`` as the angular acceleration (rad/s²) it causes."""
    if units == "rad_s2":
        return np.asarray(d, dtype=float)
    if units == "N_m":
        return np.asarray(d, dtype=float) / inertia_kg_m2
    raise ValueError(f"disturbance units: expected 'rad_s2' or 'N_m', got {units!r}")


@dataclass(frozen=True)
class Linearization:
    """``x_dot ≈ A x + B u + E`` around a point (Eq. 4); ``E = f(x0, u0) - A x0 - B u0``."""

    A: FloatArray
    B: FloatArray
    E: FloatArray


@dataclass(frozen=True)
class DiscreteModel:
    """Exact zero-order-hold discretization of the affine model with a held disturbance.

    ``x+ = Ad x + Bd u + Gd d + c`` where ``Gd = Gamma Bdist`` and ``c = Gamma E``, with
    ``Gamma = int_0^Ts exp(A tau) dtau``.
    """

    Ad: FloatArray
    Bd: FloatArray
    Gd: FloatArray
    c: FloatArray
    Ts: float


class CoaxialAttitudeModel:
    """Rigid-body attitude dynamics of the coaxial drone (Eq. 3), with analytic derivatives."""

    def __init__(self, inertia_kg_m2: tuple[float, float, float] | FloatArray) -> None:
        J = np.asarray(inertia_kg_m2, dtype=float)
        if J.shape != (3,) or not np.all(np.isfinite(J)) or np.any(J <= 0):
            raise ValueError(f"inertia_kg_m2: expected 3 positive numbers, got {inertia_kg_m2!r}")
        self.J: FloatArray = J
        Ix, Iy, Iz = (float(v) for v in J)
        self._a = ((Iy - Iz) / Ix, (Iz - Ix) / Iy, (Ix - Iy) / Iz)
        self._J_list = (Ix, Iy, Iz)
        self.B: FloatArray = np.vstack([np.zeros((3, 3)), np.diag(1.0 / J)])

    @classmethod
    def from_rigid_body(cls, body: RigidBody) -> CoaxialAttitudeModel:
        """The model of an airframe's rigid body."""
        return cls(body.inertia_kg_m2)

    def f(self, x: FloatArray, u: FloatArray, d: FloatArray | None = None) -> FloatArray:
        """``x_dot = f(x, u) + Bdist d`` (d in rad/s², default zero)."""
        phi, theta, _psi, p, q, r = np.asarray(x, dtype=float).tolist()
        sphi, cphi = math.sin(phi), math.cos(phi)
        ttheta, ctheta = math.tan(theta), math.cos(theta)
        a1, a2, a3 = self._a
        Jx, Jy, Jz = self._J_list
        ux, uy, uz = np.asarray(u, dtype=float).tolist()
        s = sphi * q + cphi * r
        xdot = np.array(
            [
                p + ttheta * s,
                cphi * q - sphi * r,
                s / ctheta,
                a1 * q * r + ux / Jx,
                a2 * p * r + uy / Jy,
                a3 * p * q + uz / Jz,
            ]
        )
        if d is not None:
            xdot[3:] += d
        return xdot

    def jacobian_x(self, x: FloatArray) -> FloatArray:
        """``A = df/dx`` at ``x`` (independent of u, since f is affine in u)."""
        phi, theta, _psi, p, q, r = np.asarray(x, dtype=float).tolist()
        sphi, cphi = math.sin(phi), math.cos(phi)
        ttheta, ctheta, stheta = math.tan(theta), math.cos(theta), math.sin(theta)
        a1, a2, a3 = self._a
        s = sphi * q + cphi * r  # d/dphi of s is c
        c = cphi * q - sphi * r
        A = np.zeros((6, 6))
        A[0, 0] = ttheta * c
        A[0, 1] = s / (ctheta * ctheta)
        A[0, 3] = 1.0
        A[0, 4] = ttheta * sphi
        A[0, 5] = ttheta * cphi
        A[1, 0] = -s
        A[1, 4] = cphi
        A[1, 5] = -sphi
        A[2, 0] = c / ctheta
        A[2, 1] = s * stheta / (ctheta * ctheta)
        A[2, 4] = sphi / ctheta
        A[2, 5] = cphi / ctheta
        A[3, 4] = a1 * r
        A[3, 5] = a1 * q
        A[4, 3] = a2 * r
        A[4, 5] = a2 * p
        A[5, 3] = a3 * q
        A[5, 4] = a3 * p
        return A

    def linearize(self, x: FloatArray) -> Linearization:
        """Eq. (4) at ``x``: ``A``, ``B`` and the affine term ``E = f(x, 0) - A x``.

        ``E`` does not depend on the input because ``f`` is affine in ``u``.
        """
        x = np.asarray(x, dtype=float)
        A = self.jacobian_x(x)
        E = self.f(x, _ZERO_INPUT) - A @ x
        return Linearization(A=A, B=self.B, E=E)

    def rk4_step(
        self, x: FloatArray, u: FloatArray, d: FloatArray | None, dt: float, substeps: int = 1
    ) -> FloatArray:
        """Integrate the nonlinear model over ``dt`` with ``substeps`` RK4 steps, u and d held."""
        h = dt / substeps
        x = np.asarray(x, dtype=float)
        for _ in range(substeps):
            k1 = self.f(x, u, d)
            k2 = self.f(x + 0.5 * h * k1, u, d)
            k3 = self.f(x + 0.5 * h * k2, u, d)
            k4 = self.f(x + h * k3, u, d)
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return x


_I6 = np.eye(N_STATE)
_INV_FACTORIAL = [1.0 / math.factorial(k) for k in range(32)]
_SCALED_I6 = [_I6 * f for f in _INV_FACTORIAL]
#: Largest ||A Ts||_F the series takes without scaling and squaring.
_THETA_MAX = 0.5


def discretize(lin: Linearization, Ts: float) -> DiscreteModel:
    """Exact ZOH of ``x_dot = A x + B u + Bdist d + E`` with u, d held over ``Ts``.

    The exponential of the augmented matrix ``[[A, B, Bdist, E], [0, 0, 0, 0]]`` is
    ``[[Ad, Gamma B, Gamma Bdist, Gamma E], [0, I]]`` with ``Gamma = int_0^Ts exp(A t) dt``;
    both come from one series in ``X = A Ts``: ``Psi = sum_k X^k / (k+1)!`` (Horner),
    ``Ad = I + X Psi``, ``Gamma = Ts Psi``. The series is cut where the next term is below
    1e-17 in the Frobenius norm (9 terms at ``||X|| = 0.1``); when ``||X|| > 0.5`` the period is
    halved ``s`` times and doubled back with ``Gamma(2h) = (I + Ad(h)) Gamma(h)``,
    ``Ad(2h) = Ad(h)^2``. It matches ``scipy.linalg.expm`` of the augmented matrix to 1e-15
    here and costs about 3/4 of it (a test checks both).
    """
    if not (math.isfinite(Ts) and Ts > 0):
        raise ValueError(f"Ts: expected a positive period, got {Ts!r}")
    X = lin.A * Ts
    theta = math.sqrt(float(np.vdot(X, X)))
    if not math.isfinite(theta):
        nan6 = np.full((N_STATE, N_STATE), np.nan)
        return DiscreteModel(nan6, nan6[:, :N_INPUT], nan6[:, 3:], nan6[:, 0], float(Ts))
    s = 0
    if theta > _THETA_MAX:
        s = math.ceil(math.log2(theta / _THETA_MAX))
        X = X * (0.5**s)
        theta *= 0.5**s
    # smallest K with theta^(K+1) / (K+2)! < 1e-17 bounds the tail of the series
    K, term = 1, theta * theta * _INV_FACTORIAL[3]
    while term > 1e-17 and K < 28:
        K += 1
        term *= theta / (K + 2)
    Psi = _SCALED_I6[K + 1]
    for k in range(K, 0, -1):
        Psi = X @ Psi + _SCALED_I6[k]
    h = Ts * 0.5**s
    Ad = _I6 + X @ Psi
    Gamma = h * Psi
    for _ in range(s):
        Gamma = Gamma + Ad @ Gamma
        Ad = Ad @ Ad
    return DiscreteModel(
        Ad=Ad,
        Bd=Gamma @ lin.B,
        Gd=Gamma[:, 3:],  # Gamma @ B_DIST, B_DIST = [0; I]
        c=Gamma @ lin.E,
        Ts=float(Ts),
    )


def discretize_expm(lin: Linearization, Ts: float) -> DiscreteModel:
    """:func:`discretize` by ``scipy.linalg.expm`` of the augmented matrix (the reference)."""

    if not (math.isfinite(Ts) and Ts > 0):
        raise ValueError(f"Ts: expected a positive period, got {Ts!r}")
    n, m = N_STATE, N_INPUT
    size = n + m + 3 + 1
    M = np.zeros((size, size))
    M[:n, :n] = lin.A
    M[:n, n : n + m] = lin.B
    M[:n, n + m : n + m + 3] = B_DIST
    M[:n, -1] = lin.E
    Phi = scipy.linalg.expm(M * Ts)
    return DiscreteModel(
        Ad=Phi[:n, :n],
        Bd=Phi[:n, n : n + m],
        Gd=Phi[:n, n + m : n + m + 3],
        c=Phi[:n, -1].copy(),
        Ts=float(Ts),
    )
