"""Step-response and disturbance-rejection metrics of one axis of a simulated run.

Conventions (the same as python-control's ``step_info`` where both define a metric):

- The step is from ``y0`` (the initial angle) to ``y_ref``; bands are relative to the step size
  ``|y_ref - y0|``.
- Settling time: the first sample after the *last* one outside the band
  ``|y - y_ref| >= band * |step|``; ``None`` if the last sample is outside (it never settles) or
  if the step is zero (no band is defined).
- Overshoot: how far, in % of the step, the response goes past ``y_ref`` in the step's direction.
- Steady-state error: the mean of ``|y - y_ref|`` over the last ``window_s`` seconds.
- Oscillation amplitude: the amplitude ``sqrt(b² + c²)`` of the least-squares fit
  ``e ≈ a + b sin(w t) + c cos(w t)`` over the second half of the run, at the disturbance
  frequency ``w``. Without a disturbance frequency (``w = 0``) there is nothing to fit, and the
  amplitude is half the peak-to-peak of ``e`` over the second half (a limit cycle still shows).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def _arrays(t: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray]:
    ta = np.asarray(t, dtype=float)
    ya = np.asarray(y, dtype=float)
    if ta.ndim != 1 or ta.shape != ya.shape or ta.size < 2:
        raise ValueError(f"expected 1-D t and y of one length >= 2, got {ta.shape} and {ya.shape}")
    return ta, ya


def settling_time(
    t: ArrayLike, y: ArrayLike, y_ref: float, y0: float, band: float = 0.02
) -> float | None:
    """Time of the first sample after the last exit from ``|y - y_ref| < band * |y_ref - y0|``.

    ``t`` starts at the step; ``None`` if the response ends outside the band or the step is zero.
    """
    ta, ya = _arrays(t, y)
    step = abs(y_ref - y0)
    if step == 0.0 or not np.all(np.isfinite(ya)):
        return None
    outside = np.nonzero(np.abs(ya - y_ref) >= band * step)[0]
    if outside.size == 0:
        return float(ta[0])
    first_settled = int(outside[-1]) + 1
    if first_settled >= ta.size:
        return None
    return float(ta[first_settled])


def overshoot_pct(y: ArrayLike, y_ref: float, y0: float) -> float:
    """Largest excursion past ``y_ref`` in the step's direction, in % of ``|y_ref - y0|``.

    0 when the response never passes the reference or the step is zero.
    """
    ya = np.asarray(y, dtype=float)
    step = y_ref - y0
    if step == 0.0:
        return 0.0
    past = float(np.max(np.sign(step) * (ya - y_ref)))
    if not np.isfinite(past):
        return float("inf")
    return max(0.0, 100.0 * past / abs(step))


def steady_state_error(t: ArrayLike, e: ArrayLike, window_s: float = 3.0) -> float:
    """Mean ``|e|`` over the last ``window_s`` seconds (the whole run if it is shorter)."""
    ta, ea = _arrays(t, e)
    mask = ta >= ta[-1] - window_s
    return float(np.mean(np.abs(ea[mask])))


def oscillation_fit(t: ArrayLike, e: ArrayLike, omega_rad_s: float) -> tuple[float, float, float]:
    """Least-squares ``(a, b, c)`` of ``e ≈ a + b sin(w t) + c cos(w t)`` over the second half."""
    ta, ea = _arrays(t, e)
    mask = ta >= ta[0] + 0.5 * (ta[-1] - ta[0])
    tt, ee = ta[mask], ea[mask]
    basis = np.column_stack([np.ones_like(tt), np.sin(omega_rad_s * tt), np.cos(omega_rad_s * tt)])
    coef, *_ = np.linalg.lstsq(basis, ee, rcond=None)
    return float(coef[0]), float(coef[1]), float(coef[2])


def oscillation_amplitude(t: ArrayLike, e: ArrayLike, omega_rad_s: float) -> float:
    """Amplitude of the error's component at ``omega_rad_s`` over the second half of the run.

    With ``omega_rad_s == 0`` (no periodic disturbance), half the peak-to-peak of ``e`` there.
    """
    ta, ea = _arrays(t, e)
    if not np.all(np.isfinite(ea)):
        return float("inf")
    if omega_rad_s <= 0.0:
        half = ea[ta >= ta[0] + 0.5 * (ta[-1] - ta[0])]
        return float(0.5 * (half.max() - half.min()))
    _a, b, c = oscillation_fit(ta, ea, omega_rad_s)
    return float(np.hypot(b, c))


def peak_abs(u: ArrayLike) -> float:
    """``max |u|`` over the finite samples (0 when there are none)."""
    ua = np.asarray(u, dtype=float)
    ua = ua[np.isfinite(ua)]
    return float(np.max(np.abs(ua))) if ua.size else 0.0


AXES: tuple[str, str, str] = ("roll", "pitch", "yaw")


@dataclass(frozen=True)
class AxisMetrics:
    """The table's metrics of one axis (module docstring for each definition)."""

    settling_2pct_s: float | None
    settling_5pct_s: float | None
    overshoot_pct: float
    steady_state_error_rad: float
    oscillation_amplitude_rad: float
    peak_input_Nm: float


@dataclass(frozen=True)
class RunMetrics:
    """Per-axis metrics of one closed-loop run, plus its failures and step-time median."""

    name: str
    axes: dict[str, AxisMetrics]
    solver_failures: int
    step_time_us_p50: float


def axis_metrics(
    t: FloatArray,
    y: FloatArray,
    y_ref: float,
    u: FloatArray,
    omega_rad_s: float,
    *,
    window_s: float = 3.0,
) -> AxisMetrics:
    """Every metric of one axis: angle ``y`` at ``t`` (starting at the step), input ``u``."""
    y0 = float(y[0])
    e = y - y_ref
    return AxisMetrics(
        settling_2pct_s=settling_time(t, y, y_ref, y0, 0.02),
        settling_5pct_s=settling_time(t, y, y_ref, y0, 0.05),
        overshoot_pct=overshoot_pct(y, y_ref, y0),
        steady_state_error_rad=steady_state_error(t, e, window_s),
        oscillation_amplitude_rad=oscillation_amplitude(t, e, omega_rad_s),
        peak_input_Nm=peak_abs(u),
    )


def _median_us(times_s: FloatArray) -> float:
    finite = np.asarray(times_s, dtype=float)
    finite = finite[np.isfinite(finite)]
    return float(np.median(finite) * 1e6) if finite.size else 0.0


def run_metrics(
    name: str,
    t: FloatArray,
    x: FloatArray,
    reference_rad: FloatArray,
    u: FloatArray,
    ok: NDArray[np.bool_],
    step_time_s: FloatArray,
    omega_rad_s: float,
) -> RunMetrics:
    """Metrics of a run of a constant step ``reference_rad`` (3,) from ``x[0]``.

    ``x`` (K+1, 6) at ``t`` (K+1,); ``u`` (K, 3), ``ok`` (K,) and ``step_time_s`` (K,) per sample.
    """
    axes = {
        axis: axis_metrics(t, x[:, i], float(reference_rad[i]), u[:, i], omega_rad_s)
        for i, axis in enumerate(AXES)
    }
    return RunMetrics(
        name=name,
        axes=axes,
        solver_failures=int(np.count_nonzero(~np.asarray(ok, dtype=bool))),
        step_time_us_p50=_median_us(step_time_s),
    )
