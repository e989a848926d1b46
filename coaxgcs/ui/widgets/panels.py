"""Text panels that render one part of a snapshot: link, vehicle, controller, recording, events.

Each ``*_text`` function is pure (a view in, Rich text out); each panel is a Static that calls
it in :meth:`show` and skips the update when nothing it shows has changed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import VerticalScroll
from textual.widgets import Static

from coaxgcs.console.state import ControllerView, EventLine, LinkView, RecordingView
from coaxgcs.console.telemetry import VehicleView
from coaxgcs.wording import plural

_SEVERITY_STYLE = {0: "bold red", 1: "bold red", 2: "bold red", 3: "red", 4: "yellow", 5: ""}


def _f(v: float | None, fmt: str, unit: str = "") -> str:
    if v is None or not math.isfinite(v):
        return "-"
    return f"{v:{fmt}}{unit}"


def _short(name: str) -> str:
    return {"ATTITUDE": "att", "SERVO_OUTPUT_RAW": "servo", "ATTITUDE_TARGET": "target"}.get(
        name, name.lower()
    )


def link_text(v: LinkView) -> Text:
    """Connection, vehicle, heartbeat age, rates against requested, losses, latency, signing."""
    t = Text(no_wrap=True, overflow="ellipsis")
    state_style = {"up": "bold green", "lost": "bold reverse red"}.get(v.state, "bold yellow")
    t.append("LINK", style="bold")
    t.append(f" {v.state.upper()} ", style=state_style)
    t.append(f" {v.connection}\n")
    who = f"{v.vehicle[0]}/{v.vehicle[1]}" if v.vehicle else "-"
    t.append(f"{who} {v.vehicle_type} {v.autopilot} hb {_f(v.heartbeat_age_s, '.1f', 's')}")
    t.append(f" sign {v.signing}\n")
    rates = []
    for name, want in v.requested_hz.items():
        got = v.rates_hz.get(name, 0.0)
        style = "" if got >= 0.8 * want else "yellow"
        rates.append((f"{_short(name)} {got:.0f}/{want:.0f}", style))
    t.append("Hz ")
    for text, style in rates:
        t.append(text + "  ", style=style)
    t.append("\n")
    t.append(f"lost {v.seq_lost} ({v.loss_percent:.1f}%) ")
    t.append(f"crc {v.bad_crc} ", style="yellow" if v.bad_crc else "")
    t.append(f"sig {v.bad_signature} ", style="red" if v.bad_signature else "")
    # Two lines: on one, the left column's 46 cells cut the outage count at 80x24.
    t.append(f"rtt {_f(v.latency_ms, '.1f', 'ms')}\n")
    t.append(f"outages {v.outages}  rx {v.rx_msgs_per_s:.0f} msg/s")
    if v.detail:
        t.append(f"\n{v.detail}", style="yellow")
    return t


def _tri(v: tuple[float, ...] | None, fmt: str) -> str:
    return " ".join(f"{x:{fmt}}" for x in v) if v else "-"


def vehicle_text(v: VehicleView) -> Text:
    """Armed, mode, attitude and body rates with units, PWM, on-board controller internals."""
    t = Text(no_wrap=True, overflow="ellipsis")
    t.append("VEHICLE", style="bold")
    t.append(
        " ARMED " if v.armed else " disarmed ", style="bold reverse red" if v.armed else "green"
    )
    t.append(f" {v.mode} t {_f(v.vehicle_time_s, '.1f', 's')}\n")
    if v.attitude_deg:
        r, p, y = v.attitude_deg
        t.append(f"roll {r:+6.2f}° pitch {p:+6.2f}° yaw {y:+7.2f}°\n")
    else:
        t.append("attitude -\n")
    t.append(f"p q r {_tri(v.rates_deg_s, '+6.1f')} °/s\n")
    t.append(f"PWM {_tri(v.pwm_us, 'd') if v.pwm_us else '-'} µs\n")
    t.append(
        f"on-board ref {_tri(v.target_deg, '+.1f')}° plan {_tri(v.target_rates_deg_s, '+.0f')}°/s"
    )
    return t


def controller_text(c: ControllerView) -> Text:
    """The off-board loop: solve time, status, failures, d_hat, artificial steady state."""
    t = Text(no_wrap=True, overflow="ellipsis")
    t.append("OFF-BOARD ", style="bold")
    if not c.active and c.cycles == 0:
        t.append("idle (off-board cards only)", style="dim")
        return t
    t.append("active" if c.active else "stopped", style="green" if c.active else "dim")
    t.append(f"  cycles {c.cycles} sent {c.sent}\n")
    t.append(f"solve {_f(c.solve_time_ms, '.2f', ' ms')} latency {_f(c.latency_ms, '.1f', ' ms')} ")
    t.append(f"status {c.status}\n", style="" if c.ok else "yellow")
    bad = c.fallbacks + c.guarded + c.stale
    t.append(
        f"fallbacks {c.fallbacks} guarded {c.guarded} stale {c.stale}\n",
        style="yellow" if bad else "",
    )
    t.append(f"d_hat {_tri(c.d_hat_rad_s2, '+.2f')} rad/s²\n")
    if c.x_s:
        ang = tuple(math.degrees(a) for a in c.x_s[:3])
        rates = tuple(math.degrees(a) for a in c.x_s[3:6])
        t.append(f"x_s {_tri(ang, '+.2f')}° {_tri(rates, '+.1f')}°/s")
    else:
        t.append("x_s -")
    return t


def recording_text(r: RecordingView) -> Text:
    """The log file, its size and message count, drops."""
    t = Text(no_wrap=True, overflow="ellipsis")
    t.append("REC ", style="bold")
    if not r.path:
        t.append("not recording", style="dim")
        return t
    t.append(f"{r.path}\n")
    t.append(f"{r.size_bytes / 1e6:.2f} MB  {plural(r.written, 'msg')}  queued {r.queued}  ")
    t.append(f"drops {r.dropped}", style="bold red" if r.dropped else "green")
    return t


def clock(unix_s: float) -> str:
    """UTC wall time ``HH:MM:SS.s`` (the log's clock; unambiguous across time zones)."""
    tm = time.gmtime(unix_s)
    return f"{tm.tm_hour:02d}:{tm.tm_min:02d}:{tm.tm_sec:02d}.{int(unix_s * 10) % 10}"


def events_text(events: Sequence[EventLine], lines: int) -> Text:
    """The newest ``lines`` events, oldest first."""
    t = Text(no_wrap=True, overflow="ellipsis")
    shown = list(events)[-lines:] if lines > 0 else []
    for i, e in enumerate(shown):
        t.append(clock(e.unix_s) + " ", style="dim")
        t.append(f"{e.kind:<13} ", style="bold" if e.severity <= 4 else "")
        t.append(e.text, style=_SEVERITY_STYLE.get(e.severity, ""))
        if i < len(shown) - 1:
            t.append("\n")
    return t


class Panel(Static):
    """A Static redrawn from a view with ``render_fn``, only when the view changed."""

    def __init__(self, render_fn: Callable[[Any], Text], *, id: str | None = None) -> None:
        super().__init__(id=id)
        self._render_fn = render_fn
        self._last: Any = object()

    def show(self, view: Any) -> None:
        """Draw ``view`` (skipped when equal to the last one)."""
        if view == self._last:
            return
        self._last = view
        self.update(self._render_fn(view))


class EventLog(Static):
    """The newest events that fit in the widget's height."""

    def show(self, events: Sequence[EventLine]) -> None:
        """Draw the newest events."""
        key = (len(events), events[-1] if events else None, self.size.height)
        if key == getattr(self, "_key", None):
            return
        self._key = key
        self.update(events_text(events, max(self.size.height, 1)))


class ScrollingEventLog(VerticalScroll):
    """Every event kept, oldest first, scrolled with the keys (Up, PageUp, Home, ...) and the
    mouse wheel; it follows the newest events while scrolled to the end."""

    def compose(self) -> ComposeResult:
        """One text with every line."""
        self.lines = Static("", classes="event-lines")
        yield self.lines

    def show(self, events: Sequence[EventLine], *, force: bool = False) -> None:
        """Draw ``events`` (only when they changed, or ``force``); stay at the end if it was
        there. The change is judged by the length and the newest line: a caller that filters
        the events differently passes ``force``, since another filter can give both with other
        lines."""
        key = (len(events), events[-1] if events else None)
        if not force and key == getattr(self, "_key", None):
            return
        self._key = key
        following = self.scroll_y >= self.max_scroll_y
        self.lines.update(events_text(events, len(events)))
        if following:
            self.call_after_refresh(self.scroll_end, animate=False)
