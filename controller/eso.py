"""The extended state observer of Section 3.1, corrected and discretized (docs/paper-notes.md).

Extended state ``x_obs = [x; d]`` (9,), ``d`` the lumped disturbance in rad/s² on the rate rows,
modelled constant between samples. In continuous time ``A_obs = [[A, Bdist], [0, 0]]``,
``B_obs = [B; 0]``; the zero-order hold of that model is exactly the MPC's
:class:`~controller.model.DiscreteModel`::

    Phi = [[Ad, Gd], [0, I]],   Gamma = [Bd; 0],   affine term [c; 0].

The observer is the *current estimator* (the measurement ``y_k`` corrects the estimate before
``u_k`` is computed, removing a sample of delay)::

    predict   x_bar_k = Ad x_hat_{k-1} + Bd u_{k-1} + Gd d_hat_{k-1} + c,   d_bar_k = d_hat_{k-1}
    correct   [x_hat_k; d_hat_k] = [x_bar_k; d_bar_k] + L_c (y_k - C x_bar_k)

with the error ``e_k = (I - L_c C) Phi e_{k-1}``. Its gain comes from a predictor gain ``L_p``
placed so that ``eig(Phi - L_p C)`` are the configured poles mapped by ``z = exp(s Ts)``, and
``L_c = Phi^-1 L_p`` (then ``(I - L_c C) Phi = Phi^-1 (Phi - L_p C) Phi`` has the same poles).
The gain is placed once, on the model at the origin (hover); :meth:`update` takes the
``DiscreteModel`` the MPC used at the previous step (linearized at its ``x_t``, affine term
included), so that ``d_hat`` holds only what that model leaves out.
"""

from __future__ import annotations

import functools
import math
import warnings
from typing import Literal, NamedTuple

import numpy as np
import scipy.linalg

from controller.model import N_STATE, CoaxialAttitudeModel, DiscreteModel, FloatArray, discretize
from controller.params import ControllerConfig, EsoConfig

Measured = Literal["angles", "angles_and_rates"]
N_EXT = N_STATE + 3
#: An estimate beyond this norm (rad, rad/s, rad/s²) is a diverged observer, not a state.
ESTIMATE_LIMIT = 1.0e4
_LIMIT_SQ = ESTIMATE_LIMIT**2


class EsoUpdate(NamedTuple):
    """One observer step: the new estimates and whether ``y`` was used.

    The arrays are the observer's own, never modified in place (each update makes new ones).
    """

    x_hat: FloatArray
    d_hat: FloatArray
    corrected: bool  # False when y was not finite: prediction only
    reinitialized: bool = False  # the estimate had diverged and was restarted from y


def n_measured(measured: Measured) -> int:
    """How many outputs a measurement set has."""
    if measured == "angles":
        return 3
    if measured == "angles_and_rates":
        return 6
    raise ValueError(f"measured: expected 'angles' or 'angles_and_rates', got {measured!r}")


def extended_model(model: CoaxialAttitudeModel, Ts: float) -> FloatArray:
    """``Phi`` (9x9) of the extended model at the origin."""
    dm = discretize(model.linearize(np.zeros(N_STATE)), Ts)
    return _phi(dm)


def _phi(dm: DiscreteModel) -> FloatArray:
    Phi = np.eye(N_EXT)
    Phi[:N_STATE, :N_STATE] = dm.Ad
    Phi[:N_STATE, N_STATE:] = dm.Gd
    return Phi


def output_matrix(measured: Measured) -> FloatArray:
    """``C`` of the extended state for a measurement set: (3, 9) or (6, 9)."""
    p = n_measured(measured)
    return np.eye(p, N_EXT)


def continuous_poles(eso: EsoConfig) -> np.ndarray:
    """The configured observer poles (1/s) as complex numbers."""
    return np.array([complex(re, im) for re, im in eso.poles])


def error_matrix(gain: FloatArray, Phi: FloatArray, measured: Measured) -> FloatArray:
    """``(I - L_c C) Phi``: the current estimator's error dynamics."""
    C = output_matrix(measured)
    return (np.eye(N_EXT) - gain @ C) @ Phi


