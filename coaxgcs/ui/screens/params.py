"""The parameter screen: search, edit with range checks, upload with read-back, files, gains."""

from __future__ import annotations

import math
from typing import ClassVar

from rich.text import Text
from textual.actions import SkipAction
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.widgets import DataTable, Input, Static

from coaxgcs.console.params_model import problem
from coaxgcs.console.state import ParamRow, ParamsView, Snapshot
from coaxgcs.params.parmfile import format_value
from coaxgcs.ui.screens.base import ConsoleScreen
from coaxgcs.ui.screens.dialogs import PromptScreen
from coaxgcs.wording import plural


def _range(r: ParamRow) -> str:
    if math.isinf(r.lo) and math.isinf(r.hi):
        return "-"
    return f"[{r.lo:g}, {r.hi:g}]"


#: The longest unit a meaning's last ", part" may be (longer: it is words, not a unit).
MAX_UNIT_LEN = 8
#: The meaning column is never narrower than this (it wraps, at spaces, to fit).
MIN_MEANING_WIDTH = 12
#: The table's vertical scrollbar and the cells' padding (one blank each side).
SCROLLBAR_WIDTH = 2
CELL_PADDING = 2


def split_unit(doc: str) -> tuple[str, str]:
    """(meaning, unit) of a parameter's one-line meaning, whose unit, if it has one, is its
    last comma-separated part ("off-board timeout, ms" -> ("off-board timeout", "ms"))."""
    head, sep, tail = doc.rpartition(", ")
    if sep and tail and " " not in tail and len(tail) <= MAX_UNIT_LEN:
        return head, tail
    return doc, ""


def meaning_width(table_width: int, cells: list[tuple[str, str, str, str]]) -> int:
    """The meaning column's width: what the name, value, unit and range columns (as wide as
    their widest cell or heading) leave of ``table_width``."""
    headings = ("name", "value", "unit", "range")
    used = SCROLLBAR_WIDTH + CELL_PADDING  # the meaning column's own padding
    for k, heading in enumerate(headings):
        used += max([len(heading), *(len(c[k]) for c in cells)]) + CELL_PADDING
    return max(table_width - used, MIN_MEANING_WIDTH)


def results_text(v: ParamsView, staged: dict[str, float]) -> Text:
    """Download state, staged edits, and the last upload's result per parameter."""
    t = Text(no_wrap=True, overflow="ellipsis")
    if v.downloading:
        t.append(f"downloading {v.received}/{v.total or '?'}\n", style="yellow")
    elif not v.rows:
        t.append("no parameters yet: they download once the vehicle is heard (R: now)\n",
                 style="dim")  # fmt: skip
    else:
        t.append(f"{plural(len(v.rows), 'parameter')}  ")
    if staged:
        t.append(
            "staged: " + ", ".join(f"{k}={format_value(x)}" for k, x in staged.items()),
            style="bold yellow",
        )
        t.append("  (U uploads)")
    for r in v.results[-6:]:
        t.append("\n")
        t.append(" ✔ " if r.ok else " ✘ ", style="green" if r.ok else "bold red")
        t.append(f"{r.name} = {format_value(r.requested)} ")
        got = "-" if r.actual is None else format_value(r.actual)
        t.append(f"read back {got}: {r.reason}", style="" if r.ok else "red")
    return t


#: Save, load and diff a .parm file: one footer entry.
PARM_FILES = Binding.Group(".parm", compact=True)
#: The app's bindings this screen's footer leaves out (key, action, description).
HIDDEN_APP_KEYS = (
    ("1", "app.switch_mode('flight')", "Flight"),
    ("2", "app.switch_mode('card')", "Card"),
    ("3", "app.switch_mode('params')", "Params"),
    ("4", "app.switch_mode('log')", "Log"),
    ("5", "app.switch_mode('flights')", "Flights"),
    ("A,a", "app.arm", "Arm"),
    ("D,d", "app.disarm", "Disarm"),
    ("H,h", "app.hold", "Hold"),
)


