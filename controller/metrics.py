"""Step-response metrics: the one definition used by ``coaxgcs sim``, ``replay`` and the console.

A simulated run (:func:`run_metrics`, ``coaxgcs sim``), a flown step in a log
(:mod:`replay.metrics`, built on :func:`response_metrics`) and the console's per-step results
(:func:`response_metrics`) all measure with these functions, so a simulated and a flown
"settling time" are the same number for the same response.

Conventions (the same as python-control's ``step_info`` where both define a metric):

- The step is from ``y0`` (the angle before it) to ``y_ref``; bands are relative to the step size
  ``|y_ref - y0|``.
- Settling time: the time of the first sample after the *last* one outside the band
  ``|y - y_ref| >= band * |step|`` (a sample, not interpolated: ``step_info``'s definition);
  ``None`` if the last sample is outside (it never settles) or if the step is zero.
- Overshoot: how far, in % of the step, the response goes past ``y_ref`` in the step's direction.
- Rise time: from ``s = (y - y0) / (y_ref - y0)`` first reaching 0.1 to it first reaching 0.9;
  delay: until ``s`` first reaches 0.5. Both crossings are interpolated linearly between samples
  (``step_info`` takes the first sample past the threshold: they agree within one period).
- Steady-state error of a run (:func:`steady_state_error`): the mean of ``|y - y_ref|`` over the
  last ``window_s`` seconds (it also covers runs under a periodic disturbance). Of a single step
  (:func:`response_metrics`): the signed offset ``y_ref - mean(y)`` over the step's last
  ``final_share``, given only when the response is steady there.
- IAE: ``∫ |y_ref - y| dt``; RMS tracking error: ``sqrt(mean((y_ref - y)²))``.
- Oscillation amplitude: the amplitude ``sqrt(b² + c²)`` of the least-squares fit
  ``e ≈ a + b sin(w t) + c cos(w t)`` over the second half of the run, at the disturbance
  frequency ``w``. Without a disturbance frequency (``w = 0``) there is nothing to fit, and the
  amplitude is half the peak-to-peak of ``e`` over the second half (a limit cycle still shows).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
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


def first_settled_index(y: FloatArray, y_ref: float, y0: float, band: float) -> int | None:
    """Index of the first sample after the last one with ``|y - y_ref| >= band * |y_ref - y0|``.

    0 when no sample is outside; ``y.size`` when the last one is; None for a zero step or a
    non-finite sample (no band is defined, or the response diverged).
    """
    step = abs(y_ref - y0)
    if step == 0.0 or not np.all(np.isfinite(y)):
        return None
    outside = np.nonzero(np.abs(y - y_ref) >= band * step)[0]
    return 0 if outside.size == 0 else int(outside[-1]) + 1


def settling_time(
    t: ArrayLike, y: ArrayLike, y_ref: float, y0: float, band: float = 0.02
) -> float | None:
    """Time of the first sample after the last exit from ``|y - y_ref| < band * |y_ref - y0|``.

    ``t`` starts at the step; ``None`` if the response ends outside the band or the step is zero.
    """
    ta, ya = _arrays(t, y)
    k = first_settled_index(ya, y_ref, y0, band)
    if k is None or k >= ta.size:
        return None
    return float(ta[k])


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


def oscillation_amplitude(
    t: ArrayLike, e: ArrayLike, omega_rad_s: float | Sequence[float]
) -> float:
    """Amplitude of the error's periodic component over the second half of the run.

    ``omega_rad_s``: the disturbance's sine frequency, or all of them (a campaign draws one per
    axis, and the coupled plant and ESO carry each axis's sine into the others). One frequency:
    the amplitude of the fitted sine (:func:`oscillation_fit`). Several: ``e`` is fitted with a
    sine at each at once, and the amplitude is the peak of the fitted periodic part over the
    half (the coefficients alone are ill-defined when two frequencies are close; the fitted
    curve is not). No frequency (or only zeros): half the peak-to-peak of ``e`` there.
    """
    ta, ea = _arrays(t, e)
    if not np.all(np.isfinite(ea)):
        return float("inf")
    given = (omega_rad_s,) if isinstance(omega_rad_s, float | int) else tuple(omega_rad_s)
    omegas = sorted({float(w) for w in given if w > 0.0})
    if not omegas:
        half = ea[ta >= ta[0] + 0.5 * (ta[-1] - ta[0])]
        return float(0.5 * (half.max() - half.min()))
    if len(omegas) == 1:
        _a, b, c = oscillation_fit(ta, ea, omegas[0])
        return float(np.hypot(b, c))
    mask = ta >= ta[0] + 0.5 * (ta[-1] - ta[0])
    tt, ee = ta[mask], ea[mask]
    periodic = np.column_stack([f(w * tt) for w in omegas for f in (np.sin, np.cos)])
    basis = np.column_stack([np.ones_like(tt), periodic])
    coef, *_ = np.linalg.lstsq(basis, ee, rcond=None)
    return float(np.max(np.abs(periodic @ coef[1:])))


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
    omega_rad_s: float | Sequence[float],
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
    omega_rad_s: float | Sequence[float],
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


#: The metrics of one step's response, in the order tables and JSON list them.
RESPONSE_METRIC_NAMES: tuple[str, ...] = (
    "rise_time_s",
    "delay_s",
    "overshoot_pct",
    "settling_2pct_s",
    "settling_5pct_s",
    "steady_state_error_rad",
    "iae_rad_s",
    "rms_error_rad",
)


@dataclass(frozen=True)
class Thresholds:
    """When a metric of one step is refused rather than guessed."""

    min_samples: int = 10
    min_rise_samples: float = 2.0  # a 10–90 % rise shorter than this many periods is unresolved
    min_settled_samples: int = 5
    final_share: float = 0.2
    steady_tolerance: float = 0.025
    pwm_limit_margin_us: float = 0.5


#: The thresholds every caller uses unless it says otherwise.
DEFAULT_THRESHOLDS = Thresholds()


def _first_crossing(t: FloatArray, s: FloatArray, level: float) -> float | None:
    above = np.nonzero(s >= level)[0]
    if above.size == 0:
        return None
    k = int(above[0])
    if k == 0 or not np.isfinite(s[k - 1]):
        return float(t[k])
    frac = (level - s[k - 1]) / (s[k] - s[k - 1])
    return float(t[k - 1] + frac * (t[k] - t[k - 1]))


def _settling_or_reason(
    t: FloatArray, y: FloatArray, y_ref: float, y0: float, band: float, min_inside: int
) -> float | str:
    """:func:`settling_time`, or the reason there is none (it must stay inside ``min_inside``)."""
    k = first_settled_index(y, y_ref, y0, band)
    pct = f"{band * 100:g} %"
    assert k is not None  # response_metrics passes finite samples of a non-zero step
    inside = t.size - k
    if inside == 0:
        return f"not settled within {pct} of the reference when the step ended"
    if k > 0 and inside < min_inside:
        return f"step too short: inside the {pct} band for only its last {inside} samples"
    return float(t[k])


def response_metrics(
    t: FloatArray,
    y: FloatArray,
    reference: float,
    y0: float,
    *,
    period_s: float | None = None,
    thresholds: Thresholds = DEFAULT_THRESHOLDS,
) -> tuple[dict[str, float | None], dict[str, str]]:
    """The metrics of one response ``y(t)`` (t from the step's start) to a step to ``reference``.

    Returns ``(values, reasons)`` over :data:`RESPONSE_METRIC_NAMES`: ``values[name]`` is None
    exactly when ``reasons[name]`` says why (too few samples, a log rate too low to resolve the
    rise, a step too short to settle, no steady state).
    """
    th = thresholds
    names = RESPONSE_METRIC_NAMES
    values: dict[str, float | None] = dict.fromkeys(names)
    reasons: dict[str, str] = {}
    ok = np.isfinite(y)
    if int(ok.sum()) < th.min_samples:
        why = f"too few samples ({int(ok.sum())} < {th.min_samples})"
        return values, dict.fromkeys(names, why)
    if not math.isfinite(y0):
        return values, dict.fromkeys(names, "no angle before the step to start from")
    size = reference - y0
    if size == 0:
        return values, dict.fromkeys(names, "the angle already sat at the step's reference")
    t, y = t[ok], y[ok]
    period = float(np.median(np.diff(t))) if period_s is None else period_s
    s = (y - y0) / size
    err = reference - y

    t10, t50, t90 = (_first_crossing(t, s, lv) for lv in (0.1, 0.5, 0.9))
    if t10 is None or t90 is None:
        reasons["rise_time_s"] = "never reached 90 % of the step before it ended"
    elif t90 - t10 < th.min_rise_samples * period:
        reasons["rise_time_s"] = (
            f"log rate too low: the 10–90 % rise took {t90 - t10:.3g} s, under "
            f"{th.min_rise_samples:g} samples at {1 / period:.3g} Hz"
        )
    else:
        values["rise_time_s"] = t90 - t10
    if t50 is None:
        reasons["delay_s"] = "never reached 50 % of the step before it ended"
    elif t50 < period:
        reasons["delay_s"] = (
            f"log rate too low: 50 % reached within one sample ({1 / period:.3g} Hz)"
        )
    else:
        values["delay_s"] = t50

    for name, band in (("settling_2pct_s", 0.02), ("settling_5pct_s", 0.05)):
        settled = _settling_or_reason(t, y, reference, y0, band, th.min_settled_samples)
        if isinstance(settled, str):
            reasons[name] = settled
        else:
            values[name] = settled

    peak_k = int(np.argmax(s))
    tail_from = t[0] + (1 - th.final_share) * (t[-1] - t[0])
    if values["settling_5pct_s"] is None and t[peak_k] >= tail_from and s[peak_k] < 1:
        reasons["overshoot_pct"] = "step too short: the response was still rising when it ended"
    else:
        values["overshoot_pct"] = overshoot_pct(y, reference, y0)

    tail = t >= tail_from
    if int(tail.sum()) < 4:
        reasons["steady_state_error_rad"] = "step too short: too few samples at its end"
    else:
        y_tail = y[tail]
        half = y_tail.size // 2
        drift = abs(float(np.mean(y_tail[half:]) - np.mean(y_tail[:half])))
        if drift > th.steady_tolerance * abs(size):
            reasons["steady_state_error_rad"] = (
                f"no steady state before the step ended (still moving {drift:.3g} rad over its "
                f"last {t[-1] - tail_from:.3g} s)"
            )
        else:
            values["steady_state_error_rad"] = float(reference - np.mean(y_tail))

    values["iae_rad_s"] = float(np.trapezoid(np.abs(err), t))
    values["rms_error_rad"] = float(np.sqrt(np.mean(err**2)))
    return values, reasons
