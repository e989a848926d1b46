"""A card's reference as a function of time, and its maneuvers (the step starts and ends).

Pure: no clock; the session asks for the reference at the time it is at. Time 0 is the moment
the vehicle reported armed; the reference is level until ``settle_end_s``, then each axis runs
its segments and holds its last level after them.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
SegmentKind = Literal["hold", "step", "ramp", "doublet", "3-2-1-1", "chirp"]
Axis = Literal["roll", "pitch", "yaw"]
AXES: tuple[Axis, Axis, Axis] = ("roll", "pitch", "yaw")


class Segment(Protocol):
    """What the timeline reads of a card's segment (:class:`coaxgcs.session.card.Segment`)."""

    @property
    def kind(self) -> SegmentKind | None: ...
    @property
    def duration_s(self) -> float: ...
    @property
    def angle(self) -> float | None: ...
    @property
    def amplitude(self) -> float | None: ...
    @property
    def start_frequency_hz(self) -> float | None: ...
    @property
    def end_frequency_hz(self) -> float | None: ...


class StepCard(Protocol):
    """What the timeline reads of a card (:class:`coaxgcs.session.card.StepCard`): the card
    module builds on this one, so the timeline names the fields it needs instead of importing
    it."""

    @property
    def settle_s(self) -> float: ...
    def segments(self, axis: Axis) -> Sequence[Segment]: ...


@dataclass(frozen=True)
class Maneuver:
    """One non-hold segment: where it sits on the timeline and the levels around it."""

    axis: Axis
    index: int  # the segment's position in its axis's list
    kind: SegmentKind
    start_s: float
    end_s: float
    from_rad: float  # level before the segment
    to_rad: float  # level after it (a doublet, 3-2-1-1 or chirp returns to ``from_rad``)

    @property
    def label(self) -> str:
        """A short name for logs and tables, e.g. ``roll[2] step``."""
        return f"{self.axis}[{self.index}] {self.kind}"


@dataclass(frozen=True)
class _Piece:
    start_s: float
    end_s: float
    base_rad: float
    segment: Segment

    def value(self, t: float) -> float:
        seg = self.segment
        tau = t - self.start_s
        dur = self.end_s - self.start_s
        if seg.kind == "hold":
            return self.base_rad
        if seg.kind == "step":
            return float(seg.angle or 0.0)
        if seg.kind == "ramp":
            return self.base_rad + (float(seg.angle or 0.0) - self.base_rad) * tau / dur
        a = float(seg.amplitude or 0.0)
        if seg.kind == "doublet":
            return self.base_rad + (a if tau < dur / 2 else -a)
        if seg.kind == "3-2-1-1":
            unit = dur / 7
            sign = (
                1.0
                if tau < 3 * unit
                else -1.0
                if tau < 5 * unit
                else 1.0
                if tau < 6 * unit
                else -1.0
            )
            return self.base_rad + sign * a
        f0 = float(seg.start_frequency_hz or 0.0)
        f1 = float(seg.end_frequency_hz or 0.0)
        phase = 2 * math.pi * (f0 * tau + (f1 - f0) * tau * tau / (2 * dur))
        return self.base_rad + a * math.sin(phase)

    def level_after(self) -> float:
        seg = self.segment
        if seg.kind in ("step", "ramp"):
            return float(seg.angle or 0.0)
        return self.base_rad

    def peak_abs(self) -> float:
        a = abs(float(self.segment.amplitude or 0.0))
        return max(abs(self.base_rad) + a, abs(self.level_after()))

    def jump_in(self) -> float:
        """The largest discontinuity of the reference this piece causes."""
        seg = self.segment
        if seg.kind == "step":
            return abs(float(seg.angle or 0.0) - self.base_rad)
        if seg.kind in ("doublet", "3-2-1-1"):
            return 2 * abs(float(seg.amplitude or 0.0))
        return 0.0


class StepSequence:
    """The reference timeline of a :class:`StepCard`."""

    def __init__(self, card: StepCard) -> None:
        self.settle_end_s = float(card.settle_s)
        self._pieces: list[list[_Piece]] = []
        self._starts: list[list[float]] = []
        maneuvers: list[Maneuver] = []
        end = self.settle_end_s
        for axis in AXES:
            t = self.settle_end_s
            level = 0.0
            pieces: list[_Piece] = []
            for i, seg in enumerate(card.segments(axis)):
                piece = _Piece(t, t + seg.duration_s, level, seg)
                pieces.append(piece)
                if seg.kind is not None and seg.kind != "hold":
                    maneuvers.append(
                        Maneuver(
                            axis,
                            i,
                            seg.kind,
                            piece.start_s,
                            piece.end_s,
                            level,
                            piece.level_after(),
                        )
                    )
                level = piece.level_after()
                t = piece.end_s
            end = max(end, t)
            self._pieces.append(pieces)
            self._starts.append([p.start_s for p in pieces])
        self.end_s = end
        self.maneuvers: tuple[Maneuver, ...] = tuple(
            sorted(maneuvers, key=lambda m: (m.start_s, m.axis))
        )

    def reference_rad(self, t: float) -> FloatArray:
        """The angle reference ``[phi, theta, psi]`` in rad at ``t`` s after arming."""
        out = np.zeros(3)
        for k, (pieces, starts) in enumerate(zip(self._pieces, self._starts, strict=True)):
            if not pieces or t < self.settle_end_s:
                continue
            i = bisect.bisect_right(starts, t) - 1
            piece = pieces[i]
            out[k] = piece.value(t) if t < piece.end_s else piece.level_after()
        return out

    def sample(self, times_s: FloatArray) -> FloatArray:
        """The reference at each of ``times_s``, shape (n, 3)."""
        return np.array([self.reference_rad(float(t)) for t in times_s]).reshape(-1, 3)

    def peak_abs_reference_rad(self) -> dict[str, float]:
        """Per axis, the largest |reference| the card asks for."""
        return {
            axis: max((p.peak_abs() for p in pieces), default=0.0)
            for axis, pieces in zip(AXES, self._pieces, strict=True)
        }

    def largest_jump_rad(self) -> float:
        """The largest step in the reference on any axis (the tracking error right after it)."""
        return max((p.jump_in() for pieces in self._pieces for p in pieces), default=0.0)

    def moving_axes(self) -> tuple[int, ...]:
        """Indices (0 roll, 1 pitch, 2 yaw) of the axes the card gives segments for."""
        return tuple(k for k, pieces in enumerate(self._pieces) if pieces)

    def marks_between(self, t0_s: float, t1_s: float) -> list[tuple[float, str, Maneuver]]:
        """Step starts and ends in ``(t0_s, t1_s]``, time-ordered: ``(time, "start"|"end", m)``."""
        marks = [(m.start_s, "start", m) for m in self.maneuvers]
        marks += [(m.end_s, "end", m) for m in self.maneuvers]
        # An end sorts before a start at the same instant: one step ends as the next begins.
        marks.sort(key=lambda mark: (mark[0], mark[1] == "start"))
        return [mark for mark in marks if t0_s < mark[0] <= t1_s]
