"""Finding the reference steps of one axis in a :class:`~replay.flightlog.FlightLog`.

A step is what a flight-test card commands: the reference (or, in logs without one, the
vehicle's attitude target) holds, changes by at least ``min_step_rad`` within ``rise_s``, then
holds again for at least ``dwell_s`` (:class:`StepDetection`, defaults 2°, 0.3 s, 1 s).
"Holds" means staying within ``band_rad`` of its level. A shaped or ramped target (ArduPilot's
attitude target ramps towards a commanded step) is one step: its ramp is the change between
two holds. A pilot's stick moves the target continuously and never holds, so it gives no
steps, and :func:`no_steps_reason` says so in one line. An attitude target that is the
measured attitude itself (ArduPlane's ``ATT.DesRoll`` in MANUAL) commands nothing and gives no
steps either.

An autopilot's own attitude target (the reference of logs without one, ArduPilot's
``ATT``/``ANG.DesRoll``) is shaped: ArduCopter 4.7 ramps a commanded 10° step over about 0.75 s
(90 % in about 0.5 s, its ``ATC_INPUT_TC`` and acceleration limits), and the ramp eats into the
card's hold (1.5 s of 0° between two steps leaves 0.73 s at the new level). So, when the steps
come from the attitude target, a change may take up to ``shaped_rise_s`` (1 s) and the new
level needs to hold ``shaped_dwell_s`` (0.6 s), unless ``rise_s``/``dwell_s`` ask for more
latitude still. A pilot's stick still never holds within the band, and the logged reference
(a card's sent setpoints) keeps ``rise_s`` and ``dwell_s``.

A step lasts until the reference leaves its new level, a step-end marker or the end of the
log, whichever comes first (a link gap inside a step does not end it: the metrics say why they
cannot be computed). Step-start markers confirm a step within ``marker_tolerance_s``; a marker
that carries ``target_rad`` in a log without references defines a step of its own, from the
angle held before it to the marker's target.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from replay.flightlog import FlightLog, FloatArray, StepMarker, axis_index


@dataclass(frozen=True)
class StepDetection:
    """What counts as a step (see the module docstring)."""

    min_step_rad: float = math.radians(2.0)
    rise_s: float = 0.3
    dwell_s: float = 1.0
    #: How far the reference may wander and still hold (None: a tenth of the minimum step).
    band_rad: float | None = None
    marker_tolerance_s: float = 0.25
    #: For an autopilot's shaped attitude target (module docstring): the rise it may take and
    #: the hold its new level needs, where these are more lenient than rise_s and dwell_s.
    shaped_rise_s: float = 1.0
    shaped_dwell_s: float = 0.6

    def __post_init__(self) -> None:
        for name in (
            "min_step_rad",
            "rise_s",
            "dwell_s",
            "marker_tolerance_s",
            "shaped_rise_s",
            "shaped_dwell_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"step detection: {name} must be finite and > 0, got {value}")
        if self.band_rad is not None and not (math.isfinite(self.band_rad) and self.band_rad > 0):
            raise ValueError(
                f"step detection: band_rad must be finite and > 0, got {self.band_rad}"
            )

    @property
    def band(self) -> float:
        """The hold band actually used."""
        return self.band_rad if self.band_rad is not None else 0.1 * self.min_step_rad

    def for_source(self, source: str) -> StepDetection:
        """The detection for steps found in ``source``: an "attitude target" is shaped
        (module docstring), anything else is taken as given."""
        if source != "attitude target":
            return self
        return dataclasses.replace(
            self,
            rise_s=max(self.rise_s, self.shaped_rise_s),
            dwell_s=min(self.dwell_s, self.shaped_dwell_s),
        )


DEFAULT_DETECTION = StepDetection()


@dataclass(frozen=True)
class Step:
    """One reference step: the samples ``[i_start, i_end)`` of the log, on one axis."""

    axis: str
    start_s: float  # first sample with the reference on its way to the new level
    end_s: float  # last sample of the step
    initial_rad: float  # reference before the step
    final_rad: float  # reference during the step
    i_start: int
    i_end: int  # exclusive
    source: str  # "reference", "attitude target" or "marker"
    marked: bool = False  # a step-start marker confirms it

    @property
    def size_rad(self) -> float:
        """Signed size of the step."""
        return self.final_rad - self.initial_rad

    @property
    def duration_s(self) -> float:
        """Time from the step's start to its last sample."""
        return self.end_s - self.start_s


