"""The low-order models fitted to a frequency response, and their time-domain simulation.

- ``torque`` (torque in, body rate out): ``G(s) = exp(-s tau) / (J s (T s + 1))``, inertia
  ``J`` (kg·m²), actuator lag ``T`` (s), pure delay ``tau`` (s);
- ``rate`` (a rate-controlled autopilot, commanded rate in, rate out):
  ``G(s) = K exp(-s tau) / (T s + 1)``, the rate loop's gain, lag and delay.

``params`` is always ``(gain, lag_s, delay_s)`` where gain is ``J`` or ``K``. The measured
response divides by the input's centred box average (``sinc(f Ts)``, see
:mod:`replay.sysid.signals`), so the model is compared with that factor in.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from replay.flightlog import FloatArray
from replay.sysid.signals import FINE_STEP_S

ComplexArray = NDArray[np.complex128]
MODEL_KINDS: tuple[str, ...] = ("torque", "rate")
PARAM_NAMES: dict[str, tuple[str, str, str]] = {
    "torque": ("inertia_kg_m2", "lag_s", "delay_s"),
    "rate": ("gain", "lag_s", "delay_s"),
}


def response(
    kind: str, params: tuple[float, float, float], f_hz: FloatArray, period_s: float = 0.0
) -> ComplexArray:
    """The model's frequency response at ``f_hz`` as the log measures it (box average in)."""
    gain, lag, delay = params
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):  # f = 0: an integrator's infinity
        g = np.exp(-s * delay) / (lag * s + 1.0)
        g = g / (gain * s) if kind == "torque" else gain * g
        if period_s > 0:
            g = g / np.sinc(np.asarray(f_hz) * period_s)
    return np.asarray(g, dtype=np.complex128)


def simulate(
    kind: str,
    params: tuple[float, float, float],
    t_s: FloatArray,
    u: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """The model's output on ``t_s`` to the input ``u`` (linearly interpolated, 1 ms steps).

    Returns ``(y_u, y_b)``: the response to ``u`` from rest, and (torque model) the response to
    a unit constant input, so a caller can fit the trim torque and the initial rate the model
    does not know; for the rate model ``y_b`` is a constant one (an offset).
    """
    gain, lag, delay = params
    fine = np.arange(t_s[0], t_s[-1] + FINE_STEP_S / 2, FINE_STEP_S)
    u_f = np.interp(fine - delay, t_s, u, left=u[0])
    a = np.exp(-FINE_STEP_S / lag) if lag > 0 else 0.0
    # first-order lag, exact for a piecewise-constant input over each fine step
    lagged = _first_order(u_f, a)
    ones = _first_order(np.ones_like(fine), a)
    if kind == "torque":
        y_u = np.cumsum(lagged) * FINE_STEP_S / gain
        y_b = np.cumsum(ones) * FINE_STEP_S / gain
    else:
        y_u = gain * lagged
        y_b = np.ones_like(fine)
    return np.interp(t_s, fine, y_u), np.interp(t_s, fine, y_b)


def _first_order(x: FloatArray, a: float) -> FloatArray:
    from scipy.signal import lfilter

    out = lfilter([1.0 - a], [1.0, -a], x)
    return np.asarray(out, dtype=float)
