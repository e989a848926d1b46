"""ArduPilot's own messages decode (ardupilotmega dialect), and every frame's header counts.

Real frames packed by a pretend ArduPilot (system 1, component 1) and parsed by the same
pymavlink parser class the transport opens connections with (``mavutil.mavlink.MAVLink``).
"""

from __future__ import annotations

from typing import Any

from coaxgcs.link.protocol import LinkProtocol
from coaxgcs.wire.codec import (
    FrameHeader,
    autopilot_mode_name,
    frame_header,
    mavlink,
    mavutil,
    message_header,
)


def _ardupilot_only(m: Any) -> list[Any]:
    """One of each ArduPilot message the issue names (values as ArduPilot's SITL sends)."""
    return [
        mavlink.MAVLink_ahrs_message(0.001, -0.002, 0.0, 0.0, 0.0, 0.05, 0.02),
        mavlink.MAVLink_ahrs2_message(0.01, 0.02, 1.5, 584.0, -353632, 1491652),
        mavlink.MAVLink_meminfo_message(2048, 65535, 131072),
        mavlink.MAVLink_simstate_message(0.01, 0.02, 1.5, 0, 0, 9.8, 0, 0, 0, -353632, 1491652),
        mavlink.MAVLink_wind_message(180.0, 2.5, 0.0),
        mavlink.MAVLink_ekf_status_report_message(0x1FF, 0.1, 0.1, 0.1, 0.1, 0.0),
    ]


class _Vehicle:
    """Packs frames with consecutive sequence numbers, as ArduPilot's link does."""

    def __init__(self, system: int = 1, component: int = 1) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)

    def pack(self, msg: Any) -> bytes:
        buf: bytes = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf


def _receiver() -> Any:
    rx = mavutil.mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    rx.robust_parsing = True
    return rx


def test_connections_decode_with_the_ardupilot_dialect() -> None:
    # The transport's mavfile builds its parser from mavutil.mavlink: it must be the codec's.
    assert mavutil.mavlink is mavlink
    assert mavutil.current_dialect == "ardupilotmega"


def test_ardupilot_messages_decode_with_their_sender_and_sequence() -> None:
    vehicle = _Vehicle(system=1, component=1)
    vehicle.mav.seq = 250  # across the 8-bit wrap
    rx = _receiver()
    got = []
    for msg in _ardupilot_only(vehicle.mav):
        seq = vehicle.mav.seq
        frames = rx.parse_buffer(vehicle.pack(msg))
        assert frames is not None and len(frames) == 1
        got.append((frames[0], seq))
    names = [m.get_type() for m, _ in got]
    assert names == ["AHRS", "AHRS2", "MEMINFO", "SIMSTATE", "WIND", "EKF_STATUS_REPORT"]
    for m, seq in got:
        assert (m.get_srcSystem(), m.get_srcComponent(), m.get_seq()) == (1, 1, seq)
        assert message_header(m) == FrameHeader(1, 1, seq, m.get_msgId())
    assert got[1][0].altitude == 584.0 and got[5][0].flags == 0x1FF


def test_a_clean_ardupilot_stream_counts_no_loss() -> None:
    vehicle = _Vehicle()
    rx = _receiver()
    link = LinkProtocol()
    heartbeat = mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_COAXIAL, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 1, 0, 3, 3
    )
    now, frames = 0.0, 0
    for i in range(100):  # 100 rounds: heartbeat, attitude, then the six ArduPilot messages
        burst = [heartbeat, mavlink.MAVLink_attitude_message(i * 10, 0.1, 0, 0, 0, 0, 0)]
        for msg in burst + _ardupilot_only(vehicle.mav):
            for decoded in rx.parse_buffer(vehicle.pack(msg)) or []:
                assert decoded.get_type() != "BAD_DATA"
                link.receive(decoded, now)
                frames += 1
        now += 0.01
    assert frames == 800
    assert link.vehicle == (1, 1)
    assert link.sequence.received == 800
    assert link.sequence.lost == 0
    assert link.health(now).seq_loss_percent == 0.0


def test_a_frame_outside_the_dialect_keeps_its_header_and_counts_as_received() -> None:
    vehicle = _Vehicle()
    rx = _receiver()
    link = LinkProtocol()
    heartbeat = mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_COAXIAL, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 1, 0, 3, 3
    )
    link.receive(rx.parse_buffer(vehicle.pack(heartbeat))[0], 0.0)
    # A message id no dialect here knows (a newer firmware's): the frame of a real message
    # with its id bytes replaced. pymavlink cannot check its CRC and returns it undecoded.
    seq = vehicle.mav.seq
    frame = bytearray(vehicle.pack(mavlink.MAVLink_wind_message(1.0, 2.0, 3.0)))
    frame[7:10] = (60123).to_bytes(3, "little")
    unknown = rx.parse_buffer(bytes(frame))[0]
    assert unknown.get_type() == "UNKNOWN_60123"
    assert unknown.get_srcSystem() == 0  # what pymavlink says about its sender
    assert message_header(unknown) == FrameHeader(1, 1, seq, 60123)
    link.receive(unknown, 0.01)
    link.receive(rx.parse_buffer(vehicle.pack(heartbeat))[0], 0.02)
    assert link.sequence.received == 3
    assert link.sequence.lost == 0


def test_frame_header_of_both_versions_and_of_garbage() -> None:
    v2 = bytes([0xFD, 9, 0, 0, 42, 7, 3, 0x1E, 0x00, 0x00]) + bytes(11)
    assert frame_header(v2) == FrameHeader(7, 3, 42, 30)
    v1 = bytes([0xFE, 9, 17, 1, 1, 0]) + bytes(11)
    assert frame_header(v1) == FrameHeader(1, 1, 17, 0)
    assert frame_header(b"\x55\x01\x02") is None
    assert frame_header(v2[:9]) is None


def test_mode_names_by_autopilot_for_the_links_own_lines() -> None:
    coax = mavlink.MAV_TYPE_COAXIAL
    assert autopilot_mode_name(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 20, coax) == "GUIDED_NOGPS"
    assert autopilot_mode_name(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 9, coax) == "LAND"
    assert autopilot_mode_name(mavlink.MAV_AUTOPILOT_PX4, 6 << 16, coax) == "OFFBOARD"
    assert autopilot_mode_name(mavlink.MAV_AUTOPILOT_GENERIC, 2, coax) is None
    assert autopilot_mode_name(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 99, coax) is None
