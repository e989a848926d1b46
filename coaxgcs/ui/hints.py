"""The one-line hint of the next step that every console screen shows under its status bar.

Pure: a snapshot and the screen's name in, one line out; the most urgent state first (the
simulator gone, the link down, a card flying), then what the operator would do next here.
"""

from __future__ import annotations

from coaxgcs.console.state import Snapshot


def _common(s: Snapshot) -> str | None:
    """What matters whatever the screen: the simulator, the link, a card in flight, safing."""
    if s.simulator.exited:
        return "the simulator exited: R restarts it (the link comes back by itself)"
    if s.simulator.state == "restarting":
        return "restarting the simulator…"
    if s.card.running:
        return f"card {s.card.name!r} {s.card.phase}: Ctrl+X aborts; 1 flight, 2 card, 4 log"
    if s.safing.active:
        return "safing the vehicle: HOLD re-sent until it confirms; Ctrl+X again to repeat"
    if s.link.state == "lost":
        return "link lost: values are stale; check the radio / the vehicle (Ctrl+X safes it)"
    if s.link.state in ("starting", "connecting"):
        return f"waiting for a heartbeat on {s.link.connection} (Q quits)"
    if s.vehicle.armed:
        return "armed: H holds level, D disarms (asks), Ctrl+X aborts"
    return None


def _card_next(s: Snapshot) -> str:
    c = s.card
    if not c.name:
        return "press 2 to choose a card"
    if c.outcome and c.outcome != "completed":
        return f"card {c.name!r} {c.outcome.replace('_', ' ')}: 2 shows why, 4 the log"
    if c.outcome == "completed":
        return f"card {c.name!r} completed: 2 shows the results, S on it flies it again"
    return f"press 2, then S to fly card {c.name!r} (asks; preflight runs first)"


def hint_text(s: Snapshot, screen: str) -> str:
    """The next step on ``screen`` ("flight", "card", "parameters", "log", or another)."""
    common = _common(s)
    if common is not None:
        return common
    p = s.params
    if screen == "card":
        c = s.card
        if not c.name:
            return "Up/Down highlight a card, Enter chooses it"
        if c.outcome and c.outcome != "completed":
            why = c.outcome.replace("_", " ")
            return f"{why}: the reason is above; S tries again, Enter chooses another card"
        return f"S flies {c.name!r} (asks; preflight first); Enter chooses another card"
    if screen == "parameters":
        if p.downloading:
            return f"downloading the parameters {p.received}/{p.total or '?'}…"
        if not p.rows:
            return "R downloads the parameter table"
        return "/ searches, E edits the highlighted value, U uploads the staged ones, F diffs"
    if screen == "flights":
        return "Enter opens the highlighted flight, M marks it, C compares it with the marked one"
    if screen == "log":
        return "K filters by kind, / searches, Up/PageUp/Home scroll back, End follows"
    if p.downloading:
        return f"downloading the parameters {p.received}/{p.total or '?'}… ({_card_next(s)})"
    return _card_next(s)
