"""A line plot drawn with braille dots: several series, a y scale, a legend, time ticks.

Textual's Sparkline draws one series without a scale; Figure 9 needs roll against its
reference on one axis, so this widget plots up to a few series on a 2x4 dot grid per cell,
optionally with vertical marks (step starts, an abort) and a row of time ticks under the dots.
Rendering is numpy plus one pass over the cells: well under a millisecond for 80x8 cells, so
the console redraws at its snapshot rate whatever the telemetry rate.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from rich.text import Text
from textual.timer import Timer
from textual.widget import Widget

FloatArray = NDArray[np.float64]

#: Braille dot bits by (row 0..3, column 0..1) inside a cell.
_BITS = np.array([[0x01, 0x08], [0x02, 0x10], [0x04, 0x20], [0x40, 0x80]], dtype=np.int32)
_LABEL_WIDTH = 7
#: A plot is drawn at most this often (a frame of three plots cost more than the rest of the
#: screen). Draws fall on snapshots, so at 20-30 snapshots a second this gives 12-15 frames,
#: above the console's 10 Hz target (10 gave 8).
PLOT_MAX_HZ = 15.0
#: A cell's character by its dot bits (0: a blank, not the empty braille pattern).
_CELL_CHARS = np.array([" ", *(chr(0x2800 + code) for code in range(1, 256))], dtype=object)


#: Tick spacings tried, in x units (seconds), smallest first.
_TICK_STEPS = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0)


@dataclass(frozen=True)
class VLine:
    """A vertical mark at ``x`` (a step start, an abort), drawn where no series has a dot."""

    x: float
    color: str
    char: str = "┆"


def tick_row(x0: float, x1: float, width: int, unit: str = "s") -> str:
    """``width`` characters with tick labels at round values of ``[x0, x1]`` (at least one
    blank between labels), the unit at the end when it fits; a label's first character is the
    column of its value (the last one may end one column short of the right edge instead: a
    number in the last column could not be told from one the terminal cut)."""
    row = [" "] * width
    if width < 2 or not (math.isfinite(x0) and math.isfinite(x1) and x1 > x0):
        return "".join(row)
    span = x1 - x0
    widest = max(len(f"{x0:g}"), len(f"{x1:g}")) + 1
    step = next((d for d in _TICK_STEPS if span / d * (widest + 1) <= width), _TICK_STEPS[-1])
    first = math.ceil(x0 / step - 1e-9) * step
    v = first
    taken = -1
    while v <= x1 + 1e-9:
        label = f"{round(v / step) * step:.10g}"
        # The last label may end before the right edge rather than start at its column.
        col = min(round((v - x0) / span * (width - 1)), width - 1 - len(label))
        if col > taken:
            row[col : col + len(label)] = label
            taken = col + len(label)
        v += step
    if unit and taken + len(unit) + 1 < width:
        row[width - len(unit) :] = unit
    return "".join(row)


def shorten_note(note: str, room: int) -> str:
    """``note`` in ``room`` characters: whole, or its first words and "…" (never ending on a
    word with a digit: "last 10 …" would read as a number cut); "" when no word fits."""
    if len(note) <= room:
        return note
    words: list[str] = []
    for word in note.split(" "):
        if len(" ".join([*words, word])) + 1 > room:
            break
        words.append(word)
    while words and any(ch.isdigit() for ch in words[-1]):
        words.pop()
    return " ".join(words) + "…" if words else ""


def _ends(xy: FloatArray) -> tuple[float, ...]:
    """A series' first and last rows, flattened (with its length: what :meth:`TracePlot.show`
    compares to tell a new series from the one drawn)."""
    return tuple(xy[[0, -1]].ravel().tolist()) if len(xy) else ()


@dataclass(frozen=True)
class Series:
    """One line: rows of (x, y), a name for the legend and a Rich colour."""

    name: str
    xy: FloatArray
    color: str


def _dots(xy: FloatArray, x0: float, x1: float, y0: float, y1: float, w: int, h: int) -> FloatArray:
    """Dot coordinates (column, row) of the points, joined column to column: each dot column
    holds one vertical run from the previous column's level (its last point's) to its own
    range. Vectorised (it ran once per frame per series as a Python loop over columns)."""
    ok = np.isfinite(xy).all(axis=1) & (xy[:, 0] >= x0) & (xy[:, 0] <= x1)
    pts = xy[ok]
    if len(pts) == 0:
        return np.zeros((0, 2))
    cx = np.clip(((pts[:, 0] - x0) / (x1 - x0) * (w - 1)).round(), 0, w - 1).astype(int)
    ry = np.clip(((y1 - pts[:, 1]) / (y1 - y0) * (h - 1)).round(), 0, h - 1).astype(int)
    lo = np.full(w, h, dtype=int)
    hi = np.full(w, -1, dtype=int)
    np.minimum.at(lo, cx, ry)
    np.maximum.at(hi, cx, ry)
    last = np.full(w, -1, dtype=int)  # the index of each column's last point
    np.maximum.at(last, cx, np.arange(len(cx)))
    cols = np.flatnonzero(hi >= 0)
    a, b = lo[cols], hi[cols]
    prev = ry[last[cols[:-1]]]  # the level the previous drawn column ended at
    a[1:] = np.minimum(a[1:], prev)
    b[1:] = np.maximum(b[1:], prev)
    counts = b - a + 1
    first = np.cumsum(counts) - counts
    rows = np.repeat(a, counts) + (np.arange(int(counts.sum())) - np.repeat(first, counts))
    return np.column_stack([np.repeat(cols, counts), rows]).astype(float)


def y_range(series: Sequence[Series], min_span: float) -> tuple[float, float]:
    """The y range covering every finite value, at least ``min_span`` wide, padded 5 %."""
    vals = [s.xy[:, 1][np.isfinite(s.xy[:, 1])] for s in series if len(s.xy)]
    vals = [v for v in vals if len(v)]
    if not vals:
        return -min_span / 2, min_span / 2
    lo = float(min(v.min() for v in vals))
    hi = float(max(v.max() for v in vals))
    mid, span = (lo + hi) / 2, max(hi - lo, min_span) * 1.1
    return mid - span / 2, mid + span / 2


class TracePlot(Widget):
    """Plot the series given to :meth:`show` over an x window; see the module docstring."""

    DEFAULT_CSS = """
    TracePlot { height: 7; min-height: 4; text-wrap: nowrap; text-overflow: clip; }
    """

    def __init__(
        self,
        title: str,
        *,
        min_span: float = 1.0,
        value_format: str = "+.2f",
        x_ticks: bool = False,
        id: str | None = None,
    ) -> None:
        super().__init__(id=id)
        self.title = title
        self.value_format = value_format
        self.min_span = min_span
        #: A row of time ticks under the dots (it takes one row of the widget's height).
        self.x_ticks = x_ticks
        self._series: tuple[Series, ...] = ()
        self._vlines: tuple[VLine, ...] = ()
        self._legend: tuple[tuple[str, str], ...] | None = None
        self._x: tuple[float, float] = (0.0, 1.0)
        self._note = ""
        #: What was last given to :meth:`show` (an unchanged plot is not drawn again).
        self._key: tuple[object, ...] = ()
        self._drawn_at = -math.inf
        self._pending: Timer | None = None
        #: How many times the plot was drawn (the console benchmark reports the rate).
        self.renders = 0

    def show(
        self,
        series: Sequence[Series],
        x0: float,
        x1: float,
        note: str = "",
        vlines: Sequence[VLine] = (),
        legend: Sequence[tuple[str, str]] | None = None,
    ) -> None:
        """Plot ``series`` between ``x0`` and ``x1`` (seconds), with ``vlines`` marked;
        ``legend`` (name, colour) pairs replace the series' names and last values.

        Nothing is drawn when nothing changed (judged by each series' length and end rows),
        and at most :data:`PLOT_MAX_HZ` times a second: a newer call within that time is
        drawn when it is over (the last one always is)."""
        key = (
            tuple((s.name, s.color, len(s.xy), _ends(s.xy)) for s in series),
            x0, x1, note, tuple(vlines), None if legend is None else tuple(legend),
        )  # fmt: skip
        if key == self._key:
            return
        self._key = key
        self._series = tuple(series)
        self._vlines = tuple(vlines)
        self._legend = tuple(legend) if legend is not None else None
        self._x = (x0, x1) if math.isfinite(x0) and math.isfinite(x1) and x1 > x0 else (0.0, 1.0)
        self._note = note
        wait = self._drawn_at + 1.0 / PLOT_MAX_HZ - time.monotonic()
        if wait <= 0:
            self._draw_now()
        elif self._pending is None:
            self._pending = self.set_timer(wait, self._draw_now)

    def _draw_now(self) -> None:
        self._pending = None
        self._drawn_at = time.monotonic()
        self.refresh()

    def render(self) -> Text:
        """The legend line, the dot rows with the y scale on the left, the time ticks."""
        self.renders += 1
        width = max(self.size.width - _LABEL_WIDTH, 4)
        rows = max(self.size.height - 1 - (1 if self.x_ticks else 0), 1)
        out = Text(no_wrap=True, overflow="crop")
        out.append(self.title.ljust(max(_LABEL_WIDTH, len(self.title)) + 1), style="bold")
        for name, color in self._legend or ():
            out.append("━ ", style=color)
            out.append(f"{name}  ")
        values = []
        for s in self._series if self._legend is None else ():
            last = s.xy[-1, 1] if len(s.xy) else math.nan
            values.append(format(last, self.value_format) if math.isfinite(last) else "-")
        # Each series' name and last value; where they do not all fit, the values alone (the
        # colour says which is which): a value is never cut.
        named = sum(len(f"━ {s.name} {v}  ") for s, v in zip(self._series, values, strict=False))
        with_names = out.cell_len + named - 2 <= self.size.width  # the last gap may go
        for s, value in zip(self._series, values, strict=False):
            out.append("━ ", style=s.color)
            out.append(f"{s.name} {value}  " if with_names else f"{value} ")
        if self._note:
            # The note gives way to the values: cut with an ellipsis, never a number before it;
            # it leaves the last column blank (a digit there reads as a number cut).
            note = shorten_note(self._note, self.size.width - 1 - out.cell_len)
            if note:
                out.append(note, style="dim")
        out.append("\n")
        y0, y1 = y_range(self._series, self.min_span)
        x0, x1 = self._x
        codes = np.zeros((rows, width), dtype=np.int32)
        owner = np.full((rows, width), -1, dtype=np.int32)
        for k, s in enumerate(self._series):
            d = _dots(s.xy, x0, x1, y0, y1, 2 * width, 4 * rows).astype(int)
            if len(d) == 0:
                continue
            cr, cc = d[:, 1] // 4, d[:, 0] // 2
            np.bitwise_or.at(codes, (cr, cc), _BITS[d[:, 1] % 4, d[:, 0] % 2])
            owner[cr, cc] = k
        colors = [s.color for s in self._series]
        marks: dict[int, str] = {}  # owner index of a vertical mark -> its character
        for m in self._vlines:
            if not (x0 <= m.x <= x1):
                continue
            c = round((m.x - x0) / (x1 - x0) * (2 * width - 1)) // 2
            free = codes[:, c] == 0
            marks[len(colors)] = m.char
            owner[free, c] = len(colors)
            codes[free, c] = -1  # drawn as the mark's character below
            colors.append(m.color)
        for r in range(rows):
            if r == 0:
                label = f"{y1:>{_LABEL_WIDTH - 1}.1f}┤"
            elif r == rows - 1:
                label = f"{y0:>{_LABEL_WIDTH - 1}.1f}┤"
            else:
                label = " " * (_LABEL_WIDTH - 1) + "│"
            out.append(label, style="dim")
            # The row's characters by table look-up, then one append per run of one owner
            # (a per-cell Python loop here was most of a frame's drawing).
            chars = _CELL_CHARS[np.clip(codes[r], 0, 255)]
            for col in np.flatnonzero(codes[r] < 0).tolist():
                chars[col] = marks.get(int(owner[r, col]), " ")
            cuts = [0, *(np.flatnonzero(np.diff(owner[r])) + 1).tolist(), width]
            for a, b in itertools.pairwise(cuts):
                o = int(owner[r, a])
                out.append("".join(chars[a:b]), style=colors[o] if o >= 0 else "")
            if r < rows - 1:
                out.append("\n")
        if self.x_ticks:
            out.append("\n" + " " * _LABEL_WIDTH + tick_row(x0, x1, width), style="dim")
        return out
