"""The log screen: the recording and the whole event log, scrollable, filtered by kind and
searched."""

from __future__ import annotations

from collections.abc import Sequence
from typing import ClassVar

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.widgets import Input, Static

from coaxgcs.console.state import EventLine, Snapshot
from coaxgcs.ui.screens.base import ConsoleScreen
from coaxgcs.ui.widgets.panels import Panel, ScrollingEventLog, recording_text
from coaxgcs.wording import plural

#: The kinds ``K`` steps through: (name shown, the event kinds it keeps; empty: every kind).
KIND_FILTERS: tuple[tuple[str, frozenset[str]], ...] = (
    ("all", frozenset()),
    ("STATUSTEXT", frozenset({"statustext"})),
    ("acks", frozenset({"ack", "interval_request"})),
    ("steps", frozenset({"step_start", "step_end"})),
    (
        "aborts",
        frozenset({"abort", "safing", "safe_state_unconfirmed", "disarmed", "hold_confirmed"}),
    ),
    (
        "link",
        frozenset(
            {"vehicle_found", "link_lost", "link_regained", "rate_shortfall", "rate_recovered"}
            | {"sitl"}
        ),
    ),
    ("params", frozenset({"params", "param_set", "param_diff", "param_download", "gains"})),
)


def filtered(events: Sequence[EventLine], kinds: frozenset[str], needle: str) -> list[EventLine]:
    """The events of ``kinds`` (all when empty) whose kind or text contains ``needle``
    (case-insensitive)."""
    n = needle.strip().lower()
    return [
        e
        for e in events
        if (not kinds or e.kind in kinds) and (not n or n in e.text.lower() or n in e.kind)
    ]


class LogScreen(ConsoleScreen):
    """STATUSTEXT, acks, step marks, aborts and link changes, with UTC times."""

    NAME = "log"
    AUTO_FOCUS = "#log-events"
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("K,k", "next_kind", "Kind"),
        Binding("slash", "search", "Search"),
        Binding("escape", "leave_search", "Leave search", show=False),
    ]

    def body(self) -> ComposeResult:
        """The recording panel, the filter line, the search box, the event log."""
        self.recording_panel = Panel(recording_text, id="log-recording")
        self.filter_line = Static("", id="log-filter")
        self.search = Input(placeholder="search the log (/)", id="log-search")
        self.events = ScrollingEventLog(id="log-events")
        self.kind_index = 0
        self._events: tuple[EventLine, ...] = ()
        yield self.recording_panel
        yield self.filter_line
        yield self.search
        yield self.events

    def on_mount(self) -> None:
        """The search box shows only while searching (it costs three lines at 80x24)."""
        self.search.display = False
        self.filter_line.styles.height = 1
        self._redraw()

    @property
    def kind_name(self) -> str:
        """The kind filter shown (``all`` when none)."""
        return KIND_FILTERS[self.kind_index][0]

    def show_body(self, s: Snapshot) -> None:
        """Draw the recording and the events that pass the filter."""
        self.recording_panel.show(s.recording)
        if s.events != self._events:
            self._events = s.events
            self._redraw()

    def _redraw(self, filter_changed: bool = False) -> None:
        kinds = KIND_FILTERS[self.kind_index][1]
        shown = filtered(self._events, kinds, self.search.value)
        self.events.show(shown, force=filter_changed)
        t = Text(no_wrap=True, overflow="ellipsis")
        t.append("kind ", style="dim")
        t.append(self.kind_name, style="bold")
        if self.search.value.strip():
            t.append("  search ", style="dim")
            t.append(repr(self.search.value.strip()), style="bold")
        t.append(f"  {len(shown)} of {plural(len(self._events), 'line')}", style="dim")
        t.append("  (K kind, / search)", style="dim")
        self.filter_line.update(t)

    def action_next_kind(self) -> None:
        """Show the next kind of event only (all, STATUSTEXT, acks, steps, aborts, link,
        params)."""
        self.kind_index = (self.kind_index + 1) % len(KIND_FILTERS)
        self._redraw(filter_changed=True)

    def action_search(self) -> None:
        """Show and focus the search box."""
        self.search.display = True
        self.search.focus()

    def action_leave_search(self) -> None:
        """Esc in the search box goes back to the log (the search stays; an empty one hides the
        box)."""
        if self.search.has_focus:
            self.search.display = bool(self.search.value.strip())
            self.events.focus()

    def on_input_changed(self, _event: Input.Changed) -> None:
        """Filter as the operator types."""
        self._redraw(filter_changed=True)

    def on_input_submitted(self, _event: Input.Submitted) -> None:
        """Enter in the search box goes back to the log."""
        self.action_leave_search()
