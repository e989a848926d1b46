"""Connection strings, spelled as pymavlink and MAVProxy spell them, into open connections.

``udpin:HOST:PORT`` (listen), ``udpout:HOST:PORT`` (send to), ``tcp:HOST:PORT`` (connect),
``tcpin:HOST:PORT`` (accept), or a serial device with an optional baud rate,
``/dev/ttyUSB0,57600``.

The string is parsed here and the matching pymavlink class built directly, never through
``mavlink_connection``, which would open (or execute) a file whose name happens to match.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from coaxgcs.errors import LinkError
from coaxgcs.link.codec import mavutil

DEFAULT_BAUD = 57600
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


def open_connection(endpoint: Endpoint, source_system: int, source_component: int) -> Any:
    """Open ``endpoint`` (a pymavlink ``mavfile``); :class:`OSError` if it cannot be opened."""
    ids = {"source_system": source_system, "source_component": source_component}
    scheme, addr = endpoint.scheme, endpoint.address
    if scheme == "udpin":
        conn = mavutil.mavudp(addr, input=True, **ids)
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
    conn.robust_parsing = True
    conn.mav.robust_parsing = True
    return conn
