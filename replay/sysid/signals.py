"""The applied input and the measured body rate of one segment, on one uniform time grid.

Input, per axis:

- ``torque``: the servo PWM the vehicle reported (SERVO_OUTPUT_RAW, on its own time stamps)
  through the output map ``torque = (pwm - neutral) / us_per_Nm``, whose values come from the
  log's parameter snapshot (``PWM_NEUTRAL_i``, ``PWM_US_NM_i``) when it has one, else from the
  airframe the caller passes. Without a servo stream, the ground station's expected PWM.
- ``rate``: the vehicle's target body rate (a rate-controlled autopilot's inner-loop command).

Timing matters to a few milliseconds here (the delay is one of the estimates). The PWM is a
staircase that changes at the controller's instants, which the log does not hold; each reported
sample is the value at its own time stamp. The staircase is rebuilt on a 1 ms grid by nearest
sample (so a change is placed midway between the last sample before it and the first after
it: within half a telemetry period of the truth, unbiased when telemetry is faster than
control) and then averaged over each rate sample's period, centred on it. That average is a
zero-phase filter, ``sinc(f Ts)``, which the fitted model includes
(:func:`replay.sysid.model.response`), so it shifts no phase.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from replay.flightlog import FlightLog, FloatArray, axis_index
from replay.sysid.errors import SysidError
from replay.sysid.segments import Segment

#: Resolution of the rebuilt input staircase.
FINE_STEP_S = 0.001
SERVO_TOPIC = "/vehicle/servo_output"
_PARAM_KEY = "coaxgcs.params"


@dataclass(frozen=True)
class PwmMap:
    """The output map of a vehicle: ``pwm = neutral + us_per_Nm * torque`` per axis."""

    neutral_us: tuple[float, float, float]
    us_per_Nm: tuple[float, float, float]
    source: str = "airframe"


@dataclass(frozen=True)
class SegmentSignals:
    """Input and output of one segment on the uniform grid ``t_s`` (period ``period_s``)."""

    segment: Segment
    t_s: FloatArray
    u: FloatArray
    y: FloatArray
    period_s: float
    input_kind: str  # "torque" (N·m) or "rate" (rad/s)
    input_source: str


def pwm_map_of(log: FlightLog, fallback: PwmMap | None) -> PwmMap | None:
    """The log's own PWM map (from its parameter snapshot), else ``fallback``."""
    params = log.metadata.get(_PARAM_KEY, {})
    try:
        neutral = tuple(float(params[f"PWM_NEUTRAL_{i}"]) for i in (1, 2, 3))
        slope = tuple(float(params[f"PWM_US_NM_{i}"]) for i in (1, 2, 3))
    except (KeyError, ValueError):
        return fallback
    if not all(np.isfinite(slope)) or any(s == 0 for s in slope):
        return fallback
    return PwmMap(
        (neutral[0], neutral[1], neutral[2]), (slope[0], slope[1], slope[2]), "log parameters"
    )


def _pwm_samples(
    log: FlightLog, axis: str, channels: tuple[int, int, int]
) -> tuple[FloatArray, FloatArray, str]:
    i = axis_index(axis)
    servo = log.streams.get(SERVO_TOPIC)
    column = servo.columns.get(f"servo{channels[i]}_us") if servo is not None else None
    if servo is not None and column is not None and np.isfinite(column).any():
        ok = np.isfinite(column) & (column > 0)
        return servo.t_s[ok], column[ok], f"servo output {channels[i]}"
    if log.has(log.pwm_us, axis):
        ok = np.isfinite(log.pwm_us[:, i])
        return log.t_s[ok], log.pwm_us[ok, i], "PWM column"
    if log.has(log.expected_pwm_us, axis):
        ok = np.isfinite(log.expected_pwm_us[:, i])
        return log.t_s[ok], log.expected_pwm_us[ok, i], "expected PWM"
    raise SysidError(f"{log.path}: no servo PWM for {axis} in the log (needed for a torque input)")


def input_samples(
    log: FlightLog,
    axis: str,
    kind: str,
    pwm_map: PwmMap | None,
    channels: tuple[int, int, int] = (1, 2, 3),
) -> tuple[FloatArray, FloatArray, str]:
    """The input's samples ``(t_s, value, where from)`` over the whole log."""
    i = axis_index(axis)
    if kind == "rate":
        col = log.target_rate_rad_s[:, i]
        ok = np.isfinite(col)
        if not ok.any():
            raise SysidError(f"{log.path}: no target rate for {axis} (needed for a rate input)")
        return log.t_s[ok], col[ok], "vehicle target rate"
    if kind != "torque":
        raise SysidError(f"input {kind!r}: expected torque or rate")
    if pwm_map is None:
        raise SysidError(f"{log.path}: no PWM map (log parameters or airframe) for a torque input")
    t, pwm, where = _pwm_samples(log, axis, channels)
    torque = (pwm - pwm_map.neutral_us[i]) / pwm_map.us_per_Nm[i]
    return t, torque, f"{where} through the PWM map ({pwm_map.source})"


def box_average(
    t_src: FloatArray, v_src: FloatArray, t_dst: FloatArray, period_s: float
) -> FloatArray:
    """Nearest-sample staircase of ``v_src`` averaged over ``[t - T/2, t + T/2)`` at ``t_dst``."""
    half = 0.5 * period_s
    fine = np.arange(t_dst[0] - half, t_dst[-1] + half + FINE_STEP_S, FINE_STEP_S)
    mid = 0.5 * (t_src[1:] + t_src[:-1])
    idx = np.searchsorted(mid, fine)  # nearest source sample of each fine instant
    stairs = v_src[idx]
    csum = np.concatenate(([0.0], np.cumsum(stairs)))
    lo = np.clip(np.round((t_dst - half - fine[0]) / FINE_STEP_S).astype(int), 0, fine.size)
    hi = np.clip(np.round((t_dst + half - fine[0]) / FINE_STEP_S).astype(int), 0, fine.size)
    hi = np.maximum(hi, lo + 1)
    return np.asarray((csum[hi] - csum[lo]) / (hi - lo), dtype=float)


def segment_signals(
    log: FlightLog,
    seg: Segment,
    inputs: tuple[FloatArray, FloatArray, str],
    input_kind: str,
) -> SegmentSignals:
    """The segment's input (box-averaged staircase) and body rate on the attitude time grid."""
    if log.in_gap(seg.start_s, seg.end_s) is not None:
        raise SysidError(f"{seg.label}: a link gap lies inside the segment")
    period = float(log.sample_period_s)
    if not (np.isfinite(period) and period > 0):
        raise SysidError(f"{log.path}: no attitude sample period")
    i = axis_index(seg.axis)
    inside = (log.t_s >= seg.start_s) & (log.t_s <= seg.end_s)
    t_att = log.t_s[inside]
    if t_att.size < 16:
        raise SysidError(f"{seg.label}: only {t_att.size} attitude samples")
    n = int(np.floor((t_att[-1] - t_att[0]) / period + 1e-6)) + 1
    t = t_att[0] + period * np.arange(n)
    rate = log.rate_rad_s[:, i]
    ok = np.isfinite(rate)
    y = np.interp(t, log.t_s[ok], rate[ok])
    t_in, v_in, where = inputs
    if t_in.size < 2 or t_in[0] > t[0] or t_in[-1] < t[-1]:
        raise SysidError(f"{seg.label}: the input ({where}) does not cover the segment")
    u = box_average(t_in, v_in, t, period)
    return SegmentSignals(seg, t, u, y, period, input_kind, where)
