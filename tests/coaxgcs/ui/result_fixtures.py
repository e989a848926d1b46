"""Fixed data of a card that has ended, for the card-result snapshots and pilot tests: the
short roll-step card's view with its per-step numbers, files and Figure 9 panels (built by
hand, so the screens render the same every time: no clock, no SITL, no log)."""

from __future__ import annotations

import dataclasses

import numpy as np

from coaxgcs.console.state import Figure9Panels, Snapshot, StepRow
from tests.coaxgcs.ui.fixtures import flying_snapshot

LOG = "logs/short-roll-step-20261212-120000.mcap"
STEM = "logs/short-roll-step-20261212-120000_figure9_roll"
STEPS = (
    StepRow("roll[0] step", 0.5, 8.0, 0.21, 4.3, 0.42, 0.05, 1.93),
    StepRow("roll[1] step", 2.0, -8.0, 0.23, 12.7, 0.61, -0.08, 2.07),
)


def _panels(aborted_at: float | None = None) -> Figure9Panels:
    t = np.arange(0.0, 3.5 if aborted_at is None else aborted_at, 0.01)
    ref = np.where((t >= 0.5) & (t < 2.0), 8.0, 0.0)
    since = np.where(t >= 2.0, t - 2.0, np.where(t >= 0.5, t - 0.5, 10.0))
    level = np.where((t >= 0.5) & (t < 2.0), 0.0, 8.0)
    roll = ref + (level - ref) * np.exp(-since / 0.12) * np.cos(7.0 * since)
    roll = np.where(t < 0.5, 0.0, roll)
    rate = np.gradient(roll, t)
    pwm = 1540 + 3.0 * (ref - roll) + 0.5 * rate

    def rows(v: np.ndarray) -> np.ndarray:
        return np.column_stack([t, v])

    return Figure9Panels(
        axis="roll",
        time_axis="card time",
        angle_deg=rows(roll),
        reference_deg=rows(ref),
        reference_name="reference",
        rate_deg_s=rows(rate),
        expected_rate_deg_s=rows(0.9 * rate),
        expected_rate_name="MPC predicted rate",
        pwm_us=rows(pwm),
        expected_pwm_us=rows(pwm - 2.0),
        step_starts_s=(0.5, 2.0),
        aborts=() if aborted_at is None else ((aborted_at, "operator abort (Ctrl+X)"),),
        t0_s=0.0,
        t1_s=float(t[-1]) if aborted_at is None else aborted_at,
    )


def result_snapshot(aborted: bool = False) -> Snapshot:
    """The short roll-step card after its end (or its abort at 2.4 s), disarmed."""
    snap = flying_snapshot()
    card = snap.card
    view = dataclasses.replace(
        card,
        phase="done",
        run_time_s=2.4 if aborted else card.end_s,
        outcome="aborted" if aborted else "completed",
        reason="operator abort (Ctrl+X)" if aborted else "all maneuvers flown",
        steps=STEPS[:1] if aborted else STEPS,
        marks=("start roll[1] step", "end roll[1] step"),
        figure_paths=tuple(f"{STEM}.{ext}" for ext in ("png", "svg", "csv")),
        maneuvers=(" 0.5- 2.0 +0.0→+8.0° roll step", " 2.0- 3.5 +8.0→+0.0° roll step"),
        figure9=_panels(2.4 if aborted else None),
    )
    vehicle = dataclasses.replace(snap.vehicle, armed=False, mode="HOLD")
    return dataclasses.replace(snap, card=view, vehicle=vehicle)
