"""The flights screen: every card log in the log folder (this session's and earlier ones), each
with its card, date, outcome and per-step results; one opened shows its Figure 9 and step
table as replay computes them; two compared side by side with their parameter differences,
as ``coaxgcs replay --compare`` does.

The logs are read by :mod:`coaxgcs.console.flights` (replay's code) on a worker thread, each
once per change of the file; the list fills in as they are read.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, ClassVar

from rich.text import Text
from textual import work
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.widgets import DataTable, Static

from coaxgcs.console.flights import (
    Flight,
    FlightComparison,
    FlightFile,
    compare_flights,
    flight_files,
    read_flight,
)
from coaxgcs.console.state import Snapshot, StepRow
from coaxgcs.ui.screens.base import ConsoleScreen
from coaxgcs.ui.screens.card import ABORT, ACTUAL, EXPECTED, fit, show_figure9, steps_text
from coaxgcs.ui.widgets.plot import Series, TracePlot
from coaxgcs.wording import plural

#: The list's columns and widths (80 columns: the steps column lists what fits, then "+N").
COLUMNS = (("", 1), ("UTC", 11), ("card", 16), ("outcome", 10), ("steps size°/ts5 s", 26))
STEPS_WIDTH = 26
#: Outcomes in at most 10 characters.
OUTCOME_SHORT = {"preflight_failed": "preflight✘", "unfinished": "cut short"}
#: The metrics the comparison lists, with their units as the console shows them.
COMPARED = (
    ("rise_time_s", "rise s", 1.0, ".3f"),
    ("overshoot_pct", "OS %", 1.0, ".1f"),
    ("settling_5pct_s", "ts5 s", 1.0, ".2f"),
    ("steady_state_error_rad", "ess °", 180.0 / math.pi, ".2f"),
    ("rms_error_rad", "rms °", 180.0 / math.pi, ".2f"),
    ("pwm_peak_us", "PWM pk µs", 1.0, ".0f"),
)


def steps_summary(steps: tuple[StepRow, ...], width: int = STEPS_WIDTH) -> str:
    """Each step's size and 5 % settling time, as many as fit ``width`` whole, then ``+N``."""
    if not steps:
        return "no steps"
    parts = []
    for r in steps:
        ts = "-" if r.settling_5pct_s is None else f"{r.settling_5pct_s:.2f}"
        parts.append(f"{r.size_deg:+.0f}/{ts}")
    out = ""
    for k, p in enumerate(parts):
        rest = len(parts) - k - 1
        more = f" +{rest}" if rest else ""
        if len(out) + len(p) + 1 + (len(more) if rest else 0) > width and out:
            return f"{out} +{len(parts) - k}"
        out = f"{out} {p}" if out else p
    return out


def outcome_style(outcome: str) -> str:
    """Green for a completed card, red otherwise."""
    return "green" if outcome == "completed" else ABORT


def _mean(v: float | None, scale: float, fmt: str) -> str:
    return "-" if v is None or not math.isfinite(v) else format(v * scale, fmt)


def comparison_text(c: FlightComparison, a: Flight, b: Flight) -> tuple[Text, Text]:
    """Each flight's column of the side-by-side view: what it is, its step means."""
    cols = []
    for k, f in enumerate((a, b)):
        t = Text(no_wrap=True, overflow="ellipsis")
        t.append(f"{'AB'[k]} ", style=f"bold {(ACTUAL, EXPECTED)[k]}")
        t.append(f"{f.card} {f.date}\n", style="bold")
        t.append(f.outcome, style=outcome_style(f.outcome))
        t.append(f"  {plural(c.step_counts[k], 'step')} (mean)\n")
        for name, label, scale, fmt in COMPARED:
            pair = c.means.get(name, (None, None))
            t.append(f"{label:<10}{_mean(pair[k], scale, fmt):>9}\n")
        t.append(f.path.name, style="dim")
        cols.append(t)
    return cols[0], cols[1]


def differences_text(c: FlightComparison) -> Text:
    """The parameters that differ between the two flights, one per line."""
    t = Text()
    if not c.differences:
        t.append("parameters that differ: none (or no parameter snapshot in the logs)")
        return t
    t.append(f"parameters that differ ({len(c.differences)}):", style="bold")
    for key, (va, vb) in c.differences.items():
        shown_a = "(absent)" if va is None else va
        shown_b = "(absent)" if vb is None else vb
        if len(shown_a) > 30 or len(shown_b) > 30:  # a whole config as JSON: name it only
            t.append(f"\n{key}: differs (long value, see replay --compare)")
            continue
        t.append(f"\n{key}: ")
        t.append(f"A {shown_a}", style=ACTUAL)
        t.append("  ")
        t.append(f"B {shown_b}", style=EXPECTED)
    return t


