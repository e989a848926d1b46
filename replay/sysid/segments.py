"""Identification segments of a log: the card's chirp, 3-2-1-1 and doublet maneuvers, or a window.

The flight-test session marks every maneuver's start and end on ``/events``; the marker text is
``"start roll[3] chirp"`` (axis, index in the card, kind). The card itself is in the log's
metadata (``coaxgcs.card`` / ``card_json``), which gives a chirp's start frequency: the lowest
frequency the segment excites, which bounds how short it may be.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass

from replay.flightlog import FlightLog, axis_index
from replay.sysid.errors import SysidError

#: Maneuvers that excite a band of frequencies (steps, ramps and holds do not count).
IDENTIFICATION_KINDS: tuple[str, ...] = ("chirp", "3-2-1-1", "doublet")
#: A segment must hold this many periods of its lowest frequency.
MIN_PERIODS = 2.0

_MARK = re.compile(r"^(start|end)\s+(\w+)\[(\d+)\]\s+(\S+)")


@dataclass(frozen=True)
class Segment:
    """One stretch of a log to identify from, on the log's time axis."""

    axis: str
    kind: str  # a card maneuver kind, or "window"
    start_s: float
    end_s: float
    #: The lowest frequency the input excites (Hz): what the segment's length must cover.
    low_frequency_hz: float
    index: int | None = None
    #: The highest frequency the input is meant to excite (Hz; inf: no known limit). Above it a
    #: closed loop's response to its own sensor noise is coherent too, but it is not the plant's.
    high_frequency_hz: float = float("inf")

    @property
    def duration_s(self) -> float:
        """Length of the segment."""
        return self.end_s - self.start_s

    @property
    def label(self) -> str:
        """``roll[3] chirp`` or ``roll window 10.0-20.0 s``."""
        if self.index is None:
            return f"{self.axis} window {self.start_s:.2f}-{self.end_s:.2f} s"
        return f"{self.axis}[{self.index}] {self.kind}"


def lowest_frequency_hz(kind: str, duration_s: float, spec: dict[str, object] | None) -> float:
    """The lowest frequency a maneuver is meant to excite.

    A chirp: its start frequency (from the card), which its length must cover
    :data:`MIN_PERIODS` times. A doublet or 3-2-1-1 (or a window): what its own length resolves,
    :data:`MIN_PERIODS` periods over it; their content below that is not estimated.
    """
    if kind == "chirp" and spec is not None:
        f0 = spec.get("start_frequency_hz")
        if isinstance(f0, (int, float)) and f0 > 0:
            return float(f0)
    return MIN_PERIODS / duration_s


def highest_frequency_hz(kind: str, duration_s: float, spec: dict[str, object] | None) -> float:
    """The highest frequency a maneuver is meant to excite.

    A chirp: its end frequency plus a quarter (the window's main lobe spreads the last
    frequencies over the next bins). A 3-2-1-1: twice the inverse of its shortest pulse
    (1/7 of it), where its spectrum has fallen by about 10 dB. A doublet: four times the inverse
    of its length, likewise. A window: no limit (the coherence decides).
    """
    if kind == "chirp" and spec is not None:
        f1 = spec.get("end_frequency_hz")
        if isinstance(f1, (int, float)) and f1 > 0:
            return 1.25 * float(f1)
    if kind == "3-2-1-1":
        return 2.0 * 7.0 / duration_s
    if kind == "doublet":
        return 4.0 / duration_s
    return float("inf")


def _card_segments(log: FlightLog) -> dict[str, list[dict[str, object]]]:
    card = log.metadata.get("coaxgcs.card", {})
    text = card.get("card_json")
    if not text:
        return {}
    try:
        doc = json.loads(text)
    except ValueError:
        return {}
    return {k: v for k, v in doc.items() if isinstance(v, list)} if isinstance(doc, dict) else {}


def find_segments(log: FlightLog, axis: str) -> list[Segment]:
    """Every chirp, 3-2-1-1 and doublet the log's step markers show on ``axis``, in time order."""
    axis_index(axis)
    specs = _card_segments(log).get(axis, [])
    starts: dict[int, tuple[float, str]] = {}
    out: list[Segment] = []
    for m in log.markers:
        match = _MARK.match(m.text)
        if match is None or match.group(2) != axis:
            continue
        what, index, kind = match.group(1), int(match.group(3)), match.group(4)
        if kind not in IDENTIFICATION_KINDS:
            continue
        if what == "start":
            starts[index] = (m.t_s, kind)
        elif index in starts:
            t0, _ = starts.pop(index)
            spec = specs[index] if index < len(specs) and isinstance(specs[index], dict) else None
            f_low = lowest_frequency_hz(kind, m.t_s - t0, spec)
            f_high = highest_frequency_hz(kind, m.t_s - t0, spec)
            out.append(Segment(axis, kind, t0, m.t_s, f_low, index, f_high))
    return sorted(out, key=lambda s: s.start_s)


def window_segment(log: FlightLog, axis: str, start_s: float, end_s: float) -> Segment:
    """A user-given window ``[start_s, end_s]`` on the log's time axis, checked against it."""
    axis_index(axis)
    if not end_s > start_s:
        raise SysidError(f"window {start_s:g}:{end_s:g}: expected T0 < T1")
    t_end = float(log.t_s[-1]) if len(log) else 0.0
    if start_s < 0 or end_s > t_end + 1e-9:
        raise SysidError(f"window {start_s:g}:{end_s:g} s is outside the log (0 to {t_end:.2f} s)")
    return Segment(axis, "window", start_s, end_s, MIN_PERIODS / (end_s - start_s))


def check_length(seg: Segment) -> None:
    """Refuse a segment shorter than :data:`MIN_PERIODS` periods of its lowest frequency."""
    need = MIN_PERIODS / seg.low_frequency_hz
    if seg.duration_s < need - 1e-9:
        raise SysidError(
            f"{seg.label}: {seg.duration_s:.2f} s is too short for its lowest frequency "
            f"{seg.low_frequency_hz:.3g} Hz (needs at least {need:.2f} s, "
            f"{MIN_PERIODS:g} periods)"
        )
