"""Link-health measurement: message rates, sequence-number losses, and the health snapshot."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass(slots=True)
class _Stamps:
    """The vehicle times of one message type in the current window."""

    first_s: float
    last_s: float
    count: int = 1
    in_order: bool = True


class RateMeter:
    """Messages per second per message type, over windows of about ``window_s``.

    A rate is the count of the last completed window divided by its length, so it reads 0 one
    window after a message type stops.

    A type whose messages carry the vehicle's clock (``stamp_s``: ATTITUDE's ``time_boot_ms``)
    is measured on that clock instead: the window's messages of that type, less one, over the
    vehicle time from its first to its last. It is the rate the vehicle sends at, with every
    loss counted, and neither a stall of this process (a backlog read at once) nor a vehicle
    catching up after one (a burst) reads as a change of rate. Where the stamps cannot be used
    (fewer than three, or a step back: a reboot, a wrapped counter) the window's receive
    count is used.
    """

    def __init__(self, window_s: float = 1.0) -> None:
        self.window_s = window_s
        self._start: float | None = None
        self._counts: dict[str, int] = {}
        self._stamps: dict[str, _Stamps] = {}
        self._bytes = 0
        self.rates_hz: dict[str, float] = {}
        self.bytes_per_s = 0.0
        self.total_per_s = 0.0

    def count(self, name: str, now: float, nbytes: int = 0, stamp_s: float | None = None) -> None:
        """One message of type ``name`` seen at ``now`` (sent at ``stamp_s`` on the vehicle's
        clock, where it says)."""
        if self._start is None:
            self._start = now
        self._counts[name] = self._counts.get(name, 0) + 1
        self._bytes += nbytes
        if stamp_s is None:
            return
        seen = self._stamps.get(name)
        if seen is None:
            self._stamps[name] = _Stamps(stamp_s, stamp_s)
        else:
            seen.in_order = seen.in_order and stamp_s >= seen.last_s
            seen.last_s = stamp_s
            seen.count += 1

    def tick(self, now: float) -> bool:
        """Close the window if it is over; True when the rates were updated."""
        if self._start is None:
            self._start = now
            return False
        span = now - self._start
        if span < self.window_s:
            return False
        self.rates_hz = {k: self._rate(k, v, span) for k, v in self._counts.items()}
        self.total_per_s = sum(self._counts.values()) / span
        self.bytes_per_s = self._bytes / span
        self._counts = {}
        self._stamps = {}
        self._bytes = 0
        self._start = now
        return True

    def _rate(self, name: str, count: int, span: float) -> float:
        st = self._stamps.get(name)
        if st is not None and st.in_order and st.count >= 3 and st.last_s > st.first_s:
            return (st.count - 1) / (st.last_s - st.first_s)
        return count / span

    def rate(self, name: str) -> float:
        """Rate of ``name`` in the last completed window (0 if unseen)."""
        return self.rates_hz.get(name, 0.0)

    def reset(self) -> None:
        """Forget everything (the link was lost)."""
        self._start = None
        self._counts = {}
        self._stamps = {}
        self._bytes = 0
        self.rates_hz = {}
        self.bytes_per_s = 0.0
        self.total_per_s = 0.0


class SequenceTracker:
    """Frames lost, from the gaps in each sender's 8-bit sequence numbers."""

    def __init__(self) -> None:
        self._last: dict[tuple[int, int], int] = {}
        self.received = 0
        self.lost = 0

    def observe(self, system_id: int, component_id: int, seq: int) -> int:
        """Record one frame; returns how many frames are missing before it."""
        key = (system_id, component_id)
        last = self._last.get(key)
        self._last[key] = seq
        self.received += 1
        if last is None:
            return 0
        gap = (seq - last - 1) % 256
        # A gap of 255 is a duplicate or a reordered frame, not 255 losses.
        if gap == 255:
            return 0
        self.lost += gap
        return gap

    def forget(self) -> None:
        """Restart the gap count (after a link loss the sender's sequence is unknown)."""
        self._last.clear()

    @property
    def loss_percent(self) -> float:
        """Lost frames as a share of the frames sent, over the whole session."""
        total = self.received + self.lost
        return 100.0 * self.lost / total if total else 0.0


@dataclass(frozen=True)
class LinkHealth:
    """A snapshot of the link's health at ``time_s`` (the runner's monotonic clock)."""

    time_s: float
    link_up: bool
    vehicle: tuple[int, int] | None  # (system id, component id)
    heartbeat_age_s: float | None
    rx_msgs_per_s: float
    rx_bytes_per_s: float
    tx_msgs_per_s: float
    rates_hz: dict[str, float] = field(default_factory=dict)
    requested_hz: dict[str, float] = field(default_factory=dict)
    seq_lost_total: int = 0
    seq_loss_percent: float = 0.0
    bad_crc_total: int = 0
    bad_signature_total: int = 0
    latency_s: float | None = None
    reconnects_total: int = 0
    #: ``rates_hz`` were counted over a whole window that began after every interval request
    #: was answered (:attr:`LinkProtocol.rates_measured` when this snapshot was taken).
    rates_measured: bool = False

    def shortfalls(self, tolerance: float) -> dict[str, tuple[float, float]]:
        """Message types below ``(1 - tolerance)`` of their requested rate: name -> (got, asked)."""
        return {
            name: (self.rates_hz.get(name, 0.0), want)
            for name, want in self.requested_hz.items()
            if self.rates_hz.get(name, 0.0) < (1.0 - tolerance) * want
        }

    def to_record(self, recorder_drops_total: int = 0) -> dict[str, Any]:
        """The ``/link/health`` record (:data:`replay.schema.LINK_HEALTH`)."""
        return {
            "link_up": 1 if self.link_up else 0,
            "heartbeat_age_s": self.heartbeat_age_s,
            "rx_msgs_per_s": self.rx_msgs_per_s,
            "rx_bytes_per_s": self.rx_bytes_per_s,
            "tx_msgs_per_s": self.tx_msgs_per_s,
            "attitude_hz": self.rates_hz.get("ATTITUDE", 0.0),
            "servo_output_hz": self.rates_hz.get("SERVO_OUTPUT_RAW", 0.0),
            "seq_lost_total": self.seq_lost_total,
            "seq_loss_percent": self.seq_loss_percent,
            "bad_crc_total": self.bad_crc_total,
            "bad_signature_total": self.bad_signature_total,
            "latency_s": self.latency_s,
            "reconnects_total": self.reconnects_total,
            "recorder_drops_total": recorder_drops_total,
        }

    def status_line(self) -> str:
        """One line for a terminal: link state, rates, losses, latency."""
        state = "UP" if self.link_up else "DOWN"
        rates = " ".join(
            f"{name.split('_')[0].lower()} {self.rates_hz.get(name, 0.0):.0f}/{want:.0f}Hz"
            for name, want in self.requested_hz.items()
        )
        lat = f"{self.latency_s * 1e3:.1f}ms" if self.latency_s is not None else "-"
        return (
            f"link {state} rx {self.rx_msgs_per_s:.0f}/s {rates} lost {self.seq_lost_total} "
            f"({self.seq_loss_percent:.1f}%) crc {self.bad_crc_total} "
            f"sig {self.bad_signature_total} rtt {lat}"
        )
