"""The SITL's runner: owns the link, the MAVLink framing (with signing) and the clock.

Simulated time follows the wall clock times ``speedup``: the server sleeps (in ``select``) until
the wall time of the vehicle's next event or until bytes arrive, advances the vehicle to "now"
and sends what it produced. ``speedup = 0`` runs as fast as possible, in chunks of
:data:`FAST_CHUNK_S` of simulated time with the link serviced between chunks. When the machine
cannot keep up (a controller rebuild, a loaded CPU), the clock is re-anchored after
:data:`MAX_LAG_S` of simulated lag instead of bursting to catch up; ``lag_resets`` counts it.
"""

from __future__ import annotations

import hashlib
import selectors
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from coaxgcs.errors import ConfigError
from coaxgcs.link.codec import mavlink
from coaxgcs.sitl.links import Link, UdpLink
from coaxgcs.sitl.vehicle import Vehicle

FAST_CHUNK_S = 0.02
MAX_LAG_S = 0.25
#: Seconds between 2015-01-01 and the Unix epoch: MAVLink signing timestamps count from there.
_SIGNING_EPOCH = 1420070400


def load_signing_key(path: Path | str) -> bytes:
    """A 32-byte signing key from a file: 64 hex digits, else SHA-256 of the text (MAVProxy's
    ``signing setup PASSPHRASE`` rule)."""
    p = Path(path)
    try:
        text = p.read_text().strip()
    except OSError as exc:
        raise ConfigError(p, None, f"cannot read signing key: {exc.strerror}") from None
    if not text:
        raise ConfigError(p, None, "signing key file is empty")
    if len(text) == 64:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    return hashlib.sha256(text.encode()).digest()


def make_framer(vehicle: Vehicle, key: bytes | None) -> mavlink.MAVLink:
    """The MAVLink 2 framer/parser of the vehicle side: robust parsing, signing with ``key``."""
    mav = mavlink.MAVLink(None, srcSystem=vehicle.sysid, srcComponent=vehicle.compid)
    mav.robust_parsing = True
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 0
        mav.signing.timestamp = int((time.time() - _SIGNING_EPOCH) * 100_000)
        # Called for unsigned *and* badly signed frames (LIBRARY-NOTES): allow only radio status.
        mav.signing.allow_unsigned_callback = lambda _mav, msg_id: (
            msg_id == mavlink.MAVLINK_MSG_ID_RADIO_STATUS
        )
    return mav


class _LinkWriter:
    """The file object pymavlink's ``send`` writes packed frames to."""

    def __init__(self, link: Link) -> None:
        self.link = link

    def write(self, data: bytes) -> None:
        self.link.write(bytes(data))


class SitlServer:
    """Runs a :class:`Vehicle` on a :class:`Link` at ``speedup`` x real time (0 = flat out)."""

    def __init__(
        self,
        vehicle: Vehicle,
        link: Link,
        *,
        speedup: float = 1.0,
        signing_key: bytes | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.vehicle = vehicle
        self.link = link
        self.speedup = speedup
        self.clock = clock
        self.mav = make_framer(vehicle, signing_key)
        self.mav.file = _LinkWriter(link)
        self.lag_resets = 0
        self._datagrams = isinstance(link, UdpLink)
        self._connections = 0
        self.stopped = False
        # select(2) sleeps with µs resolution; epoll and poll round timeouts up to whole ms,
        # which showed as ±1.5 ms jitter of a 100 Hz stream.
        self._selector = selectors.SelectSelector()
        self._watched: set[int] = set()
        self._wall0 = clock()
        self._sim0 = vehicle.time_s
        self._busy_s = 0.0
        self._load_t0 = self._wall0

    def stop(self) -> None:
        """Ask :meth:`run` to return (from a signal handler or another thread)."""
        self.stopped = True

    # ------------------------------------------------------------------

    def _sync_selector(self) -> None:
        fds = set(self.link.selectables())
        for fd in self._watched - fds:
            self._selector.unregister(fd)
        for fd in fds - self._watched:
            self._selector.register(fd, selectors.EVENT_READ)
        self._watched = fds

    def _sim_target(self, now: float) -> float:
        if self.speedup <= 0:
            return self.vehicle.time_s + FAST_CHUNK_S
        target = self._sim0 + (now - self._wall0) * self.speedup
        if target - self.vehicle.time_s > MAX_LAG_S:
            self.lag_resets += 1
            self._sim0 = self.vehicle.time_s
            self._wall0 = now
            target = self._sim0
        return target

    def _advance(self, now: float) -> None:
        self.vehicle.advance_to(self._sim_target(now))
        self._send_outgoing()

    def _send_outgoing(self) -> None:
        for msg in self.vehicle.take_outgoing():
            self.mav.send(msg)

    def _receive(self, chunks: list[bytes]) -> None:
        connections = getattr(self.link, "connections", 0)
        if connections != self._connections:
            self._connections = connections
            self._reset_parser()
        for data in chunks:
            try:
                msgs = self.mav.parse_buffer(data) or []
            except Exception:
                self.vehicle.counters.bad_frames += 1
                self._reset_parser()
                continue
            for msg in msgs:
                self.vehicle.receive(msg)
            if self._datagrams and self.mav.buf_len() > 0:
                # A frame never spans UDP datagrams: a partial one left over is a truncated
                # frame, and must not swallow the start of the next datagram.
                self.vehicle.counters.bad_frames += 1
                self._reset_parser()
        self._send_outgoing()

    def _reset_parser(self) -> None:
        self.mav.buf = bytearray()
        self.mav.buf_index = 0
        self.mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        self.mav.have_prefix_error = False

    def _timeout(self, now: float) -> float:
        if self.speedup <= 0:
            return 0.0
        wall_next = self._wall0 + (self.vehicle.next_event_s() - self._sim0) / self.speedup
        return min(0.05, max(0.0, wall_next - now))

    def _update_load(self, now: float) -> None:
        span = now - self._load_t0
        if span >= 1.0:
            self.vehicle.load_permille = int(1000 * self._busy_s / span)
            self._busy_s = 0.0
            self._load_t0 = now

    def run(self, duration_s: float | None = None) -> None:
        """Serve until :meth:`stop` (or ``duration_s`` of simulated time has passed)."""
        end = None if duration_s is None else self.vehicle.time_s + duration_s
        self._wall0 = self.clock()
        self._sim0 = self.vehicle.time_s
        self._send_outgoing()
        while not self.stopped and (end is None or self.vehicle.time_s < end):
            t_busy = self.clock()
            self._advance(t_busy)
            self._sync_selector()
            if self.link.pending_write():
                self.link.flush()
            now = self.clock()
            self._busy_s += now - t_busy
            events: list[Any] = self._selector.select(self._timeout(now))
            t_busy = self.clock()
            if events:
                self._advance(t_busy)  # messages act at the instant they arrive
                for key, _ in events:
                    fd = key.fd
                    if isinstance(fd, int):
                        self._receive(self.link.read(fd))
            now = self.clock()
            self._busy_s += now - t_busy
            self._update_load(now)

    def close(self) -> None:
        """Close the selector and the link."""
        self._selector.close()
        self.link.close()
