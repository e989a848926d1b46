"""The SITL's transports: UDP (either side connects), a TCP server and a pseudo-terminal.

Every link is non-blocking and never stalls the simulation: datagrams that the kernel refuses
and stream bytes beyond :data:`MAX_BACKLOG_BYTES` are dropped and counted (``dropped_bytes``);
a slow TCP or serial reader gets the backlog as soon as it reads.

:meth:`Link.read` says, where the transport can, how long ago each chunk arrived: UDP asks the
kernel for each datagram's receive time (``SO_TIMESTAMPNS``), so a server that was stopped or
descheduled can still act on every command at the instant it came. A byte stream (TCP, pty)
merges writes, so its chunks have no arrival time (``None``).

Connection strings, as pymavlink and MAVProxy spell them (the GCS side in brackets):

- ``udpout:HOST:PORT`` the SITL sends to a GCS listening there (``udpin:HOST:PORT``);
- ``udpin:HOST:PORT`` the SITL listens and sends to every ground station it heard a valid
  frame from within :data:`PEER_TIMEOUT_S`, and always to the latest one
  (``udpout:HOST:PORT``); port 0 picks a free port, shown in :attr:`Link.description`;
- ``tcpin:HOST:PORT`` a TCP server; one client at a time, a new one replaces the old
  (``tcp:HOST:PORT``);
- ``pty`` a pseudo-terminal; :attr:`PtyLink.device` is the serial device for the GCS
  (``/dev/pts/N,115200``).
"""

from __future__ import annotations

import contextlib
import errno
import os
import platform
import socket
import struct
import sys
import time
import tty
from collections.abc import Callable
from typing import Protocol

from coaxgcs.errors import LinkError

MAX_BACKLOG_BYTES = 1 << 20
_READ_SIZE = 65536
#: Python does not export SO_TIMESTAMPNS; 35 is its value in Linux's asm-generic/socket.h,
#: used by x86 and ARM (MIPS, SPARC, PA-RISC and POWER differ: no timestamps there).
_SO_TIMESTAMPNS = (
    35 if sys.platform == "linux" and platform.machine() in {"x86_64", "aarch64", "i686",
                                                              "armv7l"} else None
)  # fmt: skip
_TIMESPEC = struct.Struct("@qq")

#: A ``udpin`` link serves every ground station heard within this many seconds (as ArduPilot
#: serves each of its outputs), so a second client neither takes the telemetry over nor is
#: starved; the latest one is served even when it has gone quiet (a listening-only client).
PEER_TIMEOUT_S = 5.0
#: At most this many ground stations at once on one ``udpin`` link (the oldest is dropped).
MAX_PEERS = 16

#: One received chunk: the bytes, how many seconds ago they arrived (None: not known) and the
#: sender (a UDP address; None on a byte stream, which has one peer).
Received = tuple[bytes, float | None, object]


class Link(Protocol):
    """What the server needs from a transport."""

    description: str

    @property
    def dropped_bytes(self) -> int:
        """Bytes dropped because the peer was absent or too slow."""
        ...

    def selectables(self) -> list[int]:
        """File descriptors to watch for reading."""
        ...

    def read(self, fd: int) -> list[Received]:
        """Everything readable on ``fd`` now (datagrams or stream chunks) with each one's age
        where the transport knows it; never blocks."""
        ...

    def note_peer(self, source: object) -> None:
        """``source`` (from :meth:`read`) sent a valid MAVLink frame: serve it."""
        ...

    def write(self, data: bytes) -> None:
        """Send ``data`` (or queue/drop it); never blocks."""
        ...

    def pending_write(self) -> bool:
        """True when queued bytes wait for the descriptor to become writable."""
        ...

    def flush(self) -> None:
        """Write as much of the queue as the descriptor takes now."""
        ...

    def close(self) -> None:
        """Release the descriptors."""
        ...


