"""Per-step metrics of the steps in a flight log, with a reason wherever a number cannot be given.

The angle metrics (rise time, delay, overshoot, 2 % and 5 % settling, steady-state error, IAE,
RMS error) are :func:`controller.metrics.response_metrics`: the same definitions ``coaxgcs sim``
and the console use (see :mod:`controller.metrics`). This module adds what only a log has: the
steps found in it (:mod:`replay.steps`), link gaps (a step with a gap gets no angle metric) and
the PWM metrics: the axis's PWM farthest from neutral during the step, µs, and the share of the
step's time the PWM sits at its limits.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from controller.metrics import (
    DEFAULT_THRESHOLDS,
    RESPONSE_METRIC_NAMES,
    Thresholds,
    response_metrics,
)
from replay.flightlog import FlightLog, axis_index
from replay.steps import Step, find_steps

__all__ = [
    "METRIC_NAMES",
    "StepMetrics",
    "Summary",
    "Thresholds",
    "analyze",
    "response_metrics",
    "step_metrics",
    "summarize",
]

#: The numbers of one step, in the order tables and JSON list them.
METRIC_NAMES: tuple[str, ...] = (*RESPONSE_METRIC_NAMES, "pwm_peak_us", "pwm_saturated_share")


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


def step_metrics(
    log: FlightLog, step: Step, thresholds: Thresholds = DEFAULT_THRESHOLDS
) -> StepMetrics:
    """Every metric of ``step`` in ``log``; where one cannot be computed, the reason."""
    i = axis_index(step.axis)
    t = log.t_s[step.i_start : step.i_end] - step.start_s
    y = log.angle_rad[step.i_start : step.i_end, i]
    gap = log.in_gap(step.start_s, step.end_s)
    if gap is not None:
        why = f"link gap of {gap.duration_s:.3g} s at t = {gap.start_s:.3f} s"
        values: dict[str, float | None] = dict.fromkeys(RESPONSE_METRIC_NAMES)
        reasons = dict.fromkeys(RESPONSE_METRIC_NAMES, why)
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
    log: FlightLog, axis: str = "roll", thresholds: Thresholds = DEFAULT_THRESHOLDS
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