@dataclass(frozen=True)
class Hold:
    """Samples ``[i0, i1)`` where the reference stays within the band of ``level``."""

    i0: int
    i1: int
    level: float


def holds(t: FloatArray, ref: FloatArray, det: StepDetection) -> list[Hold]:
    """Every stretch of at least ``dwell_s`` where ``ref`` stays within the band, merged where
    they overlap; in time order."""
    n = t.size
    if n < 2:
        return []
    dt = float(np.median(np.diff(t)))
    if not (dt > 0):
        return []
    w = max(2, math.ceil(det.dwell_s / dt) + 1)
    if w > n:
        return []
    # Row k: the window of w samples starting at sample k.
    starts_hold = _window_spread(ref, w) <= 2 * det.band
    # ... and the window must span dwell_s of real time (no gap inside).
    k = np.arange(n - w + 1)
    starts_hold &= (t[k + w - 1] - t[k]) <= det.dwell_s * 1.5 + 2 * dt
    idx = np.nonzero(starts_hold)[0]
    if idx.size == 0:
        return []
    # Each run of consecutive window starts is one hold: from its first window's start to its
    # last window's end (two holds at different levels may touch, never share a window).
    breaks = np.nonzero(np.diff(idx) > 1)[0]
    run_first = np.concatenate(([idx[0]], idx[breaks + 1]))
    run_last = np.concatenate((idx[breaks], [idx[-1]]))
    out: list[Hold] = []
    for i0, last in zip(run_first.tolist(), run_last.tolist(), strict=True):
        i1 = last + w
        level = float(np.median(ref[i0:i1]))
        # Trim the ends that are not within the band of the level (the ramp's tail).
        near = np.nonzero(np.abs(ref[i0:i1] - level) <= det.band)[0]
        if not near.size:
            continue
        hold = Hold(i0 + int(near[0]), i0 + int(near[-1]) + 1, level)
        if out and abs(out[-1].level - level) <= det.band and hold.i0 <= out[-1].i1:
            prev = out.pop()
            hold = Hold(prev.i0, max(prev.i1, hold.i1), prev.level)
        out.append(hold)
    return out


def _at_rest(t: FloatArray, ref: FloatArray, det: StepDetection) -> tuple[np.ndarray, int]:
    """Samples where the reference has stayed within the band over the last ~0.1 s, and
    that window's length in samples."""
    n = t.size
    dt = float(np.median(np.diff(t))) if n > 1 else 1.0
    m = max(2, round(min(0.1, det.rise_s / 3) / dt) + 1) if dt > 0 else 2
    rest = np.zeros(n, dtype=bool)
    if m <= n:
        # Sample i is at rest when the window of m samples ending at it is.
        rest[m - 1 :] = _window_spread(ref, m) <= 2 * det.band
    return rest, m


def _window_spread(ref: FloatArray, w: int) -> FloatArray:
    """``max - min`` of ``ref`` over every window of ``w`` samples (row k starts at sample k;
    ``n - w + 1`` rows); a NaN in a window makes its spread infinite.

    numpy's strided view rather than scipy.ndimage's running filters: importing scipy.ndimage
    cost more than the whole analysis of a small log (issue 13 item 7).
    """
    finite = np.isfinite(ref)
    view = np.lib.stride_tricks.sliding_window_view
    hi = view(np.where(finite, ref, np.inf), w).max(axis=1)
    lo = view(np.where(finite, ref, -np.inf), w).min(axis=1)
    return np.asarray(hi - lo, dtype=np.float64)


