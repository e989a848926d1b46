"""Figure 9 for the terminal: replay's three panels and per-step numbers of one log, in the
console's units (degrees), small enough to pickle to the UI and draw at 20 Hz.

Nothing is re-derived here: the columns are :func:`replay.figures.figure9_columns` (what the
PNG/SVG/CSV show), the steps :func:`replay.steps.find_steps` and the numbers
:func:`replay.metrics.analyze`, the same calls ``coaxgcs replay`` makes; this module only
converts radians to degrees, thins the rows and names the run's outcome.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from coaxgcs.console.state import Figure9Panels, StepRow
from coaxgcs.console.telemetry import FloatArray

if TYPE_CHECKING:  # replay's analysis is imported where it runs (the UI draws without it)
    from replay.flightlog import FlightLog
    from replay.metrics import StepMetrics

#: Rows kept per series (a 200-column terminal draws about 390 dot columns).
MAX_POINTS = 400

_DEG = 180.0 / math.pi


def _empty() -> FloatArray:
    return np.zeros((0, 2))


def thin_rows(rows: FloatArray, max_points: int = MAX_POINTS) -> FloatArray:
    """Every k-th row so that at most about ``max_points`` remain (first and last kept)."""
    n = len(rows)
    if n <= max_points:
        return rows
    idx = np.unique(np.linspace(0, n - 1, max_points).round().astype(int))
    return rows[idx]


def figure9_panels(log: FlightLog, axis: str = "roll") -> Figure9Panels:
    """The panels of ``log`` as :func:`replay.figures.figure9_columns` gives them, in deg."""
    from replay.figures import figure9_columns
    from replay.steps import find_steps

    cols = figure9_columns(log, axis)
    t = cols["t_s"]

    def rows(name: str, scale: float = 1.0) -> FloatArray:
        v = cols[name] * scale
        if not np.isfinite(v).any():
            return _empty()
        return thin_rows(np.column_stack([t, v]))

    _, ref_name = log.step_reference(axis)
    _, rate_name = log.expected_rate(axis)
    finite_t = t[np.isfinite(t)]
    aborts = tuple((float(at), why) for at, why in log.aborts)
    # The time axis covers the abort even when the telemetry stopped just before it.
    ends = [*finite_t[-1:].tolist(), *(at for at, _ in aborts)]
    return Figure9Panels(
        axis=axis,
        time_axis=log.time_axis,
        angle_deg=rows(f"{axis}_rad", _DEG),
        reference_deg=rows(f"{axis}_reference_rad", _DEG),
        reference_name=ref_name,
        rate_deg_s=rows(f"{axis}_rate_rad_s", _DEG),
        expected_rate_deg_s=rows(f"{axis}_expected_rate_rad_s", _DEG),
        expected_rate_name=rate_name,
        pwm_us=rows(f"{axis}_pwm_us"),
        expected_pwm_us=rows(f"{axis}_expected_pwm_us"),
        step_starts_s=tuple(float(s.start_s) for s in find_steps(log, axis)),
        aborts=aborts,
        t0_s=float(finite_t.min()) if finite_t.size else 0.0,
        t1_s=float(max(ends)) if finite_t.size > 1 else 1.0,
    )


def metric_rows(metrics: list[StepMetrics]) -> tuple[StepRow, ...]:
    """replay's per-step metrics as the console's rows (degrees; None where replay gives a
    reason instead of a number)."""

    def val(m: StepMetrics, name: str, scale: float = 1.0) -> float | None:
        v = m.values.get(name)
        return None if v is None or not math.isfinite(v) else v * scale

    return tuple(
        StepRow(
            label=f"{m.step.axis}[{k}] step",
            start_s=float(m.step.start_s),
            size_deg=float(m.step.size_rad) * _DEG,
            rise_time_s=val(m, "rise_time_s"),
            overshoot_pct=val(m, "overshoot_pct"),
            settling_5pct_s=val(m, "settling_5pct_s"),
            steady_state_error_deg=val(m, "steady_state_error_rad", _DEG),
            rms_error_deg=val(m, "rms_error_rad", _DEG),
            note=m.reason or "",
        )
        for k, m in enumerate(metrics)
    )