def _siso_current_gain(Phi: FloatArray, c: FloatArray, z: np.ndarray) -> FloatArray:
    """Current-estimator gain of a single-output system by Ackermann's formula.

    ``L_p = alpha(Phi) O^-1 e_n`` places ``eig(Phi - L_p c)`` at ``z`` (repeated poles allowed);
    ``L_c = Phi^-1 L_p``.
    """
    n = Phi.shape[0]
    coeffs = np.real(np.poly(z))  # monic characteristic polynomial
    alpha = np.zeros((n, n))
    for a in coeffs:
        alpha = alpha @ Phi + a * np.eye(n)
    obs = np.vstack([c @ np.linalg.matrix_power(Phi, k) for k in range(n)])
    e_n = np.zeros(n)
    e_n[-1] = 1.0
    L_p = alpha @ np.linalg.solve(obs, e_n)
    return np.asarray(np.linalg.solve(Phi, L_p), dtype=float)


def _bandwidth_gain(Phi: FloatArray, Ts: float, eso: EsoConfig) -> FloatArray:
    """Per-axis triple pole at ``-omega_o`` (ADRC style), one axis at a time.

    At the origin the axes decouple into (angle, rate, disturbance) chains. With angles only
    each chain is a single-output system (Ackermann). With rates too, the estimator's error
    matrix is block-triangular for a gain without rate-to-angle terms: the angle gain
    ``1 - z`` places one pole, and the (rate, disturbance) pair measured by the rate the other
    two.
    """
    p = n_measured(eso.measured)
    L = np.zeros((N_EXT, p))
    for i, omega in enumerate(eso.bandwidth_rad_s):
        z = math.exp(-omega * Ts)
        idx = [i, 3 + i, 6 + i]
        Pa = Phi[np.ix_(idx, idx)]
        if eso.measured == "angles":
            L[idx, i] = _siso_current_gain(Pa, np.array([1.0, 0.0, 0.0]), np.array([z, z, z]))
        else:
            L[i, i] = 1.0 - z
            L[idx[1:], 3 + i] = _siso_current_gain(
                Pa[1:, 1:], np.array([1.0, 0.0]), np.array([z, z])
            )
    return L


_AXIS_INDEX = {"roll": 0, "pitch": 1, "yaw": 2}


def _pole_direction(axes: str, mix: complex, upper: bool, p: int) -> np.ndarray:
    """The output-space direction ``g`` of a pole's dual eigenvector (angles; rates too if
    measured, with the same weights)."""
    g = np.zeros(p, dtype=complex)
    if "+" in axes:
        a, b = axes.split("+")
        g[_AXIS_INDEX[a]] = 1.0
        g[_AXIS_INDEX[b]] = mix if upper else np.conj(mix)
    else:
        g[_AXIS_INDEX[axes]] = 1.0
    if p == 6:
        g[3:] = g[:3]
    return g


def axis_assigned_gain(
    Phi: FloatArray, C: FloatArray, z: np.ndarray, pole_axes: tuple[str, ...], mix: complex
) -> FloatArray:
    """Predictor gain ``L_p`` with ``eig(Phi - L_p C) = z``, each observer mode confined to the
    axes ``pole_axes`` names.

    Parametric eigenstructure assignment on the dual ``Phi' - C' K``: for each pole ``z_i`` an
    output direction ``g_i`` gives the eigenvector ``v_i = (Phi' - z_i I)^-1 C' g_i`` and
    ``K = G V^-1``. At hover ``Phi`` is block-diagonal per axis (angle, rate, disturbance), so
    ``g_i = e_axis`` keeps ``v_i`` inside that axis's chain: the axis's disturbance estimate
    does not see the other axes' outputs through that mode. Three chains of three states with
    one real pole and four complex pairs cannot all be real cubics, so one pair is shared by
    two axes (``g = e_A + mix e_B`` and its conjugate); that pair alone couples them. Conjugate
    poles get conjugate directions, so ``K`` is real.
    """
    p = C.shape[0]
    n = Phi.shape[0]
    V = np.empty((n, n), dtype=complex)
    G = np.empty((p, n), dtype=complex)
    for i, (zi, axes) in enumerate(zip(z, pole_axes, strict=True)):
        g = _pole_direction(axes, mix, zi.imag >= 0, p)
        V[:, i] = np.linalg.solve(Phi.T - zi * np.eye(n), C.T @ g)
        G[:, i] = g
    if np.linalg.cond(V) > 1e12:
        raise ValueError(f"eso.pole_axes: the modes {list(pole_axes)} are not independent")
    K = G @ np.linalg.inv(V)
    if np.abs(K.imag).max(initial=0.0) > 1e-6 * max(1.0, np.abs(K.real).max(initial=0.0)):
        raise ValueError("eso.pole_axes: a complex pair must be assigned to the same axes")
    return np.asarray(K.real.T, dtype=float)