def _changes(
    t: FloatArray, ref: FloatArray, det: StepDetection
) -> list[tuple[int, int, Hold, float]]:
    """``(first moving sample, 90 % sample, the hold reached, level before)`` of every change
    into a hold that is a step: from a rest at least ``min_step_rad`` away, 90 % complete
    within ``rise_s`` (a shaped target's slow tail does not count against it)."""
    out: list[tuple[int, int, Hold, float]] = []
    if t.size < 3:
        return out
    rest, m = _at_rest(t, ref, det)
    prev_start = 0
    for hold in holds(t, ref, det):
        # The level before is looked for since the previous hold began (it may be that hold).
        lo_i, prev_start = prev_start, hold.i0
        if hold.i0 <= lo_i:
            continue
        seg = slice(lo_i, hold.i0)
        away = rest[seg] & (np.abs(ref[seg] - hold.level) >= det.min_step_rad)
        cand = np.nonzero(away)[0]
        if cand.size == 0:
            continue
        r = lo_i + int(cand[-1])
        # The level it rested at (a median: the window may end on the change's first sample).
        before = float(np.median(ref[max(0, r - m + 1) : r + 1]))
        size = hold.level - before
        moved = np.nonzero(np.abs(ref[r : hold.i0 + 1] - before) > det.band)[0]
        if moved.size == 0:
            continue
        k = r + int(moved[0])
        done = np.nonzero(np.abs(ref[k : hold.i0 + 1] - hold.level) <= 0.1 * abs(size))[0]
        if done.size == 0:
            continue
        c = k + int(done[0])
        # From the last sample at the old level to the first at 90 %: the change's rise.
        if float(t[c] - t[max(k - 1, 0)]) <= det.rise_s + 1e-9:
            out.append((k, c, hold, before))
    return out


def _markers(log: FlightLog, axis: str, kind: str) -> list[StepMarker]:
    return [m for m in log.markers if m.kind == kind and m.axis in (None, axis)]


def find_steps(
    log: FlightLog,
    axis: str = "roll",
    detection: StepDetection = DEFAULT_DETECTION,
) -> list[Step]:
    """Every reference step of ``axis`` in ``log``, in time order."""
    i = axis_index(axis)
    ref, source = commanded_reference(log, axis)
    det = detection.for_source(source)
    t = log.t_s
    n = t.size
    starts = _markers(log, axis, "start")
    ends = np.array([m.t_s for m in _markers(log, axis, "end")])
    finite = np.isfinite(ref)

    steps: list[Step] = []
    used_markers: set[int] = set()
    for k, _, hold, before in _changes(t, ref, det):
        start = float(t[k])
        end_i = hold.i1
        later_ends = ends[ends > start]
        if later_ends.size:
            end_i = min(end_i, max(k + 1, int(np.searchsorted(t, later_ends[0], side="right"))))
        near = [
            q
            for q, m in enumerate(starts)
            if abs(m.t_s - start) <= det.marker_tolerance_s and q not in used_markers
        ]
        used_markers.update(near[:1])
        steps.append(
            Step(
                axis=axis,
                start_s=start,
                end_s=float(t[end_i - 1]),
                initial_rad=before,
                final_rad=hold.level,
                i_start=int(k),
                i_end=int(end_i),
                source=source,
                marked=bool(near),
            )
        )

    angle = log.angle_rad[:, i]
    # Only a log without references takes its steps from the markers alone.
    marker_starts = [] if finite.any() else starts
    for k, m in enumerate(marker_starts):
        if k in used_markers or m.target_rad is None or n == 0:
            continue
        j = int(np.searchsorted(t, m.t_s, side="left"))
        if j >= n or j == 0:
            continue
        later = [s.t_s for s in starts if s.t_s > m.t_s]
        stop_times = [*later, *ends[ends > m.t_s].tolist()]
        stop_i = int(np.searchsorted(t, min(stop_times), side="right")) if stop_times else n
        end_i = max(stop_i, j + 1)
        before_angle = angle[max(0, j - 5) : j]
        initial = (
            float(np.nanmedian(before_angle)) if np.isfinite(before_angle).any() else float("nan")
        )
        steps.append(
            Step(
                axis=axis,
                start_s=float(t[j]),
                end_s=float(t[end_i - 1]),
                initial_rad=initial,
                final_rad=float(m.target_rad),
                i_start=j,
                i_end=end_i,
                source="marker",
                marked=True,
            )
        )
    return sorted(steps, key=lambda s: s.start_s)


#: A target within this of the measured attitude at every sample is that attitude, logged
#: again (half the 0.01° resolution of ArduPilot's centidegree logging).
MIRROR_TOLERANCE_RAD = math.radians(0.005)
#: ... for at least this long: a controller's own target meets the attitude only in passing.
MIRROR_MIN_S = 0.5
#: ... while the attitude moves by at least this: a target and an attitude that agree at
#: rest (a simulated vehicle level before its first step) are a controller holding level.
MIRROR_MIN_MOTION_RAD = math.radians(0.5)


