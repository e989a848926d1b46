"""Weighted least squares of a low-order model on a measured complex frequency response.

The error at each frequency of the coherence band is the complex log ratio of model to
measurement: ``ln|G/H|`` (magnitude, in nepers) and the wrapped phase difference (rad), the two
on one scale (one neper ~ one radian), so neither the -20 dB/decade slope of an integrator nor a
delay's growing phase dominates. Each frequency is weighted by ``(1 - exp(-coherence²))²``
(the coherence weighting of CIFER), so poorly correlated points count little.

Start: for a grid of lags the gain and delay are linear (mean log magnitude, phase slope through
the origin), and the best grid point seeds ``scipy.optimize.least_squares`` on
``(ln gain, lag, delay)`` with the lag kept non-negative and the delay above
:data:`MIN_DELAY_S`. One-sigma uncertainties come
from the residuals (``s² (JᵀJ)⁻¹``); with three or more segments a bootstrap over segments is
used instead (:mod:`replay.sysid.identify`).

The reported ``cost`` is CIFER's: ``20/n Σ W [(20 log10|H/G|)² + 0.01745 (Δphase deg)²]``
with ``W = 1.58 (1 - exp(-coherence²))²``; below 100 is a good fit, below 50 an excellent one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from replay.flightlog import FloatArray
from replay.sysid.errors import SysidError
from replay.sysid.model import MODEL_KINDS, ComplexArray, response
from replay.sysid.response import COHERENCE_MIN, FrequencyResponse

#: Fewest band frequencies a three-parameter fit is run on.
MIN_BAND_POINTS = 5
MAX_LAG_S = 1.0
MAX_DELAY_S = 0.5
#: The delay may come out slightly negative: a log's sample instants place each input change
#: only within about half a telemetry period (see replay.sysid.signals), and a delay held at
#: exactly zero would push that timing error into the inertia and lag instead (measured on the
#: SITL with no delay: inertia 1-1.4 % closer with this bound). A negative delay reads "none
#: measurable"; the truth is never below zero.
MIN_DELAY_S = -0.005
_LAG_GRID = np.concatenate(([0.0], np.geomspace(1e-3, 0.5, 60)))


@dataclass(frozen=True)
class ModelFit:
    """A fitted model: ``params = (gain, lag_s, delay_s)`` with one-sigma ``std`` of each."""

    kind: str
    params: tuple[float, float, float]
    std: tuple[float, float, float]
    cost: float
    band_hz: tuple[float, float]
    points: int
    uncertainty: str = "residuals"


def _weights(coherence: FloatArray) -> FloatArray:
    return np.asarray((1.0 - np.exp(-(coherence**2))) ** 2)


def _wrap(x: FloatArray) -> FloatArray:
    return np.asarray((x + np.pi) % (2 * np.pi) - np.pi)


def _residuals(
    kind: str, theta: FloatArray, f: FloatArray, h: ComplexArray, sw: FloatArray, period: float
) -> FloatArray:
    g = response(kind, (float(np.exp(theta[0])), float(theta[1]), float(theta[2])), f, period)
    ratio = g / h
    return np.concatenate((sw * np.log(np.abs(ratio)), sw * _wrap(np.angle(ratio))))


def _jacobian(kind: str, theta: FloatArray, f: FloatArray, sw: FloatArray) -> FloatArray:
    """d residuals / d (ln gain, lag, delay): the model's log is linear in ln gain and delay."""
    s = 2j * np.pi * f
    d_gain = np.full(f.size, -1.0 if kind == "torque" else 1.0, dtype=complex)
    d_lag = -s / (1.0 + theta[1] * s)
    d_delay = -s
    d = np.column_stack((d_gain, d_lag, d_delay))
    return np.vstack((sw[:, None] * d.real, sw[:, None] * d.imag))


