"""The ground station's side of the link as a sans-IO state machine.

:class:`LinkProtocol` takes decoded messages (``receive``), undecodable frames (``bad_frame``)
and the passing of time (``poll``), each with the current time ``now`` in seconds from any
monotonic clock, and answers with events (:mod:`coaxgcs.wire.events`). Messages it wants sent
pile up in :meth:`LinkProtocol.take_outgoing`; whoever owns the socket sends them. No sockets,
threads or clocks here, so every timeout and retry is tested with a fake clock.

What it does: finds the vehicle from its heartbeat (system *and* component id), sends the ground
station's HEARTBEAT at 1 Hz, declares the link lost after ``link_timeout_s`` of silence and
regained at the next heartbeat, requests message intervals (again after every regain, since a
restarted vehicle forgets them) and checks the achieved rates (asking again for a rate that falls
short: another ground station may have changed it), measures the TIMESYNC round trip,
counts sequence losses and bad frames.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from coaxgcs.link.health import LinkHealth, RateMeter, SequenceTracker
from coaxgcs.wire.codec import mavlink, message_header
from coaxgcs.wire.events import (
    IntervalRequestResult,
    LinkEvent,
    LinkLost,
    LinkRegained,
    ModeChanged,
    RateShortfall,
    StatusText,
    VehicleFound,
)
from coaxgcs.wire.samples import vehicle_time_s
from controller.params import InvalidParameter

#: What a session needs unless told otherwise (DESIGN.md): attitude and servo outputs at 100 Hz.
DEFAULT_INTERVALS_HZ: dict[str, float] = {"ATTITUDE": 100.0, "SERVO_OUTPUT_RAW": 100.0}
_STATUSTEXT_CHUNK = 50


@dataclass(frozen=True)
class LinkConfig:
    """Timing of the link; all times in seconds."""

    link_timeout_s: float = 3.0
    heartbeat_interval_s: float = 1.0
    timesync_interval_s: float = 1.0
    #: Message name -> rate asked with MAV_CMD_SET_MESSAGE_INTERVAL (empty: ask for nothing).
    intervals_hz: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_INTERVALS_HZ))
    interval_retry_s: float = 1.0
    interval_attempts: int = 3
    #: A rate below (1 - tolerance) x requested is a shortfall.
    rate_tolerance: float = 0.2
    rate_window_s: float = 1.0
    #: Talk only to this vehicle (None: the first autopilot heard).
    target_system: int | None = None
    target_component: int | None = None
    #: Our own ids (255/190 is what MAVProxy and QGroundControl use).
    source_system: int = 255
    source_component: int = mavlink.MAV_COMP_ID_MISSIONPLANNER

    def __post_init__(self) -> None:
        for name in ("link_timeout_s", "heartbeat_interval_s", "timesync_interval_s"):
            if not getattr(self, name) > 0:
                raise InvalidParameter(name, f"expected a positive time, got {getattr(self, name)}")
        for msg, hz in self.intervals_hz.items():
            if getattr(mavlink, f"MAVLINK_MSG_ID_{msg}", None) is None:
                raise InvalidParameter("intervals_hz", f"unknown MAVLink message {msg!r}")
            if not 0 < hz <= 1000:
                raise InvalidParameter("intervals_hz", f"{msg}: expected 0 < rate <= 1000 Hz")
        if not 0 <= self.rate_tolerance < 1:
            raise InvalidParameter("rate_tolerance", "expected a share in [0, 1)")


@dataclass
class _IntervalRequest:
    message: str
    rate_hz: float
    attempts: int = 0
    sent_at: float | None = None
    done: bool = False


def _gcs_heartbeat() -> Any:
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE, 3
    )


class LinkProtocol:
    """The link's state: which vehicle, is it alive, how healthy is the link."""

    def __init__(self, config: LinkConfig | None = None) -> None:
        self.config = config or LinkConfig()
        self.vehicle: tuple[int, int] | None = None
        self.vehicle_type: int | None = None
        self.vehicle_autopilot: int | None = None
        self.link_up = False
        self.reconnects = 0
        self.bad_crc = 0
        self.bad_signature = 0
        self.latency_s: float | None = None
        self.rates = RateMeter(self.config.rate_window_s)
        self.sequence = SequenceTracker()
        self._tx = RateMeter(self.config.rate_window_s)
        self._outgoing: list[Any] = []
        self._last_heartbeat: float | None = None
        self._lost_at: float | None = None
        self._next_heartbeat = 0.0
        self._next_timesync = 0.0
        self._intervals: list[_IntervalRequest] = []
        self._shortfall: set[str] = set()
        self._rates_checked_after: float | None = None
        # Start of the rate window being counted, and of the last one closed (None: unknown).
        self._window_start: float | None = None
        self._closed_window_start: float | None = None
        self._mode: tuple[bool, int, int] | None = None
        self._text_chunks: dict[int, list[str]] = {}

    # ------------------------------------------------------------------ inputs

    def receive(self, msg: Any, now: float) -> list[LinkEvent]:
        """One decoded message from the link."""
        events: list[LinkEvent] = []
        # Sender and sequence from the frame's own header: also right for a frame outside the
        # dialect, whose decoded sender and sequence read 0 (it still counts as received).
        header = message_header(msg)
        src = header[:2] if header else (msg.get_srcSystem(), msg.get_srcComponent())
        name = msg.get_type()
        if name == "HEARTBEAT" and self._is_our_vehicle_heartbeat(msg, src):
            events.extend(self._on_vehicle_heartbeat(msg, src, now))
        if self.vehicle is None or src != self.vehicle:
            if name == "TIMESYNC":
                self._on_timesync(msg, now)  # a router or companion may answer for the vehicle
            return events
        self.sequence.observe(src[0], src[1], header.seq if header else msg.get_seq())
        self.rates.count(name, now, len(msg.get_msgbuf()), vehicle_time_s(msg))
        if name == "COMMAND_ACK":
            events.extend(self._on_command_ack(msg, now))
        elif name == "TIMESYNC":
            self._on_timesync(msg, now)
        elif name == "STATUSTEXT":
            text = self._statustext(msg)
            if text is not None:
                events.append(StatusText(msg.severity, text))
        return events

    def bad_frame(self, reason: str) -> None:
        """A frame that failed to decode (pymavlink's BAD_DATA): counted and dropped."""
        if "signature" in reason.lower():
            self.bad_signature += 1
        else:
            self.bad_crc += 1

    def poll(self, now: float) -> list[LinkEvent]:
        """Let time pass: heartbeats, timeouts, retries, rate checks."""
        events: list[LinkEvent] = []
        cfg = self.config
        if now >= self._next_heartbeat:
            self._send(_gcs_heartbeat(), now)
            self._next_heartbeat = now + cfg.heartbeat_interval_s
        if self.link_up and self._last_heartbeat is not None:
            silence = now - self._last_heartbeat
            if silence > cfg.link_timeout_s:
                self.link_up = False
                self._lost_at = now
                self.sequence.forget()
                self.rates.reset()
                self._window_start = self._closed_window_start = None
                self._shortfall.clear()
                events.append(LinkLost(silence))
        if not self.link_up:
            return events
        if now >= self._next_timesync:
            self._send(mavlink.MAVLink_timesync_message(0, self._stamp(now)), now)
            self._next_timesync = now + cfg.timesync_interval_s
        self._send_interval_requests(now, events)
        if self._rates_checked_after is None and all(r.done for r in self._intervals):
            # Rates are judged on full windows that start after the last answer.
            self._rates_checked_after = now
        if self.rates.tick(now):
            self._closed_window_start, self._window_start = self._window_start, now
            events.extend(self._check_rates(now))
        self._tx.tick(now)
        return events

    def take_outgoing(self) -> list[Any]:
        """Messages to send, in order; the list is handed over (and emptied here)."""
        out, self._outgoing = self._outgoing, []
        return out

    def send(self, msg: Any, now: float) -> None:
        """Queue a message of the caller's (a command, a parameter request) behind ours."""
        self._send(msg, now)

    def count_sent(self, msg: Any, now: float) -> None:
        """A message the caller wrote itself (not through :meth:`take_outgoing`): counted."""
        self._tx.count(msg.get_type() if hasattr(msg, "get_type") else "?", now)

    def health(self, now: float) -> LinkHealth:
        """A snapshot of the measurements."""
        age = None if self._last_heartbeat is None else now - self._last_heartbeat
        return LinkHealth(
            time_s=now,
            link_up=self.link_up,
            vehicle=self.vehicle,
            heartbeat_age_s=age,
            rx_msgs_per_s=self.rates.total_per_s,
            rx_bytes_per_s=self.rates.bytes_per_s,
            tx_msgs_per_s=self._tx.total_per_s,
            rates_hz=dict(self.rates.rates_hz),
            requested_hz=dict(self.config.intervals_hz),
            seq_lost_total=self.sequence.lost,
            seq_loss_percent=self.sequence.loss_percent,
            bad_crc_total=self.bad_crc,
            bad_signature_total=self.bad_signature,
            latency_s=self.latency_s,
            reconnects_total=self.reconnects,
            rates_measured=self.rates_measured,
        )

    def request_intervals(self, intervals_hz: Mapping[str, float]) -> None:
        """Ask for these message rates from now on (and after every regain), in place of the
        configured rates of the same messages; the other messages keep theirs.

        Only messages whose rate changes are asked again; the rates are judged afresh once the
        answers are in (:attr:`rates_measured`). :class:`InvalidParameter` for an unknown message
        or a rate out of range, before anything changes.
        """
        current = self.config.intervals_hz
        changed = {m: float(hz) for m, hz in intervals_hz.items() if current.get(m) != hz}
        if not changed:
            return
        self.config = dataclasses.replace(self.config, intervals_hz={**current, **changed})
        if not self.link_up:
            return  # the regain asks for every configured rate, these included
        # A request in flight for a changed message is dropped; as COMMAND_ACK does not name
        # the message, its late answer may be taken for the next request's. Either way the
        # rates measured afterwards (rates_measured) show what the vehicle really sends.
        kept = [r for r in self._intervals if r.message not in changed]
        self._intervals = kept + [_IntervalRequest(m, hz) for m, hz in changed.items()]
        self._rates_checked_after = None
        self._shortfall -= set(changed)  # poll() sends the requests and reports refusals

    def reassert_intervals(self, names: Iterable[str] | None = None) -> None:
        """Ask again for the configured rates of ``names`` (every configured message when None),
        although they did not change here: another ground station may have changed them on the
        vehicle (MAVProxy asks for its own rates every 15 s). Unconfigured names are ignored."""
        if not self.link_up:
            return  # the regain asks for every configured rate anyway
        wanted = self.config.intervals_hz
        chosen = set(wanted) if names is None else set(names) & set(wanted)
        pending = [r for r in self._intervals if not r.done]
        asked = {r.message for r in pending}
        self._intervals = pending + [
            _IntervalRequest(m, wanted[m]) for m in sorted(chosen) if m not in asked
        ]

    @property
    def intervals_settled(self) -> bool:
        """Every interval request was answered or gave up."""
        return self.link_up and all(r.done for r in self._intervals)

    @property
    def rates_measured(self) -> bool:
        """The rates of :meth:`health` were counted over a whole window that began after every
        interval request was answered (so they show what the vehicle sends at those rates)."""
        return (
            self.intervals_settled
            and self._rates_checked_after is not None
            and self._closed_window_start is not None
            and self._closed_window_start >= self._rates_checked_after
        )

    # ------------------------------------------------------------------ internals

    @staticmethod
    def _stamp(now: float) -> int:
        return max(1, round(now * 1e9))

    def _send(self, msg: Any, now: float) -> None:
        self._outgoing.append(msg)
        self._tx.count(msg.get_type() if hasattr(msg, "get_type") else "?", now)

    def _is_our_vehicle_heartbeat(self, msg: Any, src: tuple[int, int]) -> bool:
        if self.vehicle is not None:
            return src == self.vehicle
        cfg = self.config
        if cfg.target_system is not None and src[0] != cfg.target_system:
            return False
        if cfg.target_component is not None and src[1] != cfg.target_component:
            return False
        # Another ground station, a camera, a gimbal: not the vehicle (unless asked for by id).
        return cfg.target_system is not None or (
            msg.type != mavlink.MAV_TYPE_GCS and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID
        )

    def _on_vehicle_heartbeat(self, msg: Any, src: tuple[int, int], now: float) -> list[LinkEvent]:
        events: list[LinkEvent] = []
        if self.vehicle is None:
            self.vehicle = src
            self.vehicle_type = msg.type
            self.vehicle_autopilot = msg.autopilot
            events.append(VehicleFound(src[0], src[1], msg.type, msg.autopilot))
        if not self.link_up:
            if self._lost_at is not None:
                self.reconnects += 1
                events.append(LinkRegained(now - self._lost_at))
            self.link_up = True
            self._next_timesync = now
            self._intervals = [
                _IntervalRequest(name, hz) for name, hz in self.config.intervals_hz.items()
            ]
            self._rates_checked_after = None
        self._last_heartbeat = now
        mode = (
            bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED),
            msg.custom_mode,
            msg.base_mode,
        )
        if mode != self._mode:
            self._mode = mode
            events.append(ModeChanged(*mode))
        return events

    def _send_interval_requests(self, now: float, events: list[LinkEvent]) -> None:
        # One request in flight at a time: COMMAND_ACK names the command, not the message.
        pending = next((r for r in self._intervals if not r.done), None)
        if pending is None or self.vehicle is None:
            return
        if pending.sent_at is not None and now - pending.sent_at < self.config.interval_retry_s:
            return
        if pending.attempts >= self.config.interval_attempts:
            pending.done = True
            events.append(IntervalRequestResult(pending.message, pending.rate_hz, False, None))
            self._send_interval_requests(now, events)
            return
        msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{pending.message}")
        self._send(
            mavlink.MAVLink_command_long_message(
                self.vehicle[0],
                self.vehicle[1],
                mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                pending.attempts,  # confirmation counts the retries
                float(msg_id),
                1e6 / pending.rate_hz,
                0,
                0,
                0,
                0,
                0,
            ),
            now,
        )
        pending.attempts += 1
        pending.sent_at = now

    def _on_command_ack(self, msg: Any, now: float) -> list[LinkEvent]:
        if msg.command != mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            return []
        target = getattr(msg, "target_system", 0) or 0  # MAVLink 2 only; 0: not said
        if target not in (0, self.config.source_system):
            return []  # another ground station's answer (the vehicle may send it to all)
        # COMMAND_ACK does not name the message: an answer to a dropped or retried request can
        # be taken for a later request's, which the vehicle then applies after "every answer
        # is in". So the rates are judged only on windows that begin after the last answer
        # heard, whatever it was matched to.
        self._rates_checked_after = None
        pending = next((r for r in self._intervals if not r.done and r.sent_at is not None), None)
        if pending is None:
            return []
        pending.done = True
        accepted = msg.result == mavlink.MAV_RESULT_ACCEPTED
        events: list[LinkEvent] = [
            IntervalRequestResult(pending.message, pending.rate_hz, accepted, msg.result)
        ]
        self._send_interval_requests(now, events)  # the next one without waiting for a poll
        return events

    def _statustext(self, msg: Any) -> str | None:
        # MAVLink 2 splits long texts into 50-character chunks sharing a non-zero id; the chunk
        # shorter than 50 characters ends the text.
        text = str(msg.text)
        chunk_id = getattr(msg, "id", 0) or 0
        if chunk_id == 0:
            return text
        parts = self._text_chunks.setdefault(chunk_id, [])
        parts.append(text)
        if len(text) >= _STATUSTEXT_CHUNK and len(parts) < 64:
            return None
        del self._text_chunks[chunk_id]
        return "".join(parts)

    def _on_timesync(self, msg: Any, now: float) -> None:
        if msg.tc1 == 0:
            # The vehicle asks for our time: answer, as every ground station does.
            self._send(mavlink.MAVLink_timesync_message(self._stamp(now), msg.ts1), now)
            return
        sent = msg.ts1 / 1e9
        rtt = now - sent
        if 0 <= rtt < 10.0:
            self.latency_s = rtt

    def _check_rates(self, now: float) -> list[LinkEvent]:
        if self._rates_checked_after is None or now - self._rates_checked_after < (
            2 * self.config.rate_window_s
        ):
            return []
        events: list[LinkEvent] = []
        short = self.health(now).shortfalls(self.config.rate_tolerance)
        for name, (got, want) in short.items():
            if name not in self._shortfall:
                events.append(RateShortfall(name, got, want))
        # A rate that fell short is asked again, once each time it does: another ground station
        # may have changed it on the vehicle (behind MAVProxy, rates stayed at its 4 Hz).
        self.reassert_intervals(set(short) - self._shortfall)
        self._shortfall = set(short)
        return events
