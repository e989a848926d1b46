"""Put the vehicle into its safe state and keep at it until the vehicle itself confirms it.

Sans-IO, like the session machine: :class:`Safing` takes the session's events (heartbeats as
:class:`VehicleReport`, acks as :class:`CommandResult`, :class:`Tick`, anything else heard from
the vehicle) and returns the commands to (re-)send (:class:`SetMode` ``"hold"`` and
:class:`Disarm`). A command sent into a link outage is lost, so every command the vehicle has
not confirmed goes out again every ``resend_s`` until it is confirmed or ``give_up_s`` have
passed. Confirmation comes only from the vehicle's own reports: a heartbeat showing HOLD
(and disarmed), or an accepting COMMAND_ACK of the command.

Driving it (the session machine does this in its safing phase; the console does the same for
an abort without a card)::

    safing = Safing(disarm=True, config=SafingConfig(give_up_s=30.0))
    send(safing.start(now))                    # SetMode("hold"), Disarm()
    while not safing.done:
        send(safing.handle(next_event()))      # re-sends while unconfirmed, [] otherwise
    print(safing.summary)                      # "vehicle confirmed HOLD + disarmed at +2.3 s"
    ok = safing.confirmed

``summary`` is true to what is known: "vehicle state unknown: link still down after 30 s"
when nothing was heard from the vehicle since the safing began.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from coaxgcs.session.card import require_positive_fields
from coaxgcs.session.events import (
    AttitudeSample,
    CommandResult,
    Disarm,
    SessionAction,
    SessionEvent,
    SetMode,
    VehicleMode,
    VehicleReport,
)


@dataclass(frozen=True)
class SafingConfig:
    """How often unconfirmed safing commands go out again, and when to stop trying (s)."""

    resend_s: float = 0.25
    give_up_s: float = 30.0

    def __post_init__(self) -> None:
        require_positive_fields(self)


class Safing:
    """HOLD (and DISARM unless ``disarm`` is False), re-sent until confirmed; see the module.

    ``safe_mode_name`` is what the session's "hold" is on the vehicle (the autopilot profile's
    safe mode: HOLD on this SITL, LAND on ArduPilot); the summary names it."""

    def __init__(
        self,
        *,
        disarm: bool = True,
        config: SafingConfig | None = None,
        safe_mode_name: str = "HOLD",
    ) -> None:
        self.disarm = disarm
        self.safe_mode_name = safe_mode_name
        self.config = config or SafingConfig()
        self.started_s: float | None = None
        self.hold_confirmed_s: float | None = None
        self.disarm_confirmed_s: float | None = None
        self.gave_up_s: float | None = None
        #: The last time anything was heard from the vehicle after the start (None: nothing).
        self.last_heard_s: float | None = None
        self.last_report: VehicleReport | None = None
        self.refusals: dict[str, str] = {}  # command -> the vehicle's reason, if it refused
        self.sent = {"hold": 0, "disarm": 0}
        self._next_send_s = math.inf

    # ------------------------------------------------------------------ state

    @property
    def confirmed(self) -> bool:
        """The vehicle confirmed every safing command."""
        return self.hold_confirmed_s is not None and (
            not self.disarm or self.disarm_confirmed_s is not None
        )

    @property
    def done(self) -> bool:
        """Confirmed, or given up."""
        return self.confirmed or self.gave_up_s is not None

    @property
    def confirmed_after_s(self) -> float | None:
        """Seconds from the start until the last confirmation (None while unconfirmed)."""
        if not self.confirmed or self.started_s is None:
            return None
        times = [self.hold_confirmed_s, self.disarm_confirmed_s if self.disarm else None]
        return max(t for t in times if t is not None) - self.started_s

    @property
    def summary(self) -> str:
        """One line saying what the vehicle confirmed, or what is not known."""
        mode = self.safe_mode_name
        what = f"{mode} + disarmed" if self.disarm else f"{mode} (armed, as the card asks)"
        after = self.confirmed_after_s
        if after is not None:
            return f"vehicle confirmed {what} at +{after:.1f} s"
        if self.started_s is None:
            return "safing not started"
        if self.gave_up_s is None:
            return f"waiting for the vehicle to confirm {what}"
        w = self.gave_up_s - self.started_s
        waited = f"{w:.0f}" if w >= 10 else f"{w:.1f}"
        if self.last_heard_s is None:
            return f"vehicle state unknown: link still down after {waited} s"
        missing = []
        if self.hold_confirmed_s is None:
            missing.append(self.safe_mode_name)
        if self.disarm and self.disarm_confirmed_s is None:
            missing.append("disarm")
        refused = "; ".join(f"{c} refused: {why}" for c, why in sorted(self.refusals.items()))
        rep = self.last_report
        last = "" if rep is None else f"; last heartbeat: {'armed' if rep.armed else 'disarmed'}"
        last += "" if rep is None else f", {rep.mode}"
        text = f"vehicle did not confirm {' and '.join(missing)} within {waited} s"
        return text + (f" ({refused})" if refused else "") + last

    # ------------------------------------------------------------------ inputs

    def start(self, now_s: float) -> list[SessionAction]:
        """Begin: the commands to send now."""
        if self.started_s is not None:
            raise RuntimeError("safing starts once")
        self.started_s = now_s
        return self._send_unconfirmed(now_s)

    def handle(self, event: SessionEvent) -> list[SessionAction]:
        """One event: what to (re-)send now ([] when nothing is due or all is confirmed)."""
        if self.started_s is None or self.done:
            return []
        now = event.now_s
        if isinstance(event, VehicleReport | CommandResult | AttitudeSample):
            self.last_heard_s = now
        if isinstance(event, VehicleReport):
            self.last_report = event
            self._on_heartbeat(now, event.mode, event.armed)
        elif isinstance(event, CommandResult):
            self._on_ack(event)
        if self.done:
            return []
        if now - self.started_s >= self.config.give_up_s:
            self.gave_up_s = now
            return []
        if now >= self._next_send_s:
            return self._send_unconfirmed(now)
        return []

    # ------------------------------------------------------------------ internals

    def _on_heartbeat(self, now: float, mode: VehicleMode, armed: bool) -> None:
        if mode == "hold" and self.hold_confirmed_s is None:
            self.hold_confirmed_s = now
        if self.disarm and not armed and self.disarm_confirmed_s is None:
            self.disarm_confirmed_s = now

    def _on_ack(self, event: CommandResult) -> None:
        if event.command == "mode:hold":
            if event.accepted:
                if self.hold_confirmed_s is None:
                    self.hold_confirmed_s = event.now_s
            else:
                self.refusals["hold"] = event.detail or "no reason given"
        elif event.command == "disarm" and self.disarm:
            if event.accepted:
                if self.disarm_confirmed_s is None:
                    self.disarm_confirmed_s = event.now_s
            else:
                self.refusals["disarm"] = event.detail or "no reason given"

    def _send_unconfirmed(self, now: float) -> list[SessionAction]:
        out: list[SessionAction] = []
        if self.hold_confirmed_s is None:
            out.append(SetMode("hold"))
            self.sent["hold"] += 1
        if self.disarm and self.disarm_confirmed_s is None:
            out.append(Disarm())
            self.sent["disarm"] += 1
        self._next_send_s = now + self.config.resend_s
        return out
