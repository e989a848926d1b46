"""Per-step metrics of a step response, with a reason wherever a number cannot be given.

Definitions (times from the step's start, ``y0`` the angle held just before it, ``r`` the
step's reference, ``s = (y - y0) / (r - y0)`` the normalized response):

- rise time: from ``s`` first reaching 0.1 to ``s`` first reaching 0.9 (10–90 %);
- delay: until ``s`` first reaches 0.5;
- overshoot: ``100 * (max s - 1)``, at least 0, in percent of the step;
- settling time (2 %, 5 %): from which on ``|y - r|`` stays within that share of ``|r - y0|``
  until the step ends; it must stay inside for at least ``min_settled_samples`` samples;
- steady-state error: ``r - mean(y)`` over the step's last ``final_share`` (20 %), given only
  when the response is steady there (the two halves of that stretch agree within 2.5 % of the
  step);
- IAE: ``∫ |r - y| dt`` over the step; RMS tracking error: ``sqrt(mean((r - y)²))``;
- PWM peak: the axis's PWM farthest from neutral during the step, µs; saturated share: the share
  of the step's time the PWM sits at its limits.

Crossing times are interpolated linearly between samples; python-control's ``step_info`` takes
the first sample past the threshold instead, so the two agree within one sample period.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from replay.flightlog import FlightLog, FloatArray, axis_index
from replay.steps import Step, find_steps

#: The numbers of one step, in the order tables and JSON list them.
METRIC_NAMES: tuple[str, ...] = (
    "rise_time_s",
    "delay_s",
    "overshoot_pct",
    "settling_2pct_s",
    "settling_5pct_s",
    "steady_state_error_rad",
    "iae_rad_s",
    "rms_error_rad",
    "pwm_peak_us",
    "pwm_saturated_share",
)


@dataclass(frozen=True)
class StepMetrics:
    """The metrics of one step; ``values[name]`` is None exactly when ``reasons[name]`` says why."""

    step: Step
    values: dict[str, float | None]
    reasons: dict[str, str] = field(default_factory=dict)

    @property
    def reason(self) -> str | None:
        """Every distinct reason, joined with "; ", or None when every metric was computed."""
        distinct = list(dict.fromkeys(self.reasons.values()))
        return "; ".join(distinct) if distinct else None


@dataclass(frozen=True)
class Thresholds:
    """When a metric is refused rather than guessed."""

    min_samples: int = 10
    min_rise_samples: float = 2.0  # a 10–90 % rise shorter than this many periods is unresolved
    min_settled_samples: int = 5
    final_share: float = 0.2
    steady_tolerance: float = 0.025
    pwm_limit_margin_us: float = 0.5


def _first_crossing(t: FloatArray, s: FloatArray, level: float) -> float | None:
    above = np.nonzero(s >= level)[0]
    if above.size == 0:
        return None
    k = int(above[0])
    if k == 0 or not np.isfinite(s[k - 1]):
        return float(t[k])
    frac = (level - s[k - 1]) / (s[k] - s[k - 1])
    return float(t[k - 1] + frac * (t[k] - t[k - 1]))


def _settling(t: FloatArray, err_norm: FloatArray, band: float, min_inside: int) -> float | str:
    """The settling time, or the reason there is none."""
    outside = np.nonzero(err_norm > band)[0]
    pct = f"{band * 100:g} %"
    if outside.size == 0:
        return float(t[0])
    last = int(outside[-1])
    inside = t.size - 1 - last
    if inside == 0:
        return f"not settled within {pct} of the reference when the step ended"
    if inside < min_inside:
        return f"step too short: inside the {pct} band for only its last {inside} samples"
    # Interpolate where the error crossed back into the band.
    e0, e1 = err_norm[last], err_norm[last + 1]
    frac = (e0 - band) / (e0 - e1) if e0 != e1 else 1.0
    return float(t[last] + frac * (t[last + 1] - t[last]))


def response_metrics(
    t: FloatArray,
    y: FloatArray,
    reference: float,
    y0: float,
    *,
    period_s: float | None = None,
    thresholds: Thresholds = Thresholds(),
) -> tuple[dict[str, float | None], dict[str, str]]:
    """Angle metrics of one response ``y(t)`` (t from the step's start) to a step to ``reference``.

    Returns ``(values, reasons)`` for the angle metrics of :data:`METRIC_NAMES` (not the PWM ones).
    """
    th = thresholds
    names = METRIC_NAMES[:8]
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
        settled = _settling(t, np.abs(err / size), band, th.min_settled_samples)
        if isinstance(settled, str):
            reasons[name] = settled
        else:
            values[name] = settled

    peak_k = int(np.argmax(s))
    tail_from = t[0] + (1 - th.final_share) * (t[-1] - t[0])
    if values["settling_5pct_s"] is None and t[peak_k] >= tail_from and s[peak_k] < 1:
        reasons["overshoot_pct"] = "step too short: the response was still rising when it ended"
    else:
        values["overshoot_pct"] = max(0.0, 100.0 * (float(s[peak_k]) - 1.0))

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


def _pwm_metrics(
    log: FlightLog, step: Step, th: Thresholds
) -> tuple[dict[str, float | None], dict[str, str]]:
    i = axis_index(step.axis)
    pwm = log.pwm_us[step.i_start : step.i_end, i]
    t = log.t_s[step.i_start : step.i_end]
    ok = np.isfinite(pwm)
    names = ("pwm_peak_us", "pwm_saturated_share")
    if not ok.any():
        return dict.fromkeys(names), dict.fromkeys(names, f"no {step.axis} PWM in the log")
    neutral = log.pwm_neutral_us[i]
    p = pwm[ok]
    peak = float(p[int(np.argmax(np.abs(p - neutral)))])
    lo, hi = log.pwm_limits_us
    sat = (pwm <= lo + th.pwm_limit_margin_us) | (pwm >= hi - th.pwm_limit_margin_us)
    # Each sample stands for the time until the next one (the last for one median period).
    dt = np.diff(t, append=t[-1] + (np.median(np.diff(t)) if t.size > 1 else 1.0))
    share = float(np.sum(dt[sat & ok]) / np.sum(dt[ok]))
    return {"pwm_peak_us": peak, "pwm_saturated_share": share}, {}


def step_metrics(log: FlightLog, step: Step, thresholds: Thresholds = Thresholds()) -> StepMetrics:
    """Every metric of ``step`` in ``log``; where one cannot be computed, the reason."""
    i = axis_index(step.axis)
    t = log.t_s[step.i_start : step.i_end] - step.start_s
    y = log.angle_rad[step.i_start : step.i_end, i]
    gap = log.in_gap(step.start_s, step.end_s)
    if gap is not None:
        why = f"link gap of {gap.duration_s:.3g} s at t = {gap.start_s:.3f} s"
        values: dict[str, float | None] = dict.fromkeys(METRIC_NAMES[:8])
        reasons = dict.fromkeys(METRIC_NAMES[:8], why)
    else:
        before = log.angle_rad[max(0, step.i_start - 4) : step.i_start + 1, i]
        y0 = float(np.nanmedian(before)) if np.isfinite(before).any() else float("nan")
        values, reasons = response_metrics(
            t,
            y,
            step.final_rad,
            y0,
            period_s=log.sample_period_s if log.sample_period_s > 0 else None,
            thresholds=thresholds,
        )
    pwm_values, pwm_reasons = _pwm_metrics(log, step, thresholds)
    return StepMetrics(step, {**values, **pwm_values}, {**reasons, **pwm_reasons})


def analyze(
    log: FlightLog, axis: str = "roll", thresholds: Thresholds = Thresholds()
) -> list[StepMetrics]:
    """Find the steps of ``axis`` and compute their metrics."""
    return [step_metrics(log, s, thresholds) for s in find_steps(log, axis)]


@dataclass(frozen=True)
class Summary:
    """Mean and sample standard deviation of one metric over the steps that have it."""

    mean: float | None
    std: float | None
    count: int


def summarize(metrics: Iterable[StepMetrics]) -> dict[str, Summary]:
    """Per metric, mean ± std over repeated steps (std needs two or more)."""
    rows: Sequence[StepMetrics] = list(metrics)
    out: dict[str, Summary] = {}
    for name in METRIC_NAMES:
        vals = np.array([m.values[name] for m in rows if m.values.get(name) is not None])
        if vals.size == 0:
            out[name] = Summary(None, None, 0)
        else:
            std = float(np.std(vals, ddof=1)) if vals.size > 1 else None
            out[name] = Summary(float(np.mean(vals)), std, int(vals.size))
    return out