class ParamsScreen(ConsoleScreen):
    """The vehicle's parameter table."""

    NAME = "parameters"
    AUTO_FOCUS = "#param-table"
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("slash", "search", "Search"),
        Binding("escape", "leave_search", "Leave search", show=False),
        Binding("E,e", "edit", "Edit"),
        Binding("U,u", "upload", "Upload"),
        Binding("R,r", "refresh", "Refresh"),
        Binding("G,g", "app.upload_gains", "Gains"),
        Binding("W,w", "save", "Save", group=PARM_FILES),
        Binding("L,l", "load", "Load", group=PARM_FILES),
        Binding("F,f", "diff", "Diff", group=PARM_FILES),
        # The app's keys work here too; left out of this footer so the screen's own fit 80
        # columns (the help lists them all).
        *(Binding(k, a, d, show=False) for k, a, d in HIDDEN_APP_KEYS),
    ]

    def body(self) -> ComposeResult:
        """Search box, table, results."""
        self.search = Input(placeholder="search parameters (/)", id="param-search")
        self.table: DataTable[str | Text] = DataTable(
            id="param-table", cursor_type="row", zebra_stripes=True
        )
        self.results = Static("", id="param-results")
        yield self.search
        yield self.table
        yield self.results

    def on_mount(self) -> None:
        """Nothing staged (the columns come with the first rows: the meaning's width depends
        on the others')."""
        self.staged: dict[str, float] = {}
        self._key: tuple[object, ...] = ()
        self._view = ParamsView()

    def on_input_submitted(self, _event: Input.Submitted) -> None:
        """Enter in the search box goes back to the table."""
        self.table.focus()

    def on_input_changed(self, _event: Input.Changed) -> None:
        """Filter the table as the operator types."""
        self._key = ()
        self._draw(self._view)

    def show_body(self, s: Snapshot) -> None:
        """Redraw when the table, the filter or the staged edits changed."""
        self._view = s.params
        self._draw(s.params)

    def _draw(self, v: ParamsView) -> None:
        width = self.table.size.width
        key = (v.generation, v.received, self.search.value, tuple(self.staged.items()), width)
        if key == self._key:
            return
        self._key = key
        needle = self.search.value.strip().upper()
        rows = [r for r in v.rows if needle in r.name or needle.lower() in r.doc.lower()]
        cursor = self.table.cursor_row
        cells = []
        for r in rows:
            value = format_value(r.value)
            if r.name in self.staged:
                value = f"{value} → {format_value(self.staged[r.name])}"
            meaning, unit = split_unit(r.doc)
            cells.append((r.name, value, unit, _range(r), meaning))
        # The unit has its own column and the meaning wraps (at spaces) in what the others
        # leave: at 80 columns a unit at the meaning's end was cut off.
        self.table.clear(columns=True)
        self.table.add_column("name")
        self.table.add_column("value")
        self.table.add_column("unit")
        self.table.add_column("range")
        self.table.add_column("meaning", width=meaning_width(width, [c[:4] for c in cells]))
        for r, (name, value, unit, rng, meaning) in zip(rows, cells, strict=True):
            self.table.add_row(name, value, unit, Text(rng), Text(meaning), key=r.name, height=None)
        if rows:
            self.table.move_cursor(row=min(cursor, len(rows) - 1))
        self.results.update(results_text(v, self.staged))

    def _current(self) -> ParamRow | None:
        if self.table.row_count == 0:
            return None
        name = self.table.coordinate_to_cell_key(self.table.cursor_coordinate).row_key.value
        return next((r for r in self._view.rows if r.name == name), None)

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        """Once the built-in simulator has exited, R is the app's restart here too: the
        footer shows that instead of Refresh (there is no vehicle to download from)."""
        if action == "refresh":
            return not self.app.snapshot.simulator.exited  # type: ignore[attr-defined]
        return True

    def action_refresh(self) -> None:
        """Download the table again; once the built-in simulator has exited, R is the app's
        restart instead (there is no vehicle to download from)."""
        if self.app.snapshot.simulator.exited:  # type: ignore[attr-defined]
            raise SkipAction()
        self.app.action_refresh_params()  # type: ignore[attr-defined]

    def action_search(self) -> None:
        """Focus the search box."""
        self.search.focus()

    def action_leave_search(self) -> None:
        """Esc in the search box goes back to the table (the filter stays)."""
        if self.search.has_focus:
            self.table.focus()

    def action_edit(self) -> None:
        """Edit the selected parameter; the value is range-checked before it is staged."""
        row = self._current()
        if row is None:
            self.app.notify("no parameter selected (R downloads the table)", severity="warning")
            return

        def check(text: str) -> str | None:
            try:
                value = float(text)
            except ValueError:
                return f"{text!r} is not a number"
            return problem(row, value)

        def staged(text: str | None) -> None:
            if text is not None:
                self.staged[row.name] = float(text)
                self._draw(self._view)

        rng = "" if _range(row) == "-" else f" range {_range(row)}"
        self.app.push_screen(
            PromptScreen(
                f"{row.name}{rng} (now {format_value(row.value)})", format_value(row.value), check
            ),
            staged,
        )

    def action_upload(self) -> None:
        """Upload the staged edits with read-back (results appear below the table)."""
        if not self.staged:
            self.app.notify("nothing staged: E edits a parameter", severity="warning")
            return
        values, self.staged = dict(self.staged), {}
        self.app.upload_params(values)  # type: ignore[attr-defined]
        self._key = ()

    def _ask_path(self, question: str, then: str) -> None:
        def done(path: str | None) -> None:
            if path:
                getattr(self.app, then)(path)

        self.app.push_screen(PromptScreen(question, "params.parm"), done)

    def action_save(self) -> None:
        """Save the table to a .parm file."""
        self._ask_path("Save parameters to file:", "save_params")

    def action_load(self) -> None:
        """Upload the values of a .parm file that differ from the vehicle."""
        self._ask_path("Load and upload parameters from file:", "load_params")

    def action_diff(self) -> None:
        """Show the differences against a .parm file."""
        self._ask_path("Diff the vehicle against file:", "diff_params")