class FlightsScreen(ConsoleScreen):
    """The log folder's flights; see the module docstring."""

    NAME = "flights"
    AUTO_FOCUS = "#flights-table"
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("M,m", "mark", "Mark"),
        Binding("C,c", "compare", "Compare"),
        Binding("escape,backspace", "back", "Back", show=False),
    ]
    CSS = """
    FlightsScreen #flights-head { height: 1; }
    FlightsScreen #flights-table { height: 1fr; }
    FlightsScreen #flights-detail, FlightsScreen #flights-compare { display: none; }
    FlightsScreen.detail #flights-table, FlightsScreen.compare #flights-table { display: none; }
    FlightsScreen.detail #flights-detail { display: block; height: 1fr; }
    FlightsScreen.compare #flights-compare { display: block; height: 1fr; }
    FlightsScreen #flight-plots { height: 1fr; min-height: 12; }
    FlightsScreen #flight-plots TracePlot { height: 1fr; min-height: 4; }
    FlightsScreen #flight-steps { height: auto; }
    FlightsScreen #compare-plot { height: 7; }
    FlightsScreen #compare-columns { height: auto; }
    FlightsScreen #compare-a, FlightsScreen #compare-b { width: 1fr; height: auto; }
    FlightsScreen #compare-diffs { height: auto; margin-bottom: 1; }
    """

    def body(self) -> ComposeResult:
        """A line saying where and what, the list, the opened flight, the comparison."""
        self.head = Static("", id="flights-head")
        yield self.head
        self.table: DataTable[Any] = DataTable(id="flights-table", cursor_type="row")
        yield self.table
        with VerticalScroll(id="flights-detail"):
            with Vertical(id="flight-plots"):
                self.angle_plot = TracePlot("(a) roll °", min_span=2.0, x_ticks=True)
                self.rate_plot = TracePlot(
                    "(b) °/s", min_span=10.0, value_format="+.1f", x_ticks=True
                )
                self.pwm_plot = TracePlot(
                    "(c) PWM µs", min_span=20.0, value_format=".0f", x_ticks=True
                )
                yield self.angle_plot
                yield self.rate_plot
                yield self.pwm_plot
            self.detail_steps = Static("", id="flight-steps")
            yield self.detail_steps
        with VerticalScroll(id="flights-compare"):
            self.compare_plot = TracePlot("norm.", min_span=1.2, x_ticks=True, id="compare-plot")
            yield self.compare_plot
            # What differs first (the point of comparing), then the two runs' numbers.
            self.compare_diffs = Static("", id="compare-diffs")
            yield self.compare_diffs
            with Horizontal(id="compare-columns"):
                self.compare_a = Static("", id="compare-a")
                self.compare_b = Static("", id="compare-b")
                yield self.compare_a
                yield self.compare_b

    def __init__(self) -> None:
        super().__init__()
        # Here, not in on_mount: whoever holds the screen may look before it is mounted.
        #: Every flight read, by path; a file read again when its size or time changed.
        self.flights: dict[Path, tuple[FlightFile, Flight]] = {}
        self.order: list[Path] = []
        self.marked: Path | None = None
        self.opened: Flight | None = None
        self.comparison: FlightComparison | None = None
        self.recording: Path | None = None

    def on_mount(self) -> None:
        """The columns, then read the folder."""
        for label, width in COLUMNS:
            self.table.add_column(label, width=width)
        self.log_dir: Path = self.app.source.log_dir  # type: ignore[attr-defined]
        self.scan()

    def on_screen_resume(self) -> None:
        """Read the flights logged since the screen was last shown."""
        super().on_screen_resume()
        if self.is_mounted:  # the first showing reads the folder in on_mount
            self.scan()

    # ------------------------------------------------------------------ reading

    def scan(self) -> None:
        """List the folder and read each new or changed log (on a worker thread), except the
        log of a card still flying: it is incomplete, and reading it would take the CPU the
        off-board loop needs; it is read when the screen is shown after the card."""
        snap = getattr(self.app, "snapshot", None)
        card = snap.card if isinstance(snap, Snapshot) else None
        self.recording = Path(card.log_path) if card is not None and card.running else None
        self._scan(self.recording)

    @work(thread=True, exclusive=True, group="flights")
    def _scan(self, recording: Path | None) -> None:
        files = flight_files(self.log_dir)
        self.app.call_from_thread(self._listed, files)
        for f in files:
            known = self.flights.get(f.path)
            if (known is not None and known[0] == f) or f.path == recording:
                continue
            flight = read_flight(f)
            self.app.call_from_thread(self._read, f, flight)
        self.app.call_from_thread(self._done)

    def _listed(self, files: list[FlightFile]) -> None:
        self.order = [f.path for f in files]
        self.reading = len(
            [
                f
                for f in files
                if self.flights.get(f.path, (None,))[0] != f and f.path != self.recording
            ]
        )
        self._redraw()

    def _read(self, f: FlightFile, flight: Flight) -> None:
        self.flights[f.path] = (f, flight)
        self.reading = max(0, self.reading - 1)
        self._redraw()

    def _done(self) -> None:
        self.reading = 0
        self._redraw()

    def _redraw(self) -> None:
        n = len(self.order)
        head = Text(no_wrap=True, overflow="ellipsis")
        head.append(f"{plural(n, 'flight')} in {self.log_dir}/", style="bold")
        if getattr(self, "reading", 0):
            head.append(f"  reading {self.reading}…", style="italic")
        if self.marked is not None:
            head.append(f"  A = {self.marked.name}", style=ACTUAL)
        self.head.update(head)
        cursor = self.table.cursor_row
        self.table.clear()
        for p in self.order:
            entry = self.flights.get(p)
            mark = Text("A", style=f"bold {ACTUAL}") if p == self.marked else Text(" ")
            if entry is None:
                what = "flying…" if p == self.recording else "reading…"
                reading = Text(what, style="dim")
                self.table.add_row(mark, "", fit(p.stem, 16), reading, "", key=str(p))
                continue
            fl = entry[1]
            steps = steps_summary(fl.steps) if fl.readable else fl.reason[:STEPS_WIDTH]
            outcome = OUTCOME_SHORT.get(fl.outcome, fl.outcome)[:10]
            self.table.add_row(
                mark,
                fl.date[5:],  # the year is in the opened flight's header
                fit(fl.card, 16),
                Text(outcome, style=outcome_style(fl.outcome)),
                steps,
                key=str(p),
            )
        if self.order:
            self.table.move_cursor(row=min(max(cursor, 0), len(self.order) - 1))

    def highlighted(self) -> Flight | None:
        """The flight under the cursor (None: none, or not read yet)."""
        if not self.order:
            return None
        row = self.table.cursor_row
        if not (0 <= row < len(self.order)):
            return None
        entry = self.flights.get(self.order[row])
        return entry[1] if entry is not None else None

    # ------------------------------------------------------------------ actions

    def on_data_table_row_selected(self, _event: DataTable.RowSelected) -> None:
        """Enter: open the flight (its Figure 9 and table)."""
        self.open(self.highlighted())

    def open(self, flight: Flight | None) -> None:
        """Show ``flight``'s Figure 9 and its step table, as replay computes them."""
        if flight is None:
            self.notify("that log is still being read", severity="warning")
            return
        if flight.panels is None:
            self.notify(f"{flight.path.name}: {flight.outcome}: {flight.reason}", severity="error")
            return
        self.opened = flight
        self.set_class(False, "compare")
        self.set_class(True, "detail")
        head = Text(no_wrap=True, overflow="ellipsis")
        head.append(f"{flight.card} {flight.date} ", style="bold")
        head.append(flight.outcome.upper(), style=outcome_style(flight.outcome))
        if flight.reason:
            head.append(f": {flight.reason}")
        head.append("  Esc: list", style="dim")
        self.head.update(head)
        show_figure9(flight.panels, self.angle_plot, self.rate_plot, self.pwm_plot)
        self.detail_steps.update(steps_text(flight.steps, f"steps (replay) of {flight.path.name}"))

    def action_mark(self) -> None:
        """Mark the highlighted flight as A of a comparison (again: unmark)."""
        f = self.highlighted()
        if f is None:
            return
        self.marked = None if self.marked == f.path else f.path
        self._redraw()

    def action_compare(self) -> None:
        """Compare the marked flight (A) with the highlighted one (B)."""
        b = self.highlighted()
        entry = self.flights.get(self.marked) if self.marked is not None else None
        if entry is None or b is None or b.path == self.marked:
            self.notify("mark one flight with M, move to another, then C", severity="warning")
            return
        a = entry[1]
        try:
            c = compare_flights(a, b)
        except ValueError as exc:
            self.notify(str(exc), severity="error")
            return
        self.show_comparison(c, a, b)

    def show_comparison(self, c: FlightComparison, a: Flight, b: Flight) -> None:
        """A and B side by side: their steps overlaid normalized, their means, what differs."""
        self.comparison = c
        self.set_class(False, "detail")
        self.set_class(True, "compare")
        head = Text(no_wrap=True, overflow="ellipsis")
        head.append("compare ", style="bold")
        head.append(f"A {fit(a.card, 20)} {a.date[5:]}", style=ACTUAL)
        head.append(" vs ")
        head.append(f"B {fit(b.card, 20)} {b.date[5:]}", style=EXPECTED)
        head.append("  Esc: list", style="dim")
        self.head.update(head)
        series = [Series(f"A{k + 1}", xy, ACTUAL) for k, xy in enumerate(c.aligned[0])]
        series += [Series(f"B{k + 1}", xy, EXPECTED) for k, xy in enumerate(c.aligned[1])]
        ends = [float(xy[-1, 0]) for xy in c.aligned[0] + c.aligned[1] if len(xy)]
        self.compare_plot.show(
            series,
            0.0,
            max(ends, default=1.0),
            "steps from their start, s; 1 = reference",
            legend=[
                (f"A {plural(c.step_counts[0], 'step')}", ACTUAL),
                (f"B {c.step_counts[1]}", EXPECTED),
            ],
        )
        col_a, col_b = comparison_text(c, a, b)
        self.compare_a.update(col_a)
        self.compare_b.update(col_b)
        self.compare_diffs.update(differences_text(c))

    def action_back(self) -> None:
        """From a flight or a comparison back to the list."""
        self.set_class(False, "detail")
        self.set_class(False, "compare")
        self.opened = None
        self.comparison = None
        self._redraw()
        self.table.focus()
