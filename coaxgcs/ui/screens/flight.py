"""The flight screen: link, vehicle, off-board loop and Figure 9's three signals, live."""

from __future__ import annotations

import numpy as np
from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical

from coaxgcs.console.state import Snapshot
from coaxgcs.console.telemetry import VehicleView
from coaxgcs.ui.screens.base import ConsoleScreen
from coaxgcs.ui.widgets.panels import (
    EventLog,
    Panel,
    controller_text,
    link_text,
    recording_text,
    vehicle_text,
)
from coaxgcs.ui.widgets.plot import Series, TracePlot

ROLL = "dodger_blue1"
REF = "dark_orange"
PWM_COLORS = ("dodger_blue1", "dark_orange", "green3")


def stale_vehicle_text(view: tuple[VehicleView, str]) -> Text:
    """The vehicle panel; with a reason (the link down, the simulator gone) its values are
    marked STALE and dimmed: they are the last ones heard, not the vehicle's state now."""
    vehicle, stale = view
    t = vehicle_text(vehicle)
    if not stale:
        return t
    t.stylize("dim")
    marked = Text(no_wrap=True, overflow="ellipsis")
    marked.append(" STALE ", style="bold reverse yellow")
    marked.append(f" {stale}\n", style="yellow")
    return marked + t


def stale_reason(s: Snapshot) -> str:
    """Why the vehicle values are not current ("" : they are)."""
    if not s.vehicle_stale:
        return ""
    if s.simulator.exited:
        return "simulator exited: its last values"
    age = s.link.heartbeat_age_s
    since = f", last heartbeat {age:.1f} s ago" if age is not None else ""
    return f"link {s.link.state}{since}"


class FlightScreen(ConsoleScreen):
    """Everything needed while flying, readable in 80x24."""

    NAME = "flight"

    def body(self) -> ComposeResult:
        """Panels on the left, plots on the right, the newest events below."""
        with Horizontal(id="flight-main"):
            with Vertical(id="flight-left"):
                self.link_panel = Panel(link_text, id="link-panel")
                self.vehicle_panel = Panel(stale_vehicle_text, id="vehicle-panel")
                self.controller_panel = Panel(controller_text, id="controller-panel")
                self.recording_panel = Panel(recording_text, id="recording-panel")
                yield self.link_panel
                yield self.vehicle_panel
                yield self.controller_panel
                yield self.recording_panel
            with Vertical(id="flight-plots"):
                self.roll_plot = TracePlot("roll °", min_span=2.0, id="roll-plot")
                self.rate_plot = TracePlot(
                    "p °/s", min_span=10.0, value_format="+.1f", id="rate-plot"
                )
                self.pwm_plot = TracePlot(
                    "PWM µs", min_span=20.0, value_format=".0f", id="pwm-plot"
                )
                yield self.roll_plot
                yield self.rate_plot
                yield self.pwm_plot
        self.events = EventLog(id="flight-events")
        yield self.events

    def show_body(self, s: Snapshot) -> None:
        """Draw the panels and plots."""
        self.link_panel.show(s.link)
        self.vehicle_panel.show((s.vehicle, stale_reason(s)))
        self.controller_panel.show(s.controller)
        self.recording_panel.show(s.recording)
        self.events.show(s.events)
        w = s.plots
        if w is None:
            return
        x1 = w.t_end_s if np.isfinite(w.t_end_s) else w.window_s
        x0 = x1 - w.window_s
        note = f"last {w.window_s:g} s, vehicle time"
        self.roll_plot.show(
            [Series("roll", w.roll, ROLL), Series("ref", w.reference, REF)], x0, x1, note
        )
        self.rate_plot.show([Series("p", w.rate, ROLL)], x0, x1)
        self.pwm_plot.show(
            [Series(f"s{k + 1}", w.pwm[:, [0, k + 1]], PWM_COLORS[k]) for k in range(3)], x0, x1
        )
