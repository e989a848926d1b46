"""The SITL's runner: owns the link, the MAVLink framing (with signing) and the clock.

Simulated time follows the wall clock times ``speedup``: the server sleeps (in ``select``) until
the wall time of the vehicle's next event or until bytes arrive, then reads everything waiting
and advances the vehicle to "now" with each received message acting at the simulated instant it
arrived. When the machine cannot keep up (a controller rebuild, a loaded CPU, the process
stopped), the vehicle catches up on at most :data:`MAX_LAG_S` of simulated time; beyond that the
clock is re-anchored instead (``lag_resets`` counts it).

The rule behind the order: simulated time never passes a moment at which bytes still unread
could have arrived. So the link is drained *before* the catch-up, and a command that came in
while the process was stopped is applied at its arrival time (the kernel's receive timestamp,
UDP), not after the catch-up has tripped the off-board failsafe on a silence the ground station
never left. A byte stream (TCP, pty) has no arrival times: when its bytes are found after a
stall of more than :data:`FAST_CHUNK_S`, the clock is re-anchored rather than catching up over
an interval whose commands cannot be placed. ``speedup = 0`` runs as fast as possible, in chunks
of :data:`FAST_CHUNK_S` (one default control period) with the link drained between chunks and
messages acting when read.
"""

from __future__ import annotations

import math
import selectors
import time
from collections.abc import Callable
from typing import Any

from coaxgcs.link import signing
from coaxgcs.sitl.links import Link, Received, UdpLink
from coaxgcs.sitl.vehicle import Vehicle
from coaxgcs.wire.codec import mavlink

FAST_CHUNK_S = 0.01
MAX_LAG_S = 0.25


def make_framer(vehicle: Vehicle, key: bytes | None) -> mavlink.MAVLink:
    """The MAVLink 2 framer/parser of the vehicle side: robust parsing, signing with ``key``
    (signature checked before a stream's timestamp moves: :mod:`coaxgcs.link.signing`)."""
    mav = mavlink.MAVLink(None, srcSystem=vehicle.sysid, srcComponent=vehicle.compid)
    mav.robust_parsing = True
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 0
        mav.signing.timestamp = signing.signing_time(time.time())
        # Called for unsigned *and* badly signed frames (LIBRARY-NOTES): allow only radio status.
        mav.signing.allow_unsigned_callback = signing.allow_unsigned
        signing.install_checked_signing(mav)
    return mav


def _is_frame(msg: Any) -> bool:
    """A decoded frame with a valid CRC (signature failures included: such a sender is a
    ground station with the wrong key, which may read the vehicle's signed telemetry)."""
    if msg.get_type() != "BAD_DATA":
        return True
    return "signature" in str(getattr(msg, "reason", "")).lower()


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
        self._greeted_connection = -1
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
        target = self._sim_of_wall(now)
        if target - self.vehicle.time_s > MAX_LAG_S:
            self._reanchor(now)
            target = self._sim0
        return target

    def _sim_of_wall(self, wall: float) -> float:
        return self._sim0 + (wall - self._wall0) * self.speedup

    def _reanchor(self, now: float) -> None:
        self.lag_resets += 1
        self._sim0 = self.vehicle.time_s
        self._wall0 = now

    def _tick_of(self, t_s: float) -> int:
        return math.floor(t_s * self.vehicle.rate_hz + 1e-6)

    def _step(self, now: float) -> None:
        """Drain the link, then advance to the simulated "now", each message at its tick."""
        inbox, target = self._drain(now, self._tick_of(self._sim_target(now)))
        i = 0
        while True:
            while i < len(inbox) and inbox[i][0] <= self.vehicle.tick:
                self.vehicle.receive(inbox[i][1])
                i += 1
            self._send_outgoing()
            if self.vehicle.tick >= target:
                break
            stop = target if i == len(inbox) else min(target, inbox[i][0])
            self.vehicle.advance_to(stop * self.vehicle.dt_s)

    def _drain(self, now: float, target: int) -> tuple[list[tuple[int, Any]], int]:
        """Every message waiting on the link with the tick it acts at (in arrival order), and
        the tick to advance to (earlier than ``target`` when the clock was re-anchored)."""
        ready: list[tuple[Received, float]] = []
        for key, _ in self._selector.select(0.0):
            if isinstance(key.fd, int):
                received = self.link.read(key.fd)
                # An age is counted back from the read, not from ``now``: a process descheduled
                # between the two (a loaded machine) placed every datagram that much too early.
                read_at = self.clock()
                ready.extend((r, read_at) for r in received)
        if not ready:
            return [], target
        if self.speedup > 0 and any(age is None for (_, age, _src), _at in ready):
            due = self.vehicle.next_event_s()
            if self._sim_of_wall(now) - due > FAST_CHUNK_S * self.speedup:
                # stream bytes after a stall: their arrival is unknown, so do not catch up
                self._reanchor(now)
                target = self.vehicle.tick
        out: list[tuple[int, Any]] = []
        for (data, age, source), read_at in ready:
            if self.speedup <= 0:
                tick = self.vehicle.tick  # flat out: no wall clock to place it by
            elif age is None:
                tick = target  # arrived by now, as far as a stream can tell
            else:
                tick = self._tick_of(self._sim_of_wall(read_at - age))
            tick = max(self.vehicle.tick, min(tick, target))
            msgs = self._parse(data)
            if any(_is_frame(m) for m in msgs):
                self.link.note_peer(source)  # garbage alone never makes a ground station
                if self._greeted_connection != self._connections:
                    self._greeted_connection = self._connections
                    self.vehicle.greet()
            out.extend((tick, msg) for msg in msgs)
        out.sort(key=lambda item: item[0])  # stable: one link's order is kept
        return out, target

    def _send_outgoing(self) -> None:
        for msg in self.vehicle.take_outgoing():
            self.mav.send(msg)

    def _parse(self, data: bytes) -> list[Any]:
        connections = getattr(self.link, "connections", 0)
        if connections != self._connections:
            self._connections = connections
            self._reset_parser()
        try:
            msgs: list[Any] = self.mav.parse_buffer(data) or []
        except Exception:
            self.vehicle.counters.bad_frames += 1
            self._reset_parser()
            return []
        if self._datagrams and self.mav.buf_len() > 0:
            # A frame never spans UDP datagrams: a partial one left over is a truncated
            # frame, and must not swallow the start of the next datagram.
            self.vehicle.counters.bad_frames += 1
            self._reset_parser()
        return msgs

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
        self._sync_selector()
        self._send_outgoing()
        while not self.stopped and (end is None or self.vehicle.time_s < end):
            t_busy = self.clock()
            self._step(t_busy)
            self._sync_selector()  # a TCP client may have come or gone
            if self.link.pending_write():
                self.link.flush()
            now = self.clock()
            self._busy_s += now - t_busy
            if self.speedup > 0:
                # wakes for the next event or for bytes; the next _step reads them
                self._selector.select(self._timeout(now))
            self._update_load(self.clock())

    def close(self) -> None:
        """Close the selector and the link."""
        self._selector.close()
        self.link.close()
