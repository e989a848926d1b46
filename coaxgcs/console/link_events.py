"""What the link tells the console: its state, outages, and lines for the event log.

The link runner's events (vehicle found, link lost and regained, mode changes, STATUSTEXT) are
queued on its thread and drained at each snapshot into the link's state (``starting``,
``connecting``, ``up``, ``lost``), the outage count, notifications and log lines, in the words of
the console log's own records (:func:`~coaxgcs.recorder.tap.event_record`). COMMAND_ACKs are
logged as they arrive.
"""

from __future__ import annotations

import queue
from collections.abc import Callable
from typing import Any

from coaxgcs.console.event_log import EventLog
from coaxgcs.console.state import LinkState
from coaxgcs.console.views import enum_name
from coaxgcs.contract.profiles import profile_for_autopilot
from coaxgcs.link.runner import LinkRunner
from coaxgcs.recorder.tap import event_record
from coaxgcs.wire.codec import mavlink
from coaxgcs.wire.events import LinkLost, LinkRegained, ModeChanged, StatusText, VehicleFound


class LinkWatch:
    """The link's state as the console shows it; ``on_lost`` is called at each outage."""

    def __init__(self, log: EventLog, *, on_lost: Callable[[], None]) -> None:
        self._log = log
        self._on_lost = on_lost
        self.link: LinkRunner | None = None
        self.state: LinkState = "starting"
        self.outages = 0
        self._queue: queue.SimpleQueue[tuple[int, Any]] | None = None

    def attach(self, link: LinkRunner) -> None:
        """Listen to ``link`` (before it starts): the console is connecting."""
        self.link = link
        self.state = "connecting"
        link.add_listener(self._on_ack)
        self._queue = link.subscribe()

    def heard(self) -> bool:
        """The link is up and has found its vehicle."""
        return self.state == "up" and self.link is not None and self.link.vehicle is not None

    def mode_name(self, custom_mode: int) -> str:
        """The vehicle's mode name for ``custom_mode``, from its autopilot's profile."""
        v = self.link.vehicle if self.link is not None else None
        if v is None:
            return profile_for_autopilot(-1).mode_name(custom_mode)
        return profile_for_autopilot(v.autopilot).mode_name(custom_mode, v.mav_type)

    def _on_ack(self, msg: Any, _ground_ns: int) -> None:
        if msg.get_type() != "COMMAND_ACK":
            return
        cmd = enum_name("MAV_CMD", int(msg.command))
        result = enum_name("MAV_RESULT", int(msg.result))
        ok = msg.result == mavlink.MAV_RESULT_ACCEPTED
        self._log.add("ack", f"{cmd}: {result}", 6 if ok else 4)

    def drain(self) -> None:
        """Take in every event the link queued since the last call."""
        q = self._queue
        if q is None:
            return
        while True:
            try:
                ground_ns, ev = q.get_nowait()
            except queue.Empty:
                return
            if isinstance(ev, VehicleFound):
                self.state = "up"
            elif isinstance(ev, LinkLost):
                self.state = "lost"
                self.outages += 1
                self._log.notify(f"LINK LOST: no heartbeat for {ev.silence_s:.1f} s", "error")
                self._on_lost()
            elif isinstance(ev, LinkRegained):
                self.state = "up"
                self._log.notify(f"link back after {ev.outage_s:.1f} s", "information")
            rec = event_record(ev)
            if isinstance(ev, ModeChanged) and rec is not None:
                state = "armed" if ev.armed else "disarmed"
                rec = {**rec, "text": f"{state}, {self.mode_name(ev.custom_mode)}"}
            if rec is not None:
                kind = "statustext" if isinstance(ev, StatusText) else rec["kind"]
                self._log.add_at(ground_ns / 1e9, kind, rec["text"], int(rec["severity"]))