def _seed(
    kind: str, f: FloatArray, h: ComplexArray, w: FloatArray, period: float
) -> tuple[float, float, float]:
    w_ = w / w.sum()
    omega = 2 * np.pi * f
    best: tuple[float, tuple[float, float, float]] | None = None
    for lag in _LAG_GRID:
        # the measured response with the model's known factors (integrator, lag, sinc) removed
        base = response(kind, (1.0, float(lag), 0.0), f, period)
        rest = h / base  # = 1/J exp(-s tau) (torque) or K exp(-s tau) (rate)
        ln_mag = np.log(np.abs(rest))
        phase = np.unwrap(np.angle(rest))
        phase -= 2 * np.pi * np.round(phase[0] / (2 * np.pi))
        delay = max(MIN_DELAY_S, float(-(w_ * omega * phase).sum() / (w_ * omega**2).sum()))
        c = float((w_ * ln_mag).sum())
        gain = float(np.exp(-c)) if kind == "torque" else float(np.exp(c))
        theta = np.array([np.log(gain), lag, delay])
        r = _residuals(kind, theta, f, h, np.sqrt(w), period)
        cost = float(r @ r)
        if best is None or cost < best[0]:
            best = (cost, (gain, float(lag), delay))
    assert best is not None
    return best[1]


def cifer_cost(
    kind: str, params: tuple[float, float, float], fr: FrequencyResponse, period: float
) -> float:
    """CIFER's coherence-weighted fit error over the coherence band (see the module docstring)."""
    band = fr.band
    f, h, coh = fr.f_hz[band], fr.h[band], fr.coherence[band]
    ratio = h / response(kind, params, f, period)
    mag_db = 20 * np.log10(np.abs(ratio))
    ph_deg = np.degrees(_wrap(np.angle(ratio)))
    w = 1.58 * _weights(coh)
    return float(20.0 / f.size * np.sum(w * (mag_db**2 + 0.01745 * ph_deg**2)))


def fit_response(
    kind: str,
    fr: FrequencyResponse,
    period_s: float,
    start: tuple[float, float, float] | None = None,
) -> ModelFit:
    """Fit the ``kind`` model (``torque`` or ``rate``) to ``fr`` over its coherence band.

    ``start`` (gain, lag, delay) skips the grid search (a bootstrap starts from the full fit).
    """
    if kind not in MODEL_KINDS:
        raise SysidError(f"model {kind!r}: expected one of {', '.join(MODEL_KINDS)}")
    band = fr.band
    if int(band.sum()) < MIN_BAND_POINTS:
        best = float(fr.coherence[1:].max()) if fr.f_hz.size > 1 else 0.0
        raise SysidError(
            f"coherence too low everywhere: {int(band.sum())} frequencies reach "
            f"{COHERENCE_MIN} (best {best:.2f}), expected at least {MIN_BAND_POINTS}"
        )
    f, h = fr.f_hz[band], fr.h[band]
    w = _weights(fr.coherence[band])
    sw = np.sqrt(w / w.mean())
    gain0, lag0, delay0 = start if start is not None else _seed(kind, f, h, w, period_s)
    theta0 = np.array(
        [np.log(gain0), min(lag0, MAX_LAG_S), min(max(delay0, MIN_DELAY_S), MAX_DELAY_S)]
    )
    sol = least_squares(
        lambda th: _residuals(kind, th, f, h, sw, period_s),
        theta0,
        jac=lambda th: _jacobian(kind, th, f, sw),
        bounds=([-np.inf, 0.0, MIN_DELAY_S], [np.inf, MAX_LAG_S, MAX_DELAY_S]),
        x_scale=[1.0, 0.01, 0.01],
    )
    th = sol.x
    params = (float(np.exp(th[0])), float(th[1]), float(th[2]))
    dof = max(1, sol.fun.size - 3)
    s2 = float(sol.fun @ sol.fun) / dof
    try:
        cov = s2 * np.linalg.inv(sol.jac.T @ sol.jac)
        sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        sd = np.full(3, np.nan)
    std = (params[0] * float(sd[0]), float(sd[1]), float(sd[2]))  # d gain = gain d ln gain
    return ModelFit(
        kind,
        params,
        std,
        cifer_cost(kind, params, fr, period_s),
        (float(f.min()), float(f.max())),
        int(f.size),
    )