@functools.lru_cache(maxsize=32)
def _place_gain_cached(
    inertia_kg_m2: tuple[float, ...], Ts: float, eso_cfg: EsoConfig
) -> FloatArray:
    """``L_c`` at the origin: pole placement ("poles") or per-axis bandwidth ("bandwidth").

    Cached (the configuration is frozen, so hashable); callers get a copy through
    :meth:`ExtendedStateObserver.place_gain`.

    "poles" places on the dual of the predictor problem, by ``eso_cfg.placement``:
    :func:`axis_assigned_gain` (default, for measured angles) or ``scipy.signal.place_poles``
    (method "YT"; always when rates are measured too: the axis assignment is defined for the
    paper's three outputs); the poles of the result are checked either way (the MIMO gain is
    not unique). Tens to hundreds of milliseconds: call once, on the ground, not in the loop.
    """
    model = CoaxialAttitudeModel(np.array(inertia_kg_m2))
    return gain_on_extended_model(extended_model(model, Ts), Ts, eso_cfg)


def gain_on_extended_model(
    Phi: FloatArray, Ts: float, eso_cfg: EsoConfig, *, placement: str | None = None
) -> FloatArray:
    """``L_c`` for the extended model ``Phi`` (9, 9) of any attitude model at hover, as
    :func:`_place_gain_cached` describes; ``placement`` overrides ``eso_cfg.placement``
    (e.g. "yt" where the axis assignment was not chosen for the model)."""
    if eso_cfg.tuning == "bandwidth":
        return _bandwidth_gain(Phi, Ts, eso_cfg)
    z = np.exp(continuous_poles(eso_cfg) * Ts)
    C = output_matrix(eso_cfg.measured)
    how = eso_cfg.placement if placement is None else placement
    if how == "axis_assigned" and eso_cfg.measured == "angles":
        mix = complex(*eso_cfg.shared_mix)
        L_p = axis_assigned_gain(Phi, C, z, eso_cfg.pole_axes, mix)
        got = np.sort_complex(np.linalg.eigvals(Phi - L_p @ C))
    else:
        # Imported here, not at the top: scipy.signal (and the scipy.stats it loads) is 0.8 s
        # of every start of the SITL and of `coaxgcs fly`, whose default placement never
        # needs it.
        from scipy.signal import place_poles

        with warnings.catch_warnings():
            # YT may warn that it stopped early although the poles are exact: checked below.
            warnings.simplefilter("ignore", UserWarning)
            placed = place_poles(Phi.T, C.T, z, method="YT")  # maxiter 30
        got = np.sort_complex(np.asarray(placed.computed_poles))
        L_p = np.asarray(placed.gain_matrix, dtype=float).T
    want = np.sort_complex(z)
    if not np.allclose(got, want, atol=1e-6):
        raise ValueError(f"eso.poles: placement failed, asked {want}, got {got}")
    L_c = scipy.linalg.solve(Phi, L_p)
    return np.asarray(L_c, dtype=float)


