"""The card screen: choose a card, see its timeline, start it, follow preflight and steps, and
see its result: the measured roll over the reference while it runs, Figure 9's three panels
(as replay computes them from the card's log) once it has ended.

Readable at 80x24: the per-step table uses short headers (explained in the help, ``?``) and
fits the right column; file names are cut in the middle, never at their extension; the
maneuver rows put their numbers first. ``F`` switches between the table view and Figure 9
(full width); the screen switches to Figure 9 by itself when a card's result arrives.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import ClassVar

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.widgets import OptionList, ProgressBar, Static
from textual.widgets.option_list import Option

from coaxgcs.console.state import CardView, Figure9Panels, Snapshot, StepRow
from coaxgcs.ui.screens.base import ConsoleScreen
from coaxgcs.ui.widgets.plot import Series, TracePlot, VLine

#: The per-step table's columns: header and width (the help's legend explains each).
STEP_COLUMNS: tuple[tuple[str, int], ...] = (
    ("#", 2),
    ("t0 s", 5),
    ("size°", 5),
    ("rise s", 6),
    ("OS%", 5),
    ("ts5 s", 5),
    ("ess°", 5),
    ("rms°", 5),
)
ACTUAL = "green"  # the paper's colours: actual values green, expectations blue
EXPECTED = "dodger_blue2"
REFERENCE = "dark_orange"
ABORT = "bold red"


def _cell(v: float | None, fmt: str = ".2f") -> str:
    return "-" if v is None or not math.isfinite(v) else format(v, fmt)


def step_cells(k: int, r: StepRow) -> tuple[str, ...]:
    """One row of the per-step table (``k`` counts from 1; "-": no number, see the note)."""
    return (
        f"{k}" + ("*" if r.note else ""),
        f"{r.start_s:.2f}",
        f"{r.size_deg:+.1f}",
        _cell(r.rise_time_s),
        _cell(r.overshoot_pct, ".1f"),
        _cell(r.settling_5pct_s),
        _cell(r.steady_state_error_deg),
        _cell(r.rms_error_deg),
    )


def steps_text(rows: Sequence[StepRow], title: str = "") -> Text:
    """The per-step table, right-aligned columns one blank apart (45 columns wide): numbers
    are never cut; a column wider than its header widens instead."""
    cells = [step_cells(k, r) for k, r in enumerate(rows, 1)]
    widths = [
        max([w, len(h)] + [len(c[i]) for c in cells]) for i, (h, w) in enumerate(STEP_COLUMNS)
    ]
    t = Text(no_wrap=True, overflow="ellipsis")
    if title:
        t.append(title + "\n", style="bold")
    t.append(" ".join(h.rjust(w) for (h, _), w in zip(STEP_COLUMNS, widths, strict=True)),
             style="bold underline")  # fmt: skip
    for c in cells:
        t.append("\n" + " ".join(v.rjust(w) for v, w in zip(c, widths, strict=True)))
    if not rows:
        t.append("\n(no step results yet)", style="dim")
    for k, r in enumerate(rows, 1):
        if r.note:
            t.append(f"\n*{k} {r.note}", style="dim")
    return t


def fit(name: str, width: int) -> str:
    """``name`` in at most ``width`` characters, cut in the middle (the start and the
    extension stay: two files of one run stay distinguishable)."""
    if len(name) <= width or width < 5:
        return name
    keep = width - 1
    head = keep // 2
    return name[:head] + "…" + name[len(name) - (keep - head) :]


def files_text(log_path: str, figure_paths: Sequence[str], width: int) -> Text:
    """The card's log and its Figure 9 files: the folder once, then each file's name (the
    figure files by their shared stem and their extensions)."""
    t = Text(no_wrap=True, overflow="ellipsis")
    if not log_path:
        return t
    log = Path(log_path)
    t.append("dir  ", style="dim")
    t.append(fit(f"{log.parent}/", width - 5))
    t.append("\nlog  ", style="dim")
    t.append(fit(log.name, width - 5))
    if figure_paths:
        paths = [Path(p) for p in figure_paths]
        stems = {p.stem for p in paths}
        exts = " ".join(p.suffix for p in paths)
        t.append("\nfig9 ", style="dim")
        if len(stems) == 1:
            stem = stems.pop()
            t.append(fit(stem, max(width - 6 - len(exts), 8)), style="green")
            t.append(f" {exts}", style="bold green")
        else:
            t.append(" ".join(fit(p.name, 24) for p in paths), style="green")
    return t


def outcome_text(c: CardView) -> Text:
    """How the card ended (or its phase): ``ABORTED at 42 %: reason`` is never read as done."""
    t = Text(no_wrap=True, overflow="ellipsis")
    if c.outcome:
        ok = c.outcome == "completed"
        t.append(c.outcome.replace("_", " ").upper(), style="bold green" if ok else ABORT)
        if not ok and c.progress > 0:
            t.append(f" at {100 * c.progress:.0f}%", style=ABORT)
        if c.reason:
            t.append(f": {c.reason}")
    else:
        t.append(f"phase {c.phase}")
        if c.running:
            t.append(f" {100 * c.progress:.0f}%")
    return t


def card_text(c: CardView, width: int = 46) -> Text:
    """Name, mode, phase or outcome, step marks, log and figure files."""
    t = Text(no_wrap=True, overflow="ellipsis")
    if not c.name:
        t.append(c.reason or "no card chosen: pick one on the left (Enter)", style="yellow")
        return t
    t.append(f"{c.name}", style="bold")
    t.append(f" {c.mode} {c.end_s:.1f} s: {c.description}\n")
    t.append_text(outcome_text(c))
    if c.marks:
        t.append("\n" + " · ".join(c.marks[-2:]), style="dim")
    if c.log_path:
        t.append("\n")
        t.append_text(files_text(c.log_path, c.figure_paths, width))
    if c.figure9_error:
        t.append(f"\n{c.figure9_error}", style="yellow")
    return t


def checks_text(c: CardView) -> Text:
    """The preflight checks with their reasons (a failed one says why the card did not start)."""
    t = Text()
    t.append("preflight", style="bold")
    for chk in c.checks:
        mark, style = {True: ("✔", "green"), False: ("✘", "bold red"), None: ("·", "dim")}[chk.ok]
        t.append(f"\n{mark} {chk.name}", style=style)
        if chk.detail:
            t.append(f" {chk.detail}", style="" if chk.ok is not False else "red")
    if c.limits:
        t.append("\nabort limits ", style="bold")
        t.append(c.limits, style="yellow" if "defaults" in c.limits else "")
    return t


def maneuvers_text(c: CardView) -> Text:
    """The card's maneuvers, a header naming the units."""
    t = Text(no_wrap=True, overflow="ellipsis")
    if not c.maneuvers:
        return t
    t.append("card s    size     axis kind", style="bold")
    for m in c.maneuvers:
        t.append("\n" + m)
    return t


