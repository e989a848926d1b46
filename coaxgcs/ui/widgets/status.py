"""The top lines of every screen: a status bar with the abort key, and the link banner."""

from __future__ import annotations

import time

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Horizontal
from textual.widgets import Static

from coaxgcs.console.state import Snapshot

ABORT_KEY_LABEL = "Ctrl+X ABORT"
BACK_BANNER_S = 5.0


def status_text(s: Snapshot, screen: str) -> Text:
    """Screen name, link, armed state, card progress, what is busy; the abort key at the end."""
    t = Text(no_wrap=True, overflow="ellipsis")
    t.append(f" coaxgcs · {screen} ", style="bold reverse")
    link = s.link.state
    t.append(f" link {link.upper()} ", style="green" if link == "up" else "bold red")
    v = s.vehicle
    t.append(" ARMED " if v.armed else " disarmed ", style="bold red" if v.armed else "")
    t.append(f"{v.mode} ")
    c = s.card
    if c.name:
        t.append(f"| {c.name} ")
        if c.phase == "done" and c.outcome:
            # How it ended, not just "done": an abort must not read like a finished card.
            ok = c.outcome == "completed"
            t.append(c.outcome.replace("_", " "), style="bold green" if ok else "bold red")
            if not ok and c.progress > 0:
                t.append(f" at {100 * c.progress:.0f}%")
        else:
            t.append(c.phase)
            if c.running:
                t.append(f" {100 * c.progress:.0f}%")
        t.append(" ")
    if s.busy:
        t.append(f"| {s.busy}… ", style="italic")
    return t


class StatusBar(Horizontal):
    """One line: state on the left, the abort key always on the right."""

    DEFAULT_CSS = """
    StatusBar { height: 1; }
    StatusBar #status-text { width: 1fr; text-wrap: nowrap; text-overflow: ellipsis; }
    StatusBar #abort-key { width: auto; background: red; color: white; text-style: bold; }
    """

    def __init__(self, screen_name: str) -> None:
        super().__init__(id="status-bar")
        self.screen_name = screen_name
        self._last = ""
        self._text = Static("", id="status-text")

    def compose(self) -> ComposeResult:
        """The state, then the abort key."""
        yield self._text
        yield Static(f" {ABORT_KEY_LABEL} ", id="abort-key")

    def show(self, s: Snapshot) -> None:
        """Draw the state of ``s``."""
        text = status_text(s, self.screen_name)
        if text.plain != self._last:
            self._last = text.plain
            self._text.update(text)


class LinkBanner(Static):
    """Hidden while the link is fine; a red banner while lost, a green one for a while after."""

    DEFAULT_CSS = """
    LinkBanner { height: 1; display: none; }
    LinkBanner.lost { display: block; background: $error; color: $text; text-style: bold; }
    LinkBanner.back { display: block; background: $success; color: $text; text-style: bold; }
    """

    def __init__(self) -> None:
        super().__init__(id="link-banner")
        self._was_lost = False
        self._back_at: float | None = None

    def show(self, s: Snapshot) -> None:
        """Update from the link state of ``s``."""
        lost = s.link.state == "lost"
        now = time.monotonic()
        if lost:
            age = s.link.heartbeat_age_s
            why = f" {age:.1f} s" if age is not None else ""
            extra = f" ({s.link.detail})" if s.link.detail else ""
            self.update(f" LINK LOST: no heartbeat{why}{extra} ")
            self.set_class(True, "lost")
            self.set_class(False, "back")
            self._was_lost = True
            return
        self.set_class(False, "lost")
        if self._was_lost and s.link.state == "up":
            self._was_lost = False
            self._back_at = now
            self.update(f" LINK BACK (outages so far: {s.link.outages}) ")
        self.set_class(self._back_at is not None and now - self._back_at < BACK_BANNER_S, "back")