class ExtendedStateObserver:
    """Discrete current-estimator ESO on the ZOH model (module docstring).

    ``gain`` is ``L_c``: (9, 3) for measured angles, (9, 6) for angles and rates, the rows in
    the order ``[phi, theta, psi, p, q, r, dx, dy, dz]``.
    """

    def __init__(
        self,
        model: CoaxialAttitudeModel,
        Ts: float,
        gain: FloatArray,
        measured: Measured = "angles",
    ) -> None:
        p = n_measured(measured)
        L = np.array(gain, dtype=float)
        if L.shape != (N_EXT, p):
            raise ValueError(f"gain: expected shape ({N_EXT}, {p}) for {measured!r}, got {L.shape}")
        if not np.isfinite(L).all():
            raise ValueError("gain: not finite")
        if not (math.isfinite(Ts) and Ts > 0):
            raise ValueError(f"Ts: expected a positive period, got {Ts!r}")
        self.model = model
        self.Ts = float(Ts)
        self.measured: Measured = measured
        self.gain: FloatArray = L
        self._p = p
        self.x_hat: FloatArray = np.zeros(N_STATE)
        self.d_hat: FloatArray = np.zeros(3)
        self._prior_is_current = True  # x_hat is the estimate at the next sample (no predict)

    @classmethod
    def from_config(
        cls, model: CoaxialAttitudeModel, cfg: ControllerConfig, gain: FloatArray | None = None
    ) -> ExtendedStateObserver:
        """The observer of ``[eso]`` at ``sample_time_s``; ``gain`` None places it here (slow)."""
        if gain is None:
            gain = cls.place_gain(model, cfg.sample_time_s, cfg.eso)
        return cls(model, cfg.sample_time_s, gain, cfg.eso.measured)

    @staticmethod
    def place_gain(model: CoaxialAttitudeModel, Ts: float, eso_cfg: EsoConfig) -> FloatArray:
        """``L_c`` for ``eso_cfg`` (see :func:`_place_gain_cached`; cached, a copy returned)."""
        return _place_gain_cached(tuple(model.J.tolist()), float(Ts), eso_cfg).copy()

    def reset(self, x0: FloatArray, d0: FloatArray | None = None) -> None:
        """Start again from ``x0`` (6,) and ``d0`` (3,, default zero).

        ``x0`` is the state at the next measurement: the first :meth:`update` after a reset
        corrects it without predicting.
        """
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (N_STATE,) or not np.isfinite(x0).all():
            raise ValueError(f"x0: expected 6 finite numbers, got {x0!r}")
        d = np.zeros(3) if d0 is None else np.asarray(d0, dtype=float)
        if d.shape != (3,) or not np.isfinite(d).all():
            raise ValueError(f"d0: expected 3 finite numbers, got {d0!r}")
        self.x_hat = x0.copy()
        self.d_hat = d.copy()
        self._prior_is_current = True

    def predict(self, u_prev: FloatArray, discrete: DiscreteModel | None = None) -> FloatArray:
        """``x_bar`` from the current estimate under ``u_prev`` with the model ``discrete``."""
        dm = (
            discrete
            if discrete is not None
            else discretize(self.model.linearize(self.x_hat), self.Ts)
        )
        return dm.Ad @ self.x_hat + dm.Bd @ u_prev + dm.Gd @ self.d_hat + dm.c

    def update(
        self, y: FloatArray, u_prev: FloatArray, discrete: DiscreteModel | None = None
    ) -> EsoUpdate:
        """One sample: predict from the last estimate under ``u_prev``, correct with ``y``.

        ``y`` holds the measured angles (3,) or angles and rates (6,) at this sample;
        ``u_prev`` is the input applied over the last period; ``discrete`` is the model the MPC
        used to plan ``u_prev`` (linearized at the previous ``x_t``); without it the model is
        linearized at the previous estimate here. A non-finite ``y`` skips the correction; a
        prediction that is not finite (e.g. from a non-finite ``u_prev``) keeps the previous
        estimate. An estimate beyond ``ESTIMATE_LIMIT`` (a diverged observer) is re-initialized
        from ``y`` (unmeasured rates and ``d_hat`` zero; ``reinitialized`` says so). Never
        raises or warns for bad values (wrong shapes are programming errors and do raise).
        """
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            return self._update(y, u_prev, discrete)

    def _update(
        self, y: FloatArray, u_prev: FloatArray, discrete: DiscreteModel | None
    ) -> EsoUpdate:
        """:meth:`update` without its floating-point guard (the caller holds one)."""
        y = np.asarray(y, dtype=float)
        if y.shape != (self._p,):
            raise ValueError(f"y: expected shape ({self._p},) for {self.measured!r}, got {y.shape}")
        if self._prior_is_current:
            x_bar = self.x_hat
        else:
            x_bar = self.predict(np.asarray(u_prev, dtype=float), discrete)
        # Squared norms against LIMIT^2: NaN or inf (also from an overflow, silenced by the
        # caller's errstate) fail the comparison, so one test covers all of them.
        if not float(y @ y) < _LIMIT_SQ:
            if float(x_bar @ x_bar) < _LIMIT_SQ:  # prediction only
                self.x_hat = x_bar
                self._prior_is_current = False
            return EsoUpdate(self.x_hat, self.d_hat, False)
        corr = self.gain @ (y - x_bar[: self._p])
        x_hat = x_bar + corr[:N_STATE]
        d_hat = self.d_hat + corr[N_STATE:]
        if not (float(x_hat @ x_hat) < _LIMIT_SQ and float(d_hat @ d_hat) < _LIMIT_SQ):
            return self._reinitialize(y)
        self.x_hat, self.d_hat = x_hat, d_hat
        self._prior_is_current = False
        return EsoUpdate(x_hat, d_hat, True)

    def _reinitialize(self, y: FloatArray) -> EsoUpdate:
        """Restart from the measurement ``y`` (known finite and within the limit)."""
        x = np.zeros(N_STATE)
        x[: self._p] = y
        self.x_hat, self.d_hat = x, np.zeros(3)
        self._prior_is_current = False
        return EsoUpdate(self.x_hat, self.d_hat, True, reinitialized=True)