def mirrored_stretches(log: FlightLog, axis: str = "roll") -> npt.NDArray[np.bool_]:
    """The samples where the attitude target of ``axis`` is the measured attitude itself:
    stretches of at least :data:`MIRROR_MIN_S` where the two agree within
    :data:`MIRROR_TOLERANCE_RAD` at every sample (ArduPlane logs ``ATT.DesRoll = Roll`` in
    MANUAL, and only there), while the attitude moves by :data:`MIRROR_MIN_MOTION_RAD` or
    more; a gap in the log ends a stretch."""
    i = axis_index(axis)
    angle = log.angle_rad[:, i]
    same = np.abs(log.target_rad[:, i] - angle) <= MIRROR_TOLERANCE_RAD
    out = np.zeros(same.size, dtype=np.bool_)
    edges = np.flatnonzero(np.diff(np.concatenate(([0], same.astype(np.int8), [0]))))
    t = log.t_s
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        long_enough = b - a >= 2 and t[b - 1] - t[a] >= MIRROR_MIN_S
        if long_enough and np.ptp(angle[a:b]) >= MIRROR_MIN_MOTION_RAD:
            out[a:b] = True
    return out


def commanded_reference(log: FlightLog, axis: str = "roll") -> tuple[FloatArray, str]:
    """:meth:`FlightLog.step_reference` without the stretches where an attitude target is
    the measured attitude itself (NaN there): they carry no command, and their "steps" would
    be the vehicle's own motion, or a mode switch (FBWA to MANUAL)."""
    ref, source = log.step_reference(axis)
    if source == "attitude target":
        mirrored = mirrored_stretches(log, axis)
        if mirrored.any():
            ref = np.where(mirrored, np.nan, ref)
    return ref, source


def no_steps_reason(
    log: FlightLog, axis: str = "roll", detection: StepDetection = DEFAULT_DETECTION
) -> str:
    """Why :func:`find_steps` finds nothing in ``log``, in one line."""
    logged, source = log.step_reference(axis)
    if not np.isfinite(logged).any():
        return f"no {axis} reference or attitude target in this log, and no step markers"
    ref, _ = commanded_reference(log, axis)
    if not np.isfinite(ref).any():
        return (
            f"the {axis} attitude target is the measured attitude itself (no controller "
            "target was logged: a manual mode?)"
        )
    reason = _why_no_steps(log, ref, source, detection.for_source(source))
    left_out = int(np.count_nonzero(np.isfinite(logged) & ~np.isfinite(ref)))
    if left_out:
        seconds = left_out * log.sample_period_s
        reason += f" ({seconds:.0f} s where it is the measured attitude itself left out)"
    return reason


def _why_no_steps(log: FlightLog, ref: FloatArray, source: str, det: StepDetection) -> str:
    deg = math.degrees
    spread = float(np.nanmax(ref) - np.nanmin(ref))
    if spread < det.min_step_rad:
        return (
            f"the {source} moves by {deg(spread):.2f}° at most, less than the minimum step "
            f"({deg(det.min_step_rad):.1f}°)"
        )
    hs = holds(log.t_s, ref, det)
    if len(hs) < 2:
        return (
            f"{source} moves continuously (never holds within ±{deg(det.band):.2f}° for "
            f"{det.dwell_s:g} s twice): pilot input?"
        )
    jumps = [
        (abs(b.level - a.level), float(log.t_s[b.i0] - log.t_s[a.i1 - 1]))
        for a, b in itertools.pairwise(hs)
    ]
    big = [d for d in jumps if d[0] >= det.min_step_rad]
    if not big:
        return (
            f"the {source} holds {len(hs)} levels, but no two successive ones differ by "
            f"{deg(det.min_step_rad):.1f}° or more"
        )
    fastest = min(d[1] for d in big)
    return (
        f"the {source} changes level {len(big)} times, each more slowly than a step "
        f"(fastest {fastest:.2f} s, steps complete within {det.rise_s:g} s): ramps, not steps"
    )