def _split_host_port(spec: str, text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise LinkError(f"link {spec!r}: expected HOST:PORT after the scheme")
    return host, int(port)


class UdpLink:
    """``udpout`` (fixed peer) or ``udpin`` (bound, serves every recent ground station)."""

    def __init__(
        self,
        spec: str,
        host: str,
        port: int,
        listen: bool,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._dropped = 0
        self._clock = clock
        #: udpin: address -> when it last sent a valid frame (insertion order = oldest first).
        self._heard: dict[tuple[str, int], float] = {}
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setblocking(False)
        # Room for bursts (a parameter upload, a flood of junk) while a physics chunk runs.
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self._peer: tuple[str, int] | None
        try:
            if listen:
                self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                self._sock.bind((host, port))
                port = self._sock.getsockname()[1]
                self._peer = None
                self.description = f"udpin:{host}:{port}"
            else:
                self._sock.bind(("0.0.0.0" if host != "127.0.0.1" else "127.0.0.1", 0))
                self._peer = (host, port)
                self.description = f"udpout:{host}:{port}"
        except OSError as exc:
            self._sock.close()
            raise LinkError(f"link {spec!r}: {exc.strerror}") from None
        self._listen = listen
        self.timestamps = False
        if _SO_TIMESTAMPNS is not None:
            with contextlib.suppress(OSError):
                self._sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
                self.timestamps = True

    def selectables(self) -> list[int]:
        return [self._sock.fileno()]

    def read(self, fd: int) -> list[Received]:
        out: list[Received] = []
        cmsg_size = socket.CMSG_SPACE(_TIMESPEC.size) if self.timestamps else 0
        while True:
            try:
                data, ancillary, _flags, addr = self._sock.recvmsg(_READ_SIZE, cmsg_size)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                # e.g. ECONNREFUSED from an earlier send to a closed port: not fatal
                return out
            age: float | None = None
            for level, kind, payload in ancillary:
                if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS:
                    sec, nsec = _TIMESPEC.unpack(payload[: _TIMESPEC.size])
                    # the kernel stamps CLOCK_REALTIME: an age converts to any clock
                    age = max(0.0, time.time() - (sec + nsec * 1e-9))
            out.append((data, age, (addr[0], addr[1]) if self._listen else None))

    def note_peer(self, source: object) -> None:
        if not self._listen or not isinstance(source, tuple):
            return
        now = self._clock()
        self._heard.pop(source, None)
        self._heard[source] = now  # re-inserted: the dict stays ordered oldest first
        self._peer = source
        for addr, seen in list(self._heard.items()):
            if addr != source and (now - seen > PEER_TIMEOUT_S or len(self._heard) > MAX_PEERS):
                del self._heard[addr]

    @property
    def peers(self) -> list[tuple[str, int]]:
        """Where the link sends now: ``udpin``, every ground station heard within
        :data:`PEER_TIMEOUT_S` and the latest one; ``udpout``, the fixed address."""
        if not self._listen:
            return [self._peer] if self._peer is not None else []
        now = self._clock()
        return [
            a for a, seen in self._heard.items() if now - seen <= PEER_TIMEOUT_S or a == self._peer
        ]

    def write(self, data: bytes) -> None:
        peers = self.peers if self._listen else ([self._peer] if self._peer else [])
        if not peers:
            self._dropped += len(data)
            return
        for peer in peers:
            try:
                self._sock.sendto(data, peer)
            except OSError:
                self._dropped += len(data)

    @property
    def dropped_bytes(self) -> int:
        return self._dropped

    def pending_write(self) -> bool:
        return False

    def flush(self) -> None:
        return

    def close(self) -> None:
        self._sock.close()


class _StreamQueue:
    """Outgoing bytes of a stream descriptor, written as far as it accepts them."""

    def __init__(self) -> None:
        self.buf = bytearray()
        self.dropped_bytes = 0

    def push(self, data: bytes) -> None:
        if len(self.buf) + len(data) > MAX_BACKLOG_BYTES:
            self.dropped_bytes += len(data)
            return
        self.buf += data

    def flush_to(self, fd: int) -> bool:
        """Write to ``fd``; False when the descriptor is gone."""
        while self.buf:
            try:
                n = os.write(fd, self.buf)
            except (BlockingIOError, InterruptedError):
                return True
            except OSError as exc:
                return exc.errno == errno.EAGAIN
            del self.buf[:n]
        return True


class TcpServerLink:
    """``tcpin``: listen, serve one client at a time."""

    def __init__(self, spec: str, host: str, port: int) -> None:
        self._srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._srv.bind((host, port))
            self._srv.listen(1)
        except OSError as exc:
            self._srv.close()
            raise LinkError(f"link {spec!r}: {exc.strerror}") from None
        self._srv.setblocking(False)
        self.description = f"tcpin:{host}:{self._srv.getsockname()[1]}"
        self._client: socket.socket | None = None
        self._queue = _StreamQueue()
        self._dropped_closed = 0
        #: Clients accepted so far: a new one starts a new byte stream (the server resets its
        #: parser so a half frame of the old client cannot swallow the new one's first frame).
        self.connections = 0

    @property
    def dropped_bytes(self) -> int:
        return self._queue.dropped_bytes + self._dropped_closed

    def selectables(self) -> list[int]:
        fds = [self._srv.fileno()]
        if self._client is not None:
            fds.append(self._client.fileno())
        return fds

    def _drop_client(self) -> None:
        if self._client is not None:
            self._client.close()
        self._client = None
        self._queue.buf.clear()

    def read(self, fd: int) -> list[Received]:
        if fd == self._srv.fileno():
            try:
                conn, _ = self._srv.accept()
            except OSError:
                return []
            self._drop_client()
            self.connections += 1
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._client = conn
            return []
        if self._client is None or fd != self._client.fileno():
            return []
        out: list[Received] = []
        while True:
            try:
                data = self._client.recv(_READ_SIZE)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                self._drop_client()
                return out
            if not data:
                self._drop_client()
                return out
            out.append((data, None, None))

    def note_peer(self, source: object) -> None:
        return

    def write(self, data: bytes) -> None:
        if self._client is None:
            self._dropped_closed += len(data)
            return
        self._queue.push(data)
        self.flush()

    def pending_write(self) -> bool:
        return self._client is not None and bool(self._queue.buf)

    def flush(self) -> None:
        if self._client is not None and not self._queue.flush_to(self._client.fileno()):
            self._drop_client()

    def close(self) -> None:
        self._drop_client()
        self._srv.close()


class PtyLink:
    """``pty``: a pseudo-terminal in raw mode; the GCS opens :attr:`device` as a serial port."""

    def __init__(self) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        # Keeping the slave open means the master never sees EIO when a GCS closes its end.
        self.device = os.ttyname(self._slave)
        self.description = "pty"
        self._queue = _StreamQueue()

    @property
    def dropped_bytes(self) -> int:
        return self._queue.dropped_bytes

    def selectables(self) -> list[int]:
        return [self._master]

    def read(self, fd: int) -> list[Received]:
        out: list[Received] = []
        while True:
            try:
                data = os.read(self._master, _READ_SIZE)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                return out
            if not data:
                return out
            out.append((data, None, None))

    def note_peer(self, source: object) -> None:
        return

    def write(self, data: bytes) -> None:
        self._queue.push(data)
        self.flush()

    def pending_write(self) -> bool:
        return bool(self._queue.buf)

    def flush(self) -> None:
        self._queue.flush_to(self._master)

    def close(self) -> None:
        for fd in (self._master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)


def open_link(spec: str) -> UdpLink | TcpServerLink | PtyLink:
    """Open the SITL side of ``spec`` (module docstring); :class:`LinkError` when it cannot."""
    if spec == "pty":
        try:
            return PtyLink()
        except OSError as exc:
            raise LinkError(
                f"link 'pty': cannot create a pseudo-terminal: {exc.strerror}"
            ) from None
    scheme, sep, rest = spec.partition(":")
    if not sep:
        raise LinkError(
            f"link {spec!r}: expected udpout:HOST:PORT, udpin:HOST:PORT, tcpin:HOST:PORT or pty"
        )
    host, port = _split_host_port(spec, rest)
    if scheme == "udpout":
        if port == 0:
            raise LinkError(f"link {spec!r}: udpout needs the GCS's port")
        return UdpLink(spec, host, port, listen=False)
    if scheme == "udpin":
        return UdpLink(spec, host, port, listen=True)
    if scheme == "tcpin":
        return TcpServerLink(spec, host, port)
    raise LinkError(f"link {spec!r}: unknown scheme {scheme!r} (udpout, udpin, tcpin, pty)")
