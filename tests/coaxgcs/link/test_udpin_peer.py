"""``udpin`` replies to the vehicle only: one datagram from a stray sender does not make the
ground station's commands go to it (issue 11 item 1), over real loopback with the real SITL."""

from __future__ import annotations

import socket

import pytest

from coaxgcs.link.runner import LinkRunner
from coaxgcs.link.transport import UdpServer
from coaxgcs.sitl.launcher import SitlProcess, free_udp_port
from coaxgcs.wire.codec import mavlink


@pytest.mark.e2e
def test_a_stray_sender_does_not_redirect_the_ground_stations_commands() -> None:
    port = free_udp_port()
    with (
        SitlProcess(f"udpout:127.0.0.1:{port}", speedup=1),
        LinkRunner(f"udpin:127.0.0.1:{port}") as runner,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stray,
    ):
        runner.wait_for_vehicle(15.0)
        assert runner.read_param("MPC_N").value == 4.0  # the vehicle answers: peer locked
        stray.bind(("127.0.0.1", 0))
        stray.setblocking(False)
        # another ground station's heartbeat, one datagram
        other = mavlink.MAVLink(None, srcSystem=42, srcComponent=190)
        hb = mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
        )
        stray.sendto(hb.pack(other), ("127.0.0.1", port))
        # Commands after it (the runner drains its socket before it sends, so the stray
        # datagram was read by then); each answered by the vehicle, so each was sent.
        for _ in range(3):
            assert runner.read_param("MPC_N").value == 4.0
        runner.command_long(
            mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION
        )
        assert runner.read_param("MPC_Q1").value == 100.0
        # Loopback delivers at sendto: whatever the ground station sent the stray is here now.
        # Judged by the sending socket, not by silence or system id: with tests running side by
        # side, another test's SITL or ground station (also 255) may still be sending to the
        # port this stray socket was given; this ground station sends from its udpin port.
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        from_us: list[str] = []
        while True:
            try:
                data, sender = stray.recvfrom(65536)
            except BlockingIOError:
                break
            if sender[1] == port:
                from_us += [m.get_type() for m in parser.parse_buffer(data) or []]
        assert from_us == []
        conn = runner._conn  # the open transport (the counter is the transport's own)
        assert isinstance(conn, UdpServer)
        assert conn.foreign_datagrams == 1
        assert conn.peer is not None and conn.peer != stray.getsockname()


@pytest.mark.e2e  # real UDP sockets on loopback
def test_the_vehicle_is_locked_by_its_own_datagram_when_a_stray_one_is_read_in_the_same_pass() -> (
    None
):
    """A pass reads every waiting datagram before handling any: the vehicle's address must be
    the one its own message came in, not the last datagram read (a stray's, read right after).
    The link thread's pass is run here by hand, so both datagrams are surely in one pass; in
    the parallel lane this race sent a PARAM_REQUEST_READ to the stray."""
    port = free_udp_port()
    runner = LinkRunner(f"udpin:127.0.0.1:{port}")
    hb = mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_COAXIAL, mavlink.MAV_AUTOPILOT_GENERIC, 0, 0, 0, 3
    )
    gcs_hb = mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
    )
    with (
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as vehicle,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stray,
    ):
        vehicle.bind(("127.0.0.1", 0))
        stray.bind(("127.0.0.1", 0))
        try:
            runner._step()  # opens the udpin socket
            conn = runner._conn
            assert isinstance(conn, UdpServer)
            vehicle.sendto(hb.pack(mavlink.MAVLink(None, 1, 1)), ("127.0.0.1", port))
            stray.sendto(gcs_hb.pack(mavlink.MAVLink(None, 42, 190)), ("127.0.0.1", port))
            runner._step()  # one pass: both read, then both handled
            assert runner.vehicle is not None and runner.vehicle.system_id == 1
            assert conn.peer == vehicle.getsockname()
        finally:
            runner._drop_connection("test over")