def panel_marks(p: Figure9Panels) -> list[VLine]:
    """Step starts (dotted) and aborts (red) for every Figure 9 panel."""
    marks = [VLine(s, "grey50") for s in p.step_starts_s]
    marks += [VLine(at, ABORT, "┃") for at, _why in p.aborts]
    return marks


def show_figure9(
    p: Figure9Panels, angle: TracePlot, rate: TracePlot, pwm: TracePlot, title: str = ""
) -> None:
    """Figure 9's three panels: (a) angle and reference, (b) rate and expected rate, (c) PWM
    and expected PWM, on the log's time axis, step starts and aborts marked."""
    marks = panel_marks(p)
    axis = p.axis
    note = f"{title}{p.time_axis}, s" + ("  ABORTED" if p.aborted else "")
    angle.title = f"(a) {axis} °"
    angle.show(
        [Series(axis, p.angle_deg, ACTUAL), Series("ref", p.reference_deg, EXPECTED)],
        p.t0_s,
        p.t1_s,
        note,
        marks,
    )
    rate.title = "(b) °/s"
    rate.show(
        [Series("rate", p.rate_deg_s, ACTUAL), Series("expected", p.expected_rate_deg_s, EXPECTED)],
        p.t0_s,
        p.t1_s,
        p.expected_rate_name if len(p.expected_rate_deg_s) else "expected rate: not in log",
        marks,
    )
    pwm.title = "(c) PWM µs"
    pwm.show(
        [Series("PWM", p.pwm_us, ACTUAL), Series("expected", p.expected_pwm_us, EXPECTED)],
        p.t0_s,
        p.t1_s,
        "" if len(p.expected_pwm_us) else "expected PWM: not in log",
        marks,
    )


