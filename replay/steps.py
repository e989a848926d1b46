"""Finding the reference steps of one axis in a :class:`~replay.flightlog.FlightLog`.

A step is a jump of the logged reference (or, in logs without one, the vehicle's attitude
target) larger than ``min_step_rad`` between two consecutive samples. It lasts until the
reference moves again, a step-end marker or the end of the log, whichever comes first (a link
gap inside a step does not end it: the metrics say why they cannot be computed). Step-start
markers confirm a jump within ``marker_tolerance_s``; a marker that carries ``target_rad`` but
has no jump near it (a log without references) defines a step of its own, from the angle held
before it to the marker's target.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from replay.flightlog import FlightLog, StepMarker, axis_index


@dataclass(frozen=True)
class Step:
    """One reference step: the samples ``[i_start, i_end)`` of the log, on one axis."""

    axis: str
    start_s: float  # first sample with the new reference in effect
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


def _markers(log: FlightLog, axis: str, kind: str) -> list[StepMarker]:
    return [m for m in log.markers if m.kind == kind and m.axis in (None, axis)]


def find_steps(
    log: FlightLog,
    axis: str = "roll",
    *,
    min_step_rad: float = 0.005,
    hold_tolerance_rad: float = 1e-4,
    marker_tolerance_s: float = 0.25,
) -> list[Step]:
    """Every reference step of ``axis`` in ``log``, in time order."""
    i = axis_index(axis)
    ref, source = log.step_reference(axis)
    t = log.t_s
    n = t.size
    starts = _markers(log, axis, "start")
    ends = np.array([m.t_s for m in _markers(log, axis, "end")])

    finite = np.isfinite(ref)
    d = np.diff(ref)
    jumps = np.nonzero(finite[:-1] & finite[1:] & (np.abs(d) > min_step_rad))[0] + 1
    # The reference leaves its held value: a jump, a NaN, or a drift beyond the tolerance.
    moved = np.nonzero(~(finite[:-1] & finite[1:]) | (np.abs(d) > hold_tolerance_rad))[0] + 1

    steps: list[Step] = []
    used_markers: set[int] = set()
    for j in jumps.tolist():
        start = float(t[j])
        nxt = moved[moved > j]
        end_i = int(nxt[0]) if nxt.size else n
        later_ends = ends[ends > start]
        if later_ends.size:
            end_i = min(end_i, int(np.searchsorted(t, later_ends[0], side="right")))
        near = [
            k
            for k, m in enumerate(starts)
            if abs(m.t_s - start) <= marker_tolerance_s and k not in used_markers
        ]
        used_markers.update(near[:1])
        steps.append(
            Step(
                axis=axis,
                start_s=start,
                end_s=float(t[end_i - 1]),
                initial_rad=float(ref[j - 1]),
                final_rad=float(ref[j]),
                i_start=int(j),
                i_end=end_i,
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
        before = angle[max(0, j - 5) : j]
        initial = float(np.nanmedian(before)) if np.isfinite(before).any() else float("nan")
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
