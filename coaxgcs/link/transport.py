"""Connection strings, spelled as pymavlink and MAVProxy spell them, into open connections.

``udpin:HOST:PORT`` (listen), ``udpout:HOST:PORT`` (send to), ``tcp:HOST:PORT`` (connect),
``tcpin:HOST:PORT`` (accept), or a serial device with an optional baud rate,
``/dev/ttyUSB0,57600``.

The string is parsed here and the matching pymavlink class built directly, never through
``mavlink_connection``, which would open (or execute) a file whose name happens to match.
"""

from __future__ import annotations

import contextlib
import errno
import socket
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

from coaxgcs.errors import LinkError
from coaxgcs.wire.codec import mavutil

DEFAULT_BAUD = 57600
#: What a UDP link asks of the kernel for its receive buffer (bytes): seconds of telemetry.
UDP_RECEIVE_BUFFER = 4 << 20
NETWORK_SCHEMES = ("udpin", "udpout", "udp", "tcp", "tcpin")


@dataclass(frozen=True)
class Endpoint:
    """A parsed connection string."""

    scheme: str  # one of NETWORK_SCHEMES, or "serial"
    address: str  # HOST:PORT, or the serial device
    baud: int = DEFAULT_BAUD
    text: str = ""  # as given

    @property
    def reconnects_by_reopening(self) -> bool:
        """Whether a lost peer is found again only by opening the connection anew."""
        return self.scheme in ("tcp", "tcpin", "serial")

    def __str__(self) -> str:
        return self.text or f"{self.scheme}:{self.address}"


def parse_connection(text: str) -> Endpoint:
    """Parse a connection string; :class:`LinkError` says what was expected."""
    s = text.strip()
    scheme, sep, rest = s.partition(":")
    if sep and scheme in NETWORK_SCHEMES:
        host, sep2, port = rest.rpartition(":")
        if not sep2 or not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise LinkError(f"bad connection string {text!r}: expected {scheme}:HOST:PORT")
        return Endpoint("udpin" if scheme == "udp" else scheme, rest, text=text)
    if not s or (sep and not s.startswith(("/", "."))):
        raise LinkError(
            f"bad connection string {text!r}: expected udpin:HOST:PORT, udpout:HOST:PORT, "
            "tcp:HOST:PORT, tcpin:HOST:PORT or a serial device DEV[,BAUD]"
        )
    device, _, baud = s.partition(",")
    if baud and not baud.isdigit():
        raise LinkError(f"bad connection string {text!r}: baud rate {baud!r} is not a number")
    return Endpoint("serial", device, int(baud) if baud else DEFAULT_BAUD, text=text)


class _TcpClient(mavutil.mavtcp):
    """pymavlink's TCP client, but a closed peer is an error the runner sees (and reopens),
    instead of a message printed to stdout and a socket left dead."""

    def handle_eof(self) -> None:
        raise ConnectionResetError("the TCP peer closed the connection")

    def handle_disconnect(self) -> None:
        raise ConnectionResetError("the TCP connection was reset by the peer")


class UdpServer(mavutil.mavudp):
    """``udpin``: pymavlink's UDP server, but its replies go to the vehicle only.

    pymavlink sends every datagram to each address it has heard from, so one datagram from
    anyone (another ground station, a stray tool) makes the vehicle's commands go there too.
    Here, once the link has found its vehicle, :meth:`heard_vehicle` (called by the link runner
    for a message from the vehicle's system/component id) locks the send address to where that
    message came from; datagrams from other addresses are still read (the link ignores what is
    not the vehicle's) but never move the send address, and are counted in
    :attr:`foreign_datagrams`. Before that, replies go to every address heard (the vehicle is
    not known yet). Each datagram is parsed whole, so a message's address is its datagram's.
    """

    def __init__(self, address: str, **ids: int) -> None:
        super().__init__(address, input=True, **ids)
        self.peer: tuple[str, int] | None = None
        #: Datagrams from an address other than the locked peer's (after the lock).
        self.foreign_datagrams = 0
        self._from: tuple[str, int] | None = None  # the datagram of the last message returned
        self._pending: deque[tuple[Any, tuple[str, int] | None]] = deque()

    def recv(self, n: int | None = None) -> bytes:
        try:
            data, addr = self.port.recvfrom(mavutil.UDP_MAX_PACKET_LEN)
        except OSError as exc:
            if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED):
                return b""
            raise
        self._from = addr
        if self.peer is None:
            self.clients.add(addr)  # not locked yet: pymavlink's reply-to-all
            self.clients_last_alive[addr] = time.time()
        elif addr != self.peer:
            self.foreign_datagrams += 1
        return bytes(data)

    def recv_msg(self) -> Any:
        if not self._pending:
            data = self.recv()
            if data and self.first_byte:
                self.auto_mavlink_version(data)
            # Every frame of the datagram now (bytes a refused frame left behind are parsed
            # with the next call, as pymavlink does), each with the datagram's address.
            sender = self._from
            msg = self.mav.parse_char(data)
            while msg is not None:
                self._pending.append((msg, sender))
                msg = self.mav.parse_char(b"")
            if not self._pending:
                return None
        msg, self._from = self._pending.popleft()
        self.post_message(msg)
        return msg

    @property
    def sender(self) -> tuple[str, int] | None:
        """The address of the datagram that held the message :meth:`recv_msg` returned last."""
        return self._from

    def heard_vehicle(self, sender: tuple[str, int] | None) -> None:
        """A message from ``sender`` (its :attr:`sender` when it was read) came from the
        vehicle: reply there only. The address is the caller's: a link that reads several
        messages before handling them would otherwise lock onto the last one read."""
        if sender is not None:
            self.peer = sender

    def write(self, buf: bytes) -> None:
        if self.peer is None:
            super().write(buf)
            return
        with contextlib.suppress(OSError):  # as pymavlink: a lost datagram, not a link error
            self.port.sendto(buf, self.peer)


def open_connection(endpoint: Endpoint, source_system: int, source_component: int) -> Any:
    """Open ``endpoint`` (a pymavlink ``mavfile``); :class:`OSError` if it cannot be opened."""
    ids = {"source_system": source_system, "source_component": source_component}
    scheme, addr = endpoint.scheme, endpoint.address
    if scheme == "udpin":
        conn = UdpServer(addr, **ids)
    elif scheme == "udpout":
        conn = mavutil.mavudp(addr, input=False, **ids)
    elif scheme == "tcp":
        conn = _TcpClient(addr, retries=0, **ids)
    elif scheme == "tcpin":
        conn = mavutil.mavtcpin(addr, **ids)
    else:
        try:
            conn = mavutil.mavserial(addr, baud=endpoint.baud, **ids)
        except Exception as exc:  # pyserial's SerialException is not always an OSError
            raise OSError(str(exc)) from None
    if scheme in ("udpin", "udpout"):
        # The kernel's default (208 kB) holds about 0.6 s of 300 small datagrams a second: a
        # ground station descheduled that long on a loaded laptop lost ATTITUDEs (gaps of
        # 40-80 ms in a 100 Hz log at load 5). Linux caps the request at net.core.rmem_max.
        with contextlib.suppress(OSError):
            conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RECEIVE_BUFFER)
    conn.robust_parsing = True
    conn.mav.robust_parsing = True
    return conn
