"""From a log to a model, per axis: segments -> signals -> frequency response -> fit -> VAF."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from replay.flightlog import FlightLog, FloatArray, axis_index
from replay.sysid.errors import SysidError
from replay.sysid.fit import ModelFit, fit_response
from replay.sysid.model import simulate
from replay.sysid.response import (
    FrequencyResponse,
    SegmentSpectra,
    check_excitation,
    combine,
    segment_spectra,
    window_samples,
)
from replay.sysid.segments import Segment, check_length, find_segments, window_segment
from replay.sysid.signals import PwmMap, SegmentSignals, input_samples, pwm_map_of, segment_signals

#: Bootstrap resamples over segments (used with at least BOOTSTRAP_MIN_SEGMENTS segments).
BOOTSTRAP_RESAMPLES = 20
BOOTSTRAP_MIN_SEGMENTS = 3


@dataclass(frozen=True)
class TimeCheck:
    """The fitted model driven by the logged input against the measured rate, one segment."""

    segment: str
    t_s: FloatArray
    measured: FloatArray
    simulated: FloatArray
    vaf_pct: float


@dataclass(frozen=True)
class AxisIdentification:
    """Everything identified on one axis."""

    axis: str
    input_kind: str
    input_source: str
    segments: tuple[Segment, ...]
    response: FrequencyResponse
    fit: ModelFit
    checks: tuple[TimeCheck, ...]
    period_s: float
    notes: tuple[str, ...] = ()

    @property
    def vaf_pct(self) -> float:
        """Variance accounted for over all segments together."""
        y = np.concatenate([c.measured for c in self.checks])
        e = np.concatenate([c.measured - c.simulated for c in self.checks])
        return _vaf(y, e)


def _vaf(y: FloatArray, err: FloatArray) -> float:
    var = float(np.var(y))
    return float("nan") if var <= 0 else 100.0 * (1.0 - float(np.var(err)) / var)


def time_check(fit: ModelFit, sig: SegmentSignals) -> TimeCheck:
    """Simulate the fitted model on the segment's input; the trim input and the initial output
    the model cannot know are fitted as two linear terms (least squares), then VAF %."""
    y_u, y_b = simulate(fit.kind, fit.params, sig.t_s, sig.u)
    cols = [y_b, np.ones_like(y_u)] if fit.kind == "torque" else [y_b]
    a = np.column_stack(cols)
    coef, *_ = np.linalg.lstsq(a, sig.y - y_u, rcond=None)
    sim = y_u + a @ coef
    return TimeCheck(sig.segment.label, sig.t_s, sig.y, sim, _vaf(sig.y, sig.y - sim))


def _bootstrap(
    fit: ModelFit, spectra: Sequence[SegmentSpectra], period_s: float, seed: int = 0
) -> tuple[float, float, float] | None:
    """Standard deviations of the estimates over resamples (with replacement) of the segments."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(BOOTSTRAP_RESAMPLES):
        pick = [spectra[i] for i in rng.integers(0, len(spectra), len(spectra))]
        try:
            out.append(fit_response(fit.kind, combine(pick), period_s, fit.params).params)
        except SysidError:
            continue
    if len(out) < BOOTSTRAP_RESAMPLES // 2:
        return None
    sd = np.std(np.array(out), axis=0, ddof=1)
    return float(sd[0]), float(sd[1]), float(sd[2])


def identify(
    log: FlightLog,
    axis: str,
    *,
    segment: int | None = None,
    window: tuple[float, float] | None = None,
    input_kind: str = "auto",
    pwm_map: PwmMap | None = None,
    pwm_channels: tuple[int, int, int] = (1, 2, 3),
) -> AxisIdentification:
    """Identify ``axis`` of ``log``.

    Segments: the card's chirp, 3-2-1-1 and doublet maneuvers on the axis (``segment`` picks one
    by its index in the card), or ``window = (t0, t1)`` on the log's time axis. Input
    ``"torque"`` (servo PWM through the PWM map: the log's, else ``pwm_map``), ``"rate"`` (the
    target rate of a rate-controlled autopilot) or ``"auto"`` (torque when a PWM map and PWM
    exist, else rate). Raises :class:`SysidError` with the reason when it cannot.
    """
    i = axis_index(axis)
    notes: list[str] = []
    if window is not None:
        segs = [window_segment(log, axis, window[0], window[1])]
    else:
        segs = find_segments(log, axis)
        if segment is not None:
            segs = [s for s in segs if s.index == segment]
            if not segs:
                raise SysidError(
                    f"{log.path}: no identification segment {axis}[{segment}] "
                    "(chirp, 3-2-1-1 or doublet) in the log"
                )
        if not segs:
            raise SysidError(
                f"{log.path}: no identification segment (chirp, 3-2-1-1 or doublet) on {axis}; "
                "fly one (configs/cards/sysid.toml) or give a time window"
            )
    for s in segs:
        check_length(s)
    pmap = pwm_map_of(log, pwm_map)
    kind = input_kind
    if kind == "auto":
        has_pwm = bool(np.isfinite(log.pwm_us[:, i]).any() or log.has(log.expected_pwm_us, axis))
        kind = "torque" if pmap is not None and has_pwm else "rate"
    inputs = input_samples(log, axis, kind, pmap, pwm_channels)
    pieces = []
    for s in segs:
        if log.in_gap(s.start_s, s.end_s) is not None and len(segs) > 1:
            notes.append(f"{s.label}: a link gap lies inside it, left out")
            continue  # the others still identify; with one segment, segment_signals refuses
        pieces.append(segment_signals(log, s, inputs, kind))
    if not pieces:
        raise SysidError(f"{log.path}: every {axis} segment has a link gap inside it")
    for p in pieces:
        check_excitation(p)
    n = window_samples(pieces)
    spectra = segment_spectra(pieces, n)
    fr = combine(spectra)
    skipped = [p.segment.label for p in pieces if p.segment.label not in fr.segments_used]
    if skipped:
        notes.append(f"shorter than the {fr.window_s:.2f} s window, left out: {', '.join(skipped)}")
    fit = fit_response(kind, fr, pieces[0].period_s)
    if len(spectra) >= BOOTSTRAP_MIN_SEGMENTS:
        sd = _bootstrap(fit, spectra, pieces[0].period_s)
        if sd is not None:
            how = f"bootstrap over {len(spectra)} segments"
            fit = dataclasses.replace(fit, std=sd, uncertainty=how)
    checks = tuple(time_check(fit, p) for p in pieces)
    return AxisIdentification(
        axis, kind, pieces[0].input_source, tuple(segs), fr, fit, checks, pieces[0].period_s,
        tuple(notes),
    )  # fmt: skip
