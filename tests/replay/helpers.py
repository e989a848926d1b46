"""Synthetic flights for the replay tests: a second-order roll loop answering reference steps."""

from __future__ import annotations

import numpy as np
from scipy import signal

from replay.flightlog import FlightLog, FloatArray, StepMarker, build

WN_RAD_S = 8.0
ZETA = 0.5


def second_order(t: FloatArray, wn: float = WN_RAD_S, zeta: float = ZETA) -> FloatArray:
    """Unit step response of wn² / (s² + 2 zeta wn s + wn²) at the times ``t`` (from 0)."""
    _, y = signal.step(signal.lti([wn**2], [1.0, 2 * zeta * wn, wn**2]), T=t)
    return np.asarray(y, dtype=np.float64)


def roll_flight(
    steps_rad: tuple[float, ...] = (0.1, -0.1, 0.2, 0.0),
    hold_s: float = 3.0,
    rate_hz: float = 100.0,
    lead_s: float = 1.0,
    noise_rad: float = 0.0,
    gain: float = 1.0,
    seed: int = 0,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Times, roll reference, roll, roll rate of a flight holding each step for ``hold_s``.

    The loop is linear, so the response is the sum of the shifted step responses.
    """
    n = round((lead_s + hold_s * len(steps_rad)) * rate_hz)
    t = np.arange(n) / rate_hz
    ref = np.zeros(n)
    roll = np.zeros(n)
    prev = 0.0
    for k, r in enumerate(steps_rad):
        t0 = lead_s + k * hold_s
        on = t >= t0 - 1e-9
        ref[on] = r
        y = np.zeros(n)
        y[on] = second_order(t[on] - t[on][0])
        roll += gain * (r - prev) * y
        prev = r
    rng = np.random.default_rng(seed)
    roll = roll + noise_rad * rng.standard_normal(n)
    rate = np.gradient(roll, t)
    return t, ref, roll, rate


def synthetic_log(
    steps_rad: tuple[float, ...] = (0.1, -0.1, 0.2, 0.0),
    *,
    hold_s: float = 3.0,
    rate_hz: float = 100.0,
    noise_rad: float = 0.0,
    gain: float = 1.0,
    markers: bool = True,
    drop: slice | None = None,
) -> FlightLog:
    """A :class:`FlightLog` of :func:`roll_flight` with PWM = 1540 + 400 * error (clipped)."""
    t, ref, roll, rate = roll_flight(steps_rad, hold_s, rate_hz, noise_rad=noise_rad, gain=gain)
    zeros = np.zeros_like(t)
    ang = np.column_stack([roll, zeros, zeros])
    rates = np.column_stack([rate, zeros, zeros])
    refs = np.column_stack([ref, zeros, zeros])
    pwm1 = np.clip(1540 + 4000 * (ref - roll), 1000, 2000)
    pwm = np.column_stack([pwm1, np.full_like(t, 1540), np.full_like(t, 1540)])
    mk: list[StepMarker] = []
    if markers:
        for k, r in enumerate(steps_rad):
            t0 = 1.0 + k * hold_s
            mk.append(StepMarker(t0, "start", "roll", r))
            mk.append(StepMarker(t0 + hold_s - 0.05, "end", "roll", r))
    keep = np.ones(t.size, bool)
    if drop is not None:
        keep[drop] = False
    return build(
        path="synthetic",
        source="synthetic",
        vehicle_time_s=t[keep] + 100.0,
        angle_rad=ang[keep],
        rate_rad_s=rates[keep],
        reference_rad=refs[keep],
        pwm_us=pwm[keep],
        expected_pwm_us=pwm[keep],
        predicted_rate_rad_s=rates[keep],
        markers=tuple(mk),
    )
