"""The top lines of every screen: a status bar with the abort key, the banner (link lost or
back, the simulator gone) and the hint of the next step."""

from __future__ import annotations

import time

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Horizontal
from textual.widgets import Static

from coaxgcs.console.state import Snapshot
from coaxgcs.ui.hints import hint_text

ABORT_KEY_LABEL = "Ctrl+X ABORT"
BACK_BANNER_S = 5.0


def status_text(s: Snapshot, screen: str, width: int | None = None) -> Text:
    """Screen name, link, armed state, card progress, what is busy; the abort key at the end.

    With ``width`` (the cells there are) the text is made to fit without cutting a word or a
    number: the program's name goes first, then the card's name is shortened (its middle
    elided), then left out (the card screen has it); only when even that does not fit is the
    end cut (with an ellipsis)."""
    full = _status_text(s, screen, brand=True, card_name=s.card.name)
    if width is None or full.cell_len <= width:
        return full
    short = _status_text(s, screen, brand=False, card_name=s.card.name)
    name = s.card.name
    over = short.cell_len - width
    if over > 0 and name:
        keep = max(len(name) - over, MIN_CARD_NAME)
        if keep < len(name):
            short = _status_text(s, screen, brand=False, card_name=elide_middle(name, keep))
        if short.cell_len > width:
            short = _status_text(s, screen, brand=False, card_name="")
    return short


#: A card's name is not shortened below this many characters ("…" included).
MIN_CARD_NAME = 7


def elide_middle(text: str, width: int) -> str:
    """``text`` in ``width`` characters: its start and end kept, an ellipsis between."""
    if len(text) <= width:
        return text
    if width <= 1:
        return "…"[:width]
    head = width // 2
    tail = width - 1 - head
    return text[:head] + "…" + (text[-tail:] if tail else "")


def _status_text(s: Snapshot, screen: str, *, brand: bool, card_name: str) -> Text:
    t = Text(no_wrap=True, overflow="ellipsis")
    t.append(f" coaxgcs · {screen} " if brand else f" {screen} ", style="bold reverse")
    link = s.link.state
    t.append(f" link {link.upper()} ", style="green" if link == "up" else "bold red")
    v = s.vehicle
    if s.vehicle_stale:  # the last values heard, not the vehicle's state now
        t.append(" STALE ", style="bold reverse yellow")
    t.append(" ARMED " if v.armed else " disarmed ", style="bold red" if v.armed else "")
    t.append(f"{v.mode} ")
    c = s.card
    if c.name:
        t.append(f"| {card_name} " if card_name else "| ")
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
    p = s.params
    if p.downloading:
        t.append(f"| params {p.received}/{p.total or '?'} ", style="italic")
    elif s.busy:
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
        """Draw the state of ``s`` in the width the abort key leaves (0 before the first
        layout: the full text then)."""
        width = self._text.size.width or None
        text = status_text(s, self.screen_name, width)
        if text.plain != self._last:
            self._last = text.plain
            self._text.update(text)


def simulator_text(s: Snapshot) -> Text:
    """The built-in SITL's end: how (exit status, signal), its last stderr lines, what to do."""
    sim = s.simulator
    t = Text(no_wrap=True, overflow="ellipsis")
    t.append(f" SIMULATOR EXITED: {sim.exit_status or 'ended'}", style="bold")
    if sim.pid is not None:
        t.append(f" (pid {sim.pid})")
    t.append(" · R restarts it ")
    for line in sim.stderr_tail or ("(nothing on its stderr)",):
        t.append(f"\n   {line}")
    return t


class LinkBanner(Static):
    """Hidden while the link is fine; a red banner while lost (or while the built-in SITL is
    gone: how it ended and its last stderr lines), a green one for a while after."""

    DEFAULT_CSS = """
    LinkBanner { height: auto; max-height: 6; display: none; }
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
        if s.simulator.exited:
            self.update(simulator_text(s))
            self.set_class(True, "lost")
            self.set_class(False, "back")
            self._was_lost = True
            return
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


class HintLine(Static):
    """One line: the next step on this screen (see :mod:`coaxgcs.ui.hints`)."""

    DEFAULT_CSS = """
    HintLine { height: 1; color: $text-muted; text-style: italic;
               text-wrap: nowrap; text-overflow: ellipsis; }
    """

    def __init__(self, screen_name: str) -> None:
        super().__init__("", id="hint")
        self.screen_name = screen_name
        self._last = ""

    def show(self, s: Snapshot) -> None:
        """Draw the hint for ``s``."""
        text = f"› {hint_text(s, self.screen_name)}"
        if text != self._last:
            self._last = text
            self.update(Text(text, no_wrap=True, overflow="ellipsis"))
