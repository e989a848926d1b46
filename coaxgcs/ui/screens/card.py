"""The card screen: choose a card, see its timeline, start it, follow preflight and steps."""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.widgets import DataTable, OptionList, ProgressBar, Static
from textual.widgets.option_list import Option

from coaxgcs.console.state import CardView, Snapshot, StepRow
from coaxgcs.ui.screens.base import ConsoleScreen
from coaxgcs.ui.widgets.plot import Series, TracePlot

STEP_COLUMNS = ("step", "start s", "size °", "rise s", "OS %", "settle5 s", "ss err °", "rms °")


def _cell(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f}"


def step_cells(r: StepRow) -> tuple[str, ...]:
    """One row of the per-step table."""
    return (
        r.label,
        f"{r.start_s:.2f}",
        f"{r.size_deg:+.1f}",
        _cell(r.rise_time_s),
        _cell(r.overshoot_pct),
        _cell(r.settling_5pct_s),
        _cell(r.steady_state_error_deg),
        _cell(r.rms_error_deg),
    )


def card_text(c: CardView) -> Text:
    """Name, mode, phase, outcome, step marks, log and figure files."""
    t = Text()
    if not c.name:
        t.append(c.reason or "no card chosen: pick one on the left (Enter)", style="yellow")
        return t
    t.append(f"{c.name}", style="bold")
    t.append(f" {c.mode}, {c.end_s:.1f} s: {c.description}\n")
    t.append(f"phase {c.phase}")
    if c.outcome:
        style = "bold green" if c.outcome == "completed" else "bold red"
        t.append(f"  {c.outcome.upper()}", style=style)
        t.append(f": {c.reason}")
    if c.marks:
        t.append("\n" + " · ".join(c.marks[-3:]), style="dim")
    if c.log_path:
        t.append(f"\nlog {c.log_path}")
    for p in c.figure_paths:
        t.append(f"\nfigure {p}", style="green")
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


class CardScreen(ConsoleScreen):
    """Card list, timeline, preflight and per-step results."""

    NAME = "card"
    AUTO_FOCUS = "#card-list"
    BINDINGS: ClassVar[list[BindingType]] = [Binding("S,s", "app.start_card", "Start card")]

    def body(self) -> ComposeResult:
        """The list of cards on the left, the chosen card on the right."""
        with Horizontal(id="card-main"):
            with Vertical(id="card-left"):
                self.card_list = OptionList(id="card-list")
                yield self.card_list
                self.checks = Static("", id="card-checks")
                yield self.checks
                self.maneuvers = Static("", id="card-maneuvers")
                yield self.maneuvers
            with Vertical(id="card-right"):
                self.timeline = TracePlot("roll ref °", min_span=2.0, id="card-timeline")
                yield self.timeline
                self.progress = ProgressBar(total=100, show_eta=False, id="card-progress")
                yield self.progress
                self.info = Static("", id="card-info")
                yield self.info
                self.steps: DataTable[str] = DataTable(
                    id="card-steps", show_cursor=False, zebra_stripes=True
                )
                yield self.steps

    def on_mount(self) -> None:
        """Fill the card list and the table's columns."""
        self._paths: list[Path] = list(self.app.source.card_files())  # type: ignore[attr-defined]
        for p in self._paths:
            self.card_list.add_option(Option(p.stem, id=str(p)))
        self.steps.add_columns(*STEP_COLUMNS)
        self._last: tuple[object, ...] = ()

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        """Choose the card."""
        if event.option.id is not None:
            self.app.choose_card(Path(event.option.id))  # type: ignore[attr-defined]

    def show_body(self, s: Snapshot) -> None:
        """Draw the chosen card and its run."""
        c = s.card
        key = (
            c.path,
            c.phase,
            c.checks,
            c.marks,
            c.steps,
            c.outcome,
            c.figure_paths,
            round(c.progress, 2),
            c.reason,
        )
        if key == self._last:
            return
        self._last = key
        self.info.update(card_text(c))
        self.checks.update(checks_text(c))
        self.maneuvers.update("\n".join(c.maneuvers) if c.maneuvers else "")
        self.progress.update(progress=100 * c.progress)
        # The plan (drawn before the start); the live roll is on the flight screen.
        self.timeline.show(
            [Series("ref", c.timeline, "dark_orange")],
            0.0,
            max(c.end_s, 0.1),
            "card time after arming, s",
        )
        self.steps.clear()
        for r in c.steps:
            self.steps.add_row(*step_cells(r))
