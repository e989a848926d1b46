"""What a flight test ended with: its outcome, checks and per-step response figures.

:func:`step_results` turns a run's attitude samples into one :class:`StepResult` per step
maneuver with replay's step metrics (the same definitions as ``coaxgcs sim`` and ``replay``);
:func:`format_steps` is the terminal's table of them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from coaxgcs.session.card import AXES
from coaxgcs.session.machine import Session
from controller.angles import wrap_pi_array

#: The window at a step's end over which its final error is averaged (s).
FINAL_WINDOW_S = 0.5


@dataclass(frozen=True)
class StepResult:
    """One step maneuver's response, computed with :func:`replay.metrics.response_metrics`."""

    label: str
    start_s: float
    size_rad: float
    values: Mapping[str, float | None]
    reasons: Mapping[str, str]
    #: Mean of reference - angle over the step's last ``FINAL_WINDOW_S`` (NaN: no samples).
    #: Defined even while gusts keep the response from a strict steady state.
    final_error_rad: float = math.nan


@dataclass
class FlightResult:
    """What a flight test ended with."""

    outcome: str
    reason: str
    checks: list[tuple[str, bool, str]]
    steps: list[StepResult] = field(default_factory=list)
    counters: dict[str, int] = field(default_factory=dict)
    #: What the vehicle confirmed of its safe state ("" when nothing was armed).
    safe_state: str = ""
    #: The vehicle confirmed HOLD (and disarm, when asked) from its own reports.
    safe_confirmed: bool = True


def step_results(session: Session, samples: np.ndarray) -> list[StepResult]:
    """Per step maneuver: rise, overshoot, settling, steady error (replay's metrics).

    ``samples`` rows are ``(run_time_s, roll, pitch, yaw)``; a step cut short by an abort
    still gets its row, with the reasons replay gives for what it cannot compute.
    """
    from replay.metrics import response_metrics

    out: list[StepResult] = []
    t = samples[:, 0]
    # The card's yaw is relative to the heading at arming (Session.reference_rad): so is the
    # measured yaw here, unwrapped about it.
    samples = np.array(samples, dtype=float)
    samples[:, 3] = wrap_pi_array(samples[:, 3] - session.heading_rad)
    for m in session.sequence.maneuvers:
        if m.kind != "step":
            continue
        k = 1 + AXES.index(m.axis)
        inside = (t >= m.start_s) & (t < m.end_s)
        before = (t < m.start_s) & (t >= m.start_s - 0.2)
        y0 = float(np.mean(samples[before, k])) if before.any() else m.from_rad
        values, reasons = response_metrics(t[inside] - m.start_s, samples[inside, k], m.to_rad, y0)
        final = inside & (t >= m.end_s - FINAL_WINDOW_S)
        err = float(np.mean(m.to_rad - samples[final, k])) if final.any() else math.nan
        out.append(StepResult(m.label, m.start_s, m.to_rad - m.from_rad, values, reasons, err))
    return out


def format_steps(steps: list[StepResult]) -> str:
    """The per-step table for the terminal."""
    head = (
        f"{'step':<14} {'start_s':>7} {'size_deg':>8} {'rise_s':>7} {'overshoot_%':>11} "
        f"{'settle5_s':>9} {'ss_err_deg':>10} {'rms_deg':>8} {'end_err_deg':>11}"
    )
    lines = [head]

    def cell(v: float | None, width: int, scale: float = 1.0) -> str:
        return f"{'-':>{width}}" if v is None else f"{v * scale:>{width}.2f}"

    deg = 180.0 / math.pi
    for r in steps:
        v = r.values
        lines.append(
            f"{r.label:<14} {r.start_s:>7.2f} {r.size_rad * deg:>8.2f} "
            f"{cell(v.get('rise_time_s'), 7)} {cell(v.get('overshoot_pct'), 11)} "
            f"{cell(v.get('settling_5pct_s'), 9)} "
            f"{cell(v.get('steady_state_error_rad'), 10, deg)} "
            f"{cell(v.get('rms_error_rad'), 8, deg)} "
            f"{cell(r.final_error_rad if math.isfinite(r.final_error_rad) else None, 11, deg)}"
        )
        for name, why in sorted(r.reasons.items()):
            if name in (
                "rise_time_s",
                "overshoot_pct",
                "settling_5pct_s",
                "steady_state_error_rad",
            ):
                lines.append(f"{'':<14}   {name}: {why}")
    return "\n".join(lines)
