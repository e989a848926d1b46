"""A UDP relay between a SITL and a ground station that drops a share of datagrams both ways."""

from __future__ import annotations

import contextlib
import random
import selectors
import socket
import threading
import time
from collections.abc import Callable


class LossyUdpRelay:
    """Listens for the vehicle on ``vehicle_port`` and for the ground station on ``gcs_port``.

    The SITL runs ``--link udpout:127.0.0.1:<vehicle_port>``; the ground station connects with
    ``udpout:127.0.0.1:<gcs_port>``. Each datagram is dropped with probability ``loss``
    (1.0 black-holes the link). ``on_datagram(way, data, monotonic_s)``, if given, sees every
    datagram as it arrives at the relay (``way``: ``"from_vehicle"`` or ``"from_gcs"``), before
    the drop decision: the vehicle's side of the link, for measuring what reaches it and when.
    """

    def __init__(
        self,
        loss: float,
        seed: int = 0,
        on_datagram: Callable[[str, bytes, float], None] | None = None,
    ) -> None:
        self.loss = loss
        self.on_datagram = on_datagram
        self._rng = random.Random(seed)
        self._vehicle_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._vehicle_sock.bind(("127.0.0.1", 0))
        self._gcs_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._gcs_sock.bind(("127.0.0.1", 0))
        self.vehicle_port: int = self._vehicle_sock.getsockname()[1]
        self.gcs_port: int = self._gcs_sock.getsockname()[1]
        self._vehicle_addr: tuple[str, int] | None = None
        self._gcs_addr: tuple[str, int] | None = None
        self.forwarded = {"to_gcs": 0, "to_vehicle": 0}
        self.dropped = {"to_gcs": 0, "to_vehicle": 0}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> LossyUdpRelay:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._vehicle_sock.close()
        self._gcs_sock.close()

    def inject_to_vehicle(self, data: bytes) -> None:
        """Send ``data`` to the vehicle as if it came from the ground station's side (another
        client behind the same router, as MAVProxy forwards its other outputs' commands)."""
        if self._vehicle_addr is not None:
            self._vehicle_sock.sendto(data, self._vehicle_addr)

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self._vehicle_sock, selectors.EVENT_READ, "from_vehicle")
        sel.register(self._gcs_sock, selectors.EVENT_READ, "from_gcs")
        while not self._stop.is_set():
            for key, _ in sel.select(timeout=0.05):
                sock: socket.socket = key.fileobj  # type: ignore[assignment]
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:
                    continue
                if self.on_datagram is not None:
                    self.on_datagram(key.data, data, time.monotonic())
                if key.data == "from_vehicle":
                    self._vehicle_addr = addr
                    self._forward(self._gcs_sock, data, self._gcs_addr, "to_gcs")
                else:
                    self._gcs_addr = addr
                    self._forward(self._vehicle_sock, data, self._vehicle_addr, "to_vehicle")
        sel.close()

    def _forward(
        self, sock: socket.socket, data: bytes, dest: tuple[str, int] | None, way: str
    ) -> None:
        if dest is None:
            return
        if self._rng.random() < self.loss:
            self.dropped[way] += 1
            return
        self.forwarded[way] += 1
        with contextlib.suppress(OSError):
            sock.sendto(data, dest)
