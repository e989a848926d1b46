"""The card's limits in flight: what in one ATTITUDE sample ends the run, and what keeps the
vehicle from counting as settled before the maneuvers begin.

Pure functions of the sample, the reference and the card; the session turns a non-empty answer
into an abort with that answer as its reason.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from coaxgcs.session.card import AXES, StepCard
from coaxgcs.session.events import AttitudeSample
from controller.angles import wrap_pi


def limit_exceeded(
    card: StepCard, sample: AttitudeSample, reference_rad: np.ndarray, moving: Sequence[int]
) -> str:
    """The first of the card's abort limits ``sample`` breaks ("" when none): finite
    telemetry, roll, pitch, rate, and the tracking error of the axes the card moves."""
    lim = card.limits
    roll, pitch = (math.degrees(float(a)) for a in sample.angles_rad[:2])
    if not all(math.isfinite(float(v)) for v in (*sample.angles_rad, *sample.rates_rad_s)):
        return "limit: telemetry not finite"
    if abs(roll) > lim.max_abs_roll_deg:
        return f"limit: |roll| {abs(roll):.1f} deg > {lim.max_abs_roll_deg:g} deg"
    if abs(pitch) > lim.max_abs_pitch_deg:
        return f"limit: |pitch| {abs(pitch):.1f} deg > {lim.max_abs_pitch_deg:g} deg"
    rate = float(np.degrees(np.max(np.abs(sample.rates_rad_s))))
    if rate > lim.max_abs_rate_deg_s:
        return f"limit: |rate| {rate:.1f} deg/s > {lim.max_abs_rate_deg_s:g} deg/s"
    for k in moving:
        # wrapped: a yaw of -179° against a reference of 179° is 2° off, not 358°
        err = math.degrees(abs(wrap_pi(float(sample.angles_rad[k] - reference_rad[k]))))
        if err > lim.max_tracking_error_deg:
            return (
                f"limit: {AXES[k]} tracking error {err:.1f} deg > "
                f"{lim.max_tracking_error_deg:g} deg"
            )
    return ""


def unsettled(card: StepCard, sample: AttitudeSample | None, t: float) -> str:
    """Why the vehicle has not settled level at run time ``t`` ("" when it has)."""
    if sample is None:
        return "did not settle: no telemetry"
    tol = card.settle_tolerance_deg
    for k in (0, 1):
        err = math.degrees(abs(float(sample.angles_rad[k])))
        if err > tol:
            return f"did not settle: {AXES[k]} {err:.1f} deg from level at {t:.2f} s"
    return ""
