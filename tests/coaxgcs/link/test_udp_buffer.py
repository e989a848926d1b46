"""A UDP link's receive buffer holds seconds of telemetry, not the kernel's 208 kB default: a
ground station descheduled for half a second on a loaded machine lost ATTITUDEs (40-80 ms gaps
in a 100 Hz log at load 5)."""

from __future__ import annotations

import socket
import time

import pytest

from coaxgcs.link.transport import UDP_RECEIVE_BUFFER, Endpoint, open_connection
from coaxgcs.sitl.launcher import free_udp_port
from coaxgcs.wire.codec import mavlink


def _rmem_max() -> int:
    with open("/proc/sys/net/core/rmem_max") as f:
        return int(f.read())


@pytest.mark.e2e  # binds a UDP socket
@pytest.mark.parametrize("scheme", ["udpin", "udpout"])
def test_a_udp_link_asks_for_seconds_of_receive_buffer(scheme: str) -> None:
    port = free_udp_port()
    conn = open_connection(Endpoint(scheme, f"127.0.0.1:{port}"), 255, 190)
    try:
        got = conn.port.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
    finally:
        conn.close()
    # Linux reports twice what was granted, granted up to net.core.rmem_max.
    assert got >= 2 * min(UDP_RECEIVE_BUFFER, _rmem_max())


@pytest.mark.e2e  # binds UDP sockets
def test_two_seconds_of_telemetry_wait_in_the_buffer_unread_and_none_is_lost() -> None:
    """The ground station reads nothing while 600 ATTITUDEs (two seconds at 300 messages a
    second) arrive; then it reads every one of them."""
    if _rmem_max() < UDP_RECEIVE_BUFFER:
        pytest.skip(f"net.core.rmem_max is {_rmem_max()} B here, under {UDP_RECEIVE_BUFFER} B")
    port = free_udp_port()
    conn = open_connection(Endpoint("udpin", f"127.0.0.1:{port}"), 255, 190)
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        vehicle = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        for k in range(600):
            msg = mavlink.MAVLink_attitude_message(k * 10, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            sender.sendto(msg.pack(vehicle), ("127.0.0.1", port))
        seen: list[int] = []
        deadline = time.monotonic() + 10.0  # a bound on a test gone wrong
        while len(seen) < 600 and time.monotonic() < deadline:
            m = conn.recv_match(type="ATTITUDE", blocking=True, timeout=0.5)
            if m is None:
                break  # nothing more waiting: whatever is missing was dropped
            seen.append(m.time_boot_ms)
    finally:
        sender.close()
        conn.close()
    assert seen == [k * 10 for k in range(600)]
