"""What every console screen has: the status bar with the abort key, the banner, the hint of
the next step, the footer."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.screen import Screen
from textual.widgets import Footer, OptionList

from coaxgcs.console.state import Snapshot
from coaxgcs.ui.widgets.status import HintLine, LinkBanner, StatusBar


class ConsoleScreen(Screen[None]):
    """A screen drawn from snapshots: subclasses compose :meth:`body` and draw :meth:`show_body`."""

    NAME = "screen"

    def compose(self) -> ComposeResult:
        """Status bar, banner, hint, the body, the footer."""
        self.status_bar = StatusBar(self.NAME)
        self.banner = LinkBanner()
        self.hint = HintLine(self.NAME)
        yield self.status_bar
        yield self.banner
        yield self.hint
        yield from self.body()
        # Compact and without the palette's entry (Ctrl+P is in the help): ABORT to Quit fit
        # 80 columns.
        yield Footer(compact=True, show_command_palette=False)

    def body(self) -> ComposeResult:
        """The screen's own widgets."""
        yield from ()

    def show(self, s: Snapshot) -> None:
        """Draw ``s`` (called by the app for each snapshot while this screen is shown)."""
        if not self.is_mounted:
            return
        self.status_bar.show(s)
        self.banner.show(s)
        self.hint.show(s)
        self.show_body(s)

    def show_body(self, s: Snapshot) -> None:
        """Draw the screen's own widgets from ``s``."""

    def on_mount(self) -> None:
        """A list always has a highlighted entry, so the first Enter chooses something."""
        self.call_after_refresh(self._highlight_lists)

    def on_screen_resume(self) -> None:
        """Draw the latest snapshot at once when the screen comes back."""
        snap = getattr(self.app, "snapshot", None)
        if isinstance(snap, Snapshot):
            self.show(snap)
        self._highlight_lists()

    def _highlight_lists(self) -> None:
        """Highlight the chosen card's entry (the options' ids are paths), else the first, in
        every list that has nothing highlighted."""
        snap = getattr(self.app, "snapshot", None)
        chosen = snap.card.path if isinstance(snap, Snapshot) else ""
        for options in self.query(OptionList):
            if options.highlighted is not None or options.option_count == 0:
                continue
            index = 0
            if chosen:
                for i in range(options.option_count):
                    if options.get_option_at_index(i).id == chosen:
                        index = i
                        break
            options.highlighted = index