class CardScreen(ConsoleScreen):
    """Card list, timeline and live response, preflight, per-step results, Figure 9."""

    NAME = "card"
    AUTO_FOCUS = "#card-list"
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("S,s", "app.start_card", "Start card"),
        # Not in the footer (it must fit 80 columns): in the help, the caption and the plot.
        Binding("F,f", "toggle_figure", "Figure 9/table", show=False),
    ]
    # The Figure 9 view takes the whole body: three panels, one caption line.
    CSS = """
    CardScreen.figure #card-left { display: none; }
    CardScreen.figure #card-progress { display: none; }
    CardScreen.figure #card-info { display: none; }
    CardScreen.figure #card-steps { display: none; }
    CardScreen #card-rate, CardScreen #card-pwm { display: none; }
    CardScreen.figure #card-rate, CardScreen.figure #card-pwm { display: block; height: 1fr; }
    CardScreen.figure #card-timeline { height: 1fr; }
    CardScreen #card-caption { display: none; height: 1; }
    CardScreen.figure #card-caption { display: block; }
    CardScreen #card-steps { height: 1fr; min-height: 3; }
    CardScreen #card-timeline { height: 7; }
    CardScreen #card-checks { text-wrap: wrap; }
    CardScreen #card-left { width: 30%; min-width: 34; max-width: 64; }
    CardScreen #card-maneuvers { height: auto; }
    """

    def body(self) -> ComposeResult:
        """The list of cards on the left, the chosen card on the right."""
        with Horizontal(id="card-main"):
            with VerticalScroll(id="card-left"):  # wraps, and scrolls at 80x24
                self.card_list = OptionList(id="card-list")
                yield self.card_list
                self.checks = Static("", id="card-checks")
                yield self.checks
                self.maneuvers = Static("", id="card-maneuvers")
                yield self.maneuvers
            with Vertical(id="card-right"):
                self.caption = Static("", id="card-caption")
                yield self.caption
                self.timeline = TracePlot("roll °", min_span=2.0, x_ticks=True, id="card-timeline")
                yield self.timeline
                self.rate_plot = TracePlot(
                    "(b) °/s", min_span=10.0, value_format="+.1f", x_ticks=True, id="card-rate"
                )
                yield self.rate_plot
                self.pwm_plot = TracePlot(
                    "(c) PWM µs", min_span=20.0, value_format=".0f", x_ticks=True, id="card-pwm"
                )
                yield self.pwm_plot
                self.progress = ProgressBar(total=100, show_eta=False, id="card-progress")
                yield self.progress
                self.info = Static("", id="card-info")
                yield self.info
                self.steps = Static("", id="card-steps")
                yield self.steps

    def on_mount(self) -> None:
        """Fill the card list."""
        self._paths: list[Path] = list(self.app.source.card_files())  # type: ignore[attr-defined]
        for p in self._paths:
            self.card_list.add_option(Option(p.stem, id=str(p)))
        self._last: tuple[object, ...] = ()
        self._last_texts: tuple[object, ...] = ()
        #: The result Figure 9 was last switched to by itself (once per result).
        self._shown_result = ""
        self.step_rows: tuple[StepRow, ...] = ()

    @property
    def figure_view(self) -> bool:
        """Figure 9 is shown (full width) instead of the list and the table."""
        return self.has_class("figure")

    def action_toggle_figure(self) -> None:
        """Figure 9 or the list and table (Figure 9 only once a card has one)."""
        if not self.figure_view and self._figure9() is None:
            self.notify("no Figure 9 yet: it is drawn when a card has ended", severity="warning")
            return
        self.set_class(not self.figure_view, "figure")
        self._last = ()  # redraw for the new layout
        snap = getattr(self.app, "snapshot", None)
        if isinstance(snap, Snapshot):
            self.show_body(snap)

    def _figure9(self) -> Figure9Panels | None:
        snap = getattr(self.app, "snapshot", None)
        card = snap.card if isinstance(snap, Snapshot) else None
        return card.figure9 if card is not None else None

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        """Choose the card."""
        if event.option.id is not None:
            self.app.choose_card(Path(event.option.id))  # type: ignore[attr-defined]

    def show_body(self, s: Snapshot) -> None:
        """Draw the chosen card and its run."""
        c = s.card
        figure9 = c.figure9
        if figure9 is not None and c.log_path != self._shown_result:
            self._shown_result = c.log_path  # a new result: show its Figure 9 once
            self.set_class(True, "figure")
        elif figure9 is None and self.figure_view:
            self.set_class(False, "figure")
        response = c.response_deg
        layout = (figure9 is not None, self.figure_view, self.size, self.info.size.width)
        # The texts change with the run's events (and its whole percent); the plot and the
        # progress bar with every sample: each is redrawn only when what it shows changed.
        texts = (c.path, c.phase, c.checks, c.marks, c.steps, c.outcome, c.figure_paths,
                 round(100 * c.progress), c.reason, layout)  # fmt: skip
        plots = (texts, len(response), c.run_time_s, round(c.progress, 3))
        if plots == self._last:
            return
        if texts != self._last_texts:
            self._last_texts = texts
            # Before the first layout the info has no width yet: the right column's, then.
            width = self.info.size.width or max(self.size.width - 34, 40)
            self.info.update(card_text(c, width))
            self.checks.update(checks_text(c))
            self.maneuvers.update(maneuvers_text(c))
            self.step_rows = c.steps
            self.steps.update(steps_text(c.steps))
        self._last = plots
        self.progress.update(progress=100 * c.progress)
        if figure9 is not None and self.figure_view:
            caption = Text(no_wrap=True, overflow="ellipsis")
            caption.append(f"{c.name} ", style="bold")
            caption.append_text(outcome_text(c))
            caption.append("  F: table", style="dim")
            self.caption.update(caption)
            show_figure9(figure9, self.timeline, self.rate_plot, self.pwm_plot)
            return
        self.timeline.title = "roll °"
        if figure9 is not None:  # the result's angle panel over the table
            marks = panel_marks(figure9)
            series = [
                Series("roll", figure9.angle_deg, ACTUAL),
                Series("ref", figure9.reference_deg, EXPECTED),
            ]
            self.timeline.show(series, figure9.t0_s, figure9.t1_s, "F: Figure 9", marks)
            return
        # The plan (drawn before the start) and, while the card runs, the measured roll with a
        # cursor at the card's time now.
        series = [Series("ref", c.timeline, REFERENCE)]
        marks = []
        if len(response):
            series.insert(0, Series("roll", response, ACTUAL))
        if c.running and c.run_time_s is not None:
            marks.append(VLine(c.run_time_s, "bold white", "│"))
        note = "card time, s" + ("  ABORTED" if c.outcome == "aborted" else "")
        self.timeline.show(series, 0.0, max(c.end_s, 0.1), note, marks)
