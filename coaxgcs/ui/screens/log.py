"""The log screen: the recording and the whole event log, scrollable."""

from __future__ import annotations

from textual.app import ComposeResult

from coaxgcs.console.state import Snapshot
from coaxgcs.ui.screens.base import ConsoleScreen
from coaxgcs.ui.widgets.panels import Panel, ScrollingEventLog, recording_text


class LogScreen(ConsoleScreen):
    """STATUSTEXT, acks, step marks, aborts and link changes, with UTC times."""

    NAME = "log"
    AUTO_FOCUS = "#log-events"

    def body(self) -> ComposeResult:
        """The recording panel over the event log."""
        self.recording_panel = Panel(recording_text, id="log-recording")
        self.events = ScrollingEventLog(id="log-events")
        yield self.recording_panel
        yield self.events

    def show_body(self, s: Snapshot) -> None:
        """Draw the recording and the events."""
        self.recording_panel.show(s.recording)
        self.events.show(s.events)
