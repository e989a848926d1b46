"""The console's safing outside a card: :class:`coaxgcs.session.safing.Safing` on a thread.

A card's abort is safed by its own session. An abort with no card running, quitting while
armed, or a link lost while armed between cards are the console's to safe: HOLD (and DISARM
per the abort action) go out at once and again every ``resend_s`` until the vehicle's own
heartbeat or COMMAND_ACK confirms them, or ``give_up_s`` passes. A command sent into an outage
is lost; sending it once is not safing. The outcome is reported as the vehicle confirmed it
(``Safing.summary``), never as what was sent. "HOLD" is the autopilot's own safe mode, through
its adapter (:func:`coaxgcs.session.autopilot_vehicle.vehicle_adapter`): LAND on ArduPilot,
whose custom mode 3, this SITL's HOLD, is AUTO.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from typing import Any

from coaxgcs.console.event_log import EventSink, NoticeSink
from coaxgcs.console.state import SafingView
from coaxgcs.contract.profiles import profile_for_autopilot
from coaxgcs.errors import CoaxgcsError
from coaxgcs.link.runner import LinkRunner
from coaxgcs.session.autopilot_vehicle import VehicleAdapter, vehicle_adapter
from coaxgcs.session.events import (
    CommandResult,
    Disarm,
    SessionAction,
    SessionEvent,
    SetMode,
    Tick,
    VehicleReport,
)
from coaxgcs.session.safing import Safing, SafingConfig
from coaxgcs.wire.codec import mavlink

#: How often the thread looks at the clock while nothing arrives (re-sends are due every 0.25 s).
_POLL_S = 0.05


class ConsoleSafing:
    """Safing over ``link`` on its own thread; :attr:`safing` holds the state, ``on_done`` gets
    it once confirmed or given up (on this thread)."""

    def __init__(
        self,
        link: LinkRunner,
        *,
        disarm: bool,
        config: SafingConfig | None = None,
        on_done: Callable[[Safing], None],
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.link = link
        self.adapter = adapter_for(link)
        self.safing = Safing(
            disarm=disarm, config=config, safe_mode_name=self.adapter.safe_mode_name
        )
        self._on_done = on_done
        self._clock = clock
        self._events: queue.SimpleQueue[SessionEvent] = queue.SimpleQueue()
        self._cancel = threading.Event()
        self.finished = threading.Event()
        self._thread = threading.Thread(target=self._run, name="console-safing", daemon=True)

    def start(self) -> ConsoleSafing:
        """Send HOLD (and DISARM) now and keep at it on the thread."""
        self.link.add_listener(self._on_message)
        self._act(self.safing.start(self._clock()))
        self._thread.start()
        return self

    def cancel(self) -> None:
        """Stop re-sending (a card takes over, or the console closes)."""
        self._cancel.set()

    def join(self, timeout_s: float | None = None) -> bool:
        """Wait for the end; True when it ended."""
        return self.finished.wait(timeout_s)

    # ------------------------------------------------------------------ link thread

    def _on_message(self, msg: Any, _ground_ns: int) -> None:
        v = self.link.vehicle
        if v is None or (msg.get_srcSystem(), msg.get_srcComponent()) != (
            v.system_id,
            v.component_id,
        ):
            return
        kind = msg.get_type()
        now = self._clock()
        if kind == "HEARTBEAT":
            armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            mode = self.adapter.mode_name(int(msg.custom_mode))
            self._events.put(VehicleReport(now, armed, mode))
        elif kind == "COMMAND_ACK":
            if msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
                name = "disarm"
            elif msg.command == mavlink.MAV_CMD_DO_SET_MODE:
                name = "mode:hold"
            else:
                return
            result = mavlink.enums["MAV_RESULT"].get(msg.result)
            detail = result.name if result is not None else f"result {msg.result}"
            accepted = msg.result == mavlink.MAV_RESULT_ACCEPTED
            self._events.put(CommandResult(now, name, accepted, detail))

    # ------------------------------------------------------------------ own thread

    def _run(self) -> None:
        try:
            while not self.safing.done and not self._cancel.is_set():
                try:
                    event: SessionEvent = self._events.get(timeout=_POLL_S)
                except queue.Empty:
                    event = Tick(self._clock())
                self._act(self.safing.handle(event))
        finally:
            self.link.remove_listener(self._on_message)
            self.finished.set()
            if not self._cancel.is_set():
                self._on_done(self.safing)

    def _act(self, actions: list[SessionAction]) -> None:
        for action in actions:
            try:
                if isinstance(action, SetMode):
                    self.link.command_long(
                        mavlink.MAV_CMD_DO_SET_MODE, *self.adapter.mode_params(action.mode)
                    )
                elif isinstance(action, Disarm):
                    self.link.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)
            except CoaxgcsError:
                pass  # no vehicle or a closed link: the next re-send tries again


def adapter_for(link: LinkRunner) -> VehicleAdapter:
    """The autopilot adapter of the vehicle ``link`` found (this SITL's contract before one)."""
    v = link.vehicle
    if v is None:
        return vehicle_adapter(profile_for_autopilot(-1))
    return vehicle_adapter(profile_for_autopilot(v.autopilot), mav_type=v.mav_type)


def safe_mode_name(link: LinkRunner | None) -> str:
    """The vehicle's own name of the safe state: HOLD on this SITL, LAND on ArduPilot."""
    v = link.vehicle if link is not None else None
    return profile_for_autopilot(-1 if v is None else v.autopilot).safe_mode_name


class SafingDesk:
    """The console's safing outside a card: the one running (:attr:`current`) or the last.

    One at a time: asked again while one runs, it is that one. ``disarms`` says whether the
    abort action is HOLD + DISARM; the outcome goes to ``event`` and ``notify``.
    """

    def __init__(
        self,
        *,
        give_up_s: float,
        disarms: Callable[[], bool],
        event: EventSink,
        notify: NoticeSink,
    ) -> None:
        self.current: ConsoleSafing | None = None
        self._give_up_s = give_up_s
        self._disarms = disarms
        self._event = event
        self._notify = notify

    def active(self) -> bool:
        """A safing is re-sending, not yet confirmed or given up."""
        return self.current is not None and not self.current.finished.is_set()

    def start(self, link: LinkRunner | None, reason: str) -> ConsoleSafing | None:
        """HOLD (+ DISARM) re-sent until confirmed; the safing already running if there is
        one; None without a vehicle to send to."""
        if link is None or link.vehicle is None:
            return None
        if self.current is not None and not self.current.finished.is_set():
            return self.current
        disarm = self._disarms()
        hold = safe_mode_name(link)
        self._event("safing", f"{reason}: {hold}{' + DISARM' if disarm else ''} until confirmed", 4)
        self.current = ConsoleSafing(
            link,
            disarm=disarm,
            config=SafingConfig(give_up_s=self._give_up_s),
            on_done=self._done,
        ).start()
        return self.current

    def _done(self, safing: Safing) -> None:
        self._event("safing", safing.summary, 6 if safing.confirmed else 2)
        if safing.confirmed:
            self._notify(f"safe state: {safing.summary}", "information")
        else:
            self._notify(f"SAFE STATE NOT CONFIRMED: {safing.summary}", "error")

    def view(self) -> SafingView:
        """Running, or how the last one ended."""
        safing = self.current
        if safing is None:
            return SafingView()
        active = not safing.finished.is_set()
        return SafingView(active, safing.safing.summary, safing.safing.confirmed)

    def close(self) -> None:
        """Wait what is left of a short wait for a safing under way, then stop it."""
        safing = self.current
        if safing is not None and not safing.finished.is_set():
            # Quitting waits for it in the UI; here only what is left of a short wait.
            safing.join(5.0)
            safing.cancel()
