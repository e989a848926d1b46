"""Building the console's views from live objects: the link, a card (chosen or flying).

Pure functions of what they are given (and the monotonic clock for a flying card's run time);
the engine calls them when it builds a :class:`~coaxgcs.console.state.Snapshot`.
"""

from __future__ import annotations

import math
import time

import numpy as np

from coaxgcs.console.card_run import CardRun
from coaxgcs.console.figure9_view import thin_rows
from coaxgcs.console.state import CardView, CheckLine, LinkState, LinkView
from coaxgcs.link.runner import LinkRunner
from coaxgcs.session.card import Segment, StepCard
from coaxgcs.session.timeline import Maneuver, StepSequence
from coaxgcs.wire.codec import mavlink

#: Points of a card's reference drawn on the card screen.
TIMELINE_POINTS = 400


def enum_name(enum: str, value: int | None) -> str:
    """A MAVLink enum value's name without the enum's prefix ("-": none; the number: unknown)."""
    if value is None:
        return "-"
    entry = mavlink.enums[enum].get(value)
    if entry is None:
        return str(value)
    name: str = entry.name
    return name.removeprefix(enum + "_")


def link_view(
    link: LinkRunner | None,
    *,
    connection: str,
    state: LinkState,
    signing: str,
    outages: int,
) -> LinkView:
    """The link's health as the console shows it (``state`` is the engine's: a lost heartbeat
    turns an "up" into "lost" here)."""
    if link is None:
        return LinkView(connection=connection, state="starting", signing=signing)
    h = link.health()
    v = link.vehicle
    if state == "up" and not link.link_up:
        state = "lost"
    detail = link.last_error or ""
    return LinkView(
        connection=connection,
        state=state,
        vehicle=(v.system_id, v.component_id) if v else None,
        vehicle_type=enum_name("MAV_TYPE", v.mav_type if v else None),
        autopilot=enum_name("MAV_AUTOPILOT", v.autopilot if v else None),
        heartbeat_age_s=h.heartbeat_age_s,
        rates_hz=dict(h.rates_hz),
        requested_hz=dict(h.requested_hz),
        rx_msgs_per_s=h.rx_msgs_per_s,
        seq_lost=h.seq_lost_total,
        loss_percent=h.seq_loss_percent,
        bad_crc=h.bad_crc_total,
        bad_signature=h.bad_signature_total,
        latency_ms=None if h.latency_s is None else h.latency_s * 1e3,
        signing=signing,
        reconnects=h.reconnects_total,
        outages=outages,
        detail=detail if state != "up" else "",
    )


class CardViews:
    """The card screen's views; a card's reference timeline is computed once per card."""

    def __init__(self) -> None:
        self._timelines: dict[int, np.ndarray] = {}
        #: Per card run, its roll response converted so far: (samples converted, rows).
        self._responses: dict[int, tuple[int, np.ndarray]] = {}

    def response(self, run: CardRun) -> np.ndarray:
        """``(card time, roll in degrees)`` rows of the run's attitude samples so far, thinned
        for drawing (only the samples added since the last call are converted)."""
        key = id(run)
        done, rows = self._responses.get(key, (0, np.zeros((0, 2))))
        samples = run.watch.samples
        n = len(samples)
        if n > done:
            new = np.array(samples[done:n], dtype=float).reshape(-1, 4)
            rows = np.vstack([rows, np.column_stack([new[:, 0], np.degrees(new[:, 1])])])
            self._responses = {key: (n, rows)}  # only the newest run is kept
        return thin_rows(rows)

    def timeline(self, card: StepCard) -> np.ndarray:
        """``(t, roll reference in degrees)`` rows over the card's length."""
        key = id(card)
        if key not in self._timelines:
            seq = StepSequence(card)
            t = np.linspace(0.0, max(seq.end_s, 0.1), TIMELINE_POINTS)
            self._timelines[key] = np.column_stack([t, np.degrees(seq.sample(t)[:, 0])])
        return self._timelines[key]

    def flying(self, run: CardRun) -> CardView:
        """A card being flown or flown last: phase, checks, marks, per-step rows, files."""
        res = run.result
        session = run.session
        if session.armed_at_s is not None and run.phase != "done":
            run_time = session.run_time_s(time.monotonic())
        elif res and res.outcome == "completed":
            run_time = session.sequence.end_s
        else:  # an aborted card's progress stays where it stopped
            run_time = run.flown_s()
        return CardView(
            path=run.card_path,
            name=run.card.name,
            description=run.card.description,
            mode=run.card.mode,
            phase=run.phase,
            run_time_s=run_time,
            end_s=session.sequence.end_s,
            checks=run.check_lines(),
            marks=tuple(run.marks[-12:]),
            steps=run.step_rows(),
            outcome=session.outcome,
            reason=session.reason,
            timeline=self.timeline(run.card),
            maneuvers=maneuvers(run.card),
            log_path=str(run.log_path),
            figure_paths=run.figure_paths,
            limits=run.card.limits.describe(),
            response_deg=self.response(run),
            figure9=run.figure9,
            figure9_error=run.figure9_error,
        )

    def chosen(self, card: StepCard, path: str) -> CardView:
        """A card chosen and not flown yet: its checks still to run, its maneuvers."""
        from coaxgcs.session.machine import preflight_checks

        return CardView(
            path=path,
            name=card.name,
            description=card.description,
            mode=card.mode,
            end_s=StepSequence(card).end_s,
            checks=tuple(CheckLine(n, None) for n in preflight_checks(card)),
            timeline=self.timeline(card),
            maneuvers=maneuvers(card),
            limits=card.limits.describe(),
        )


def segment_size(m: Maneuver, seg: Segment) -> str:
    """What a maneuver does, in degrees: a step or ramp's levels, a doublet's or 3-2-1-1's
    amplitude (around the level it starts from), a chirp's amplitude and sweep."""
    base = math.degrees(m.from_rad)
    about = f" at {base:+.1f}" if abs(base) >= 0.05 else ""
    amp = math.degrees(abs(seg.amplitude or 0.0))
    if m.kind in ("step", "ramp"):
        return f"{base:+.1f}→{math.degrees(m.to_rad):+.1f}°"
    if m.kind == "chirp":
        f0, f1 = seg.start_frequency_hz or 0.0, seg.end_frequency_hz or 0.0
        return f"±{amp:.1f}°{about} {f0:g}-{f1:g}Hz"
    return f"±{amp:.1f}°{about}"


def maneuvers(card: StepCard) -> tuple[str, ...]:
    """One line per maneuver of the card: its card times, its size in degrees, then its axis and
    kind (numbers first, so a narrow column cuts the name, never a number)."""
    seq = StepSequence(card)
    return tuple(
        f"{m.start_s:4.1f}-{m.end_s:4.1f} {segment_size(m, card.segments(m.axis)[m.index])} "
        f"{m.axis} {m.kind}"
        for m in seq.maneuvers
    )
