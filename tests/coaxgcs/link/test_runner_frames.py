"""The runner over a real UDP socket fed by hand-made frames: bad CRCs dropped and counted,
other senders ignored, the ground station's own heartbeat going out at 1 Hz."""

from __future__ import annotations

import socket
import time
from itertools import pairwise
from pathlib import Path
from typing import Any

import pytest

from coaxgcs.errors import LinkError
from coaxgcs.link.protocol import LinkConfig
from coaxgcs.link.runner import LinkRunner
from coaxgcs.link.transport import parse_connection
from coaxgcs.recorder import Recorder
from coaxgcs.recorder.repair import read_messages
from coaxgcs.recorder.tap import record_link
from coaxgcs.sitl.launcher import free_udp_port
from coaxgcs.wire.codec import mavlink
from replay.schema import MAVLINK_RAW


def _heartbeat(mav: mavlink.MAVLink, mav_type: int, autopilot: int) -> bytes:
    msg = mavlink.MAVLink_heartbeat_message(mav_type, autopilot, 0, 0, 4, 3)
    buf: bytes = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return buf


@pytest.mark.e2e  # a real UDP socket
def test_bad_crc_frames_are_counted_and_dropped_and_gcs_heartbeat_is_sent(tmp_path: Path) -> None:
    port = free_udp_port()
    recorder = Recorder(tmp_path / "frames.mcap")
    vehicle = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    other_gcs = mavlink.MAVLink(None, srcSystem=200, srcComponent=190)
    runner = LinkRunner(f"udpin:127.0.0.1:{port}", link_config=LinkConfig(intervals_hz={}))
    record_link(runner, recorder)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock, runner:
        sock.settimeout(3.0)
        deadline = time.monotonic() + 5.0
        while runner.opened == 0 and time.monotonic() < deadline:
            time.sleep(0.01)  # the link thread binds the socket
        sock.sendto(_heartbeat(other_gcs, mavlink.MAV_TYPE_GCS, 8), ("127.0.0.1", port))
        good = _heartbeat(vehicle, mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4)
        sock.sendto(good, ("127.0.0.1", port))
        found = runner.wait_for_vehicle(5.0)
        assert (found.system_id, found.component_id, found.autopilot) == (7, 1, 12)
        for _ in range(5):
            bad = bytearray(_heartbeat(vehicle, mavlink.MAV_TYPE_QUADROTOR, 12))
            bad[-1] ^= 0xFF  # break the CRC
            sock.sendto(bytes(bad), ("127.0.0.1", port))
        sock.sendto(_heartbeat(vehicle, mavlink.MAV_TYPE_QUADROTOR, 12), ("127.0.0.1", port))
        # the ground station answers to the address it hears from, with its own heartbeat
        parser = mavlink.MAVLink(None)
        beats: list[tuple[float, Any]] = []
        t0 = time.monotonic()
        while len(beats) < 2 and time.monotonic() - t0 < 5.0:
            for m in parser.parse_buffer(sock.recv(2048)) or []:
                if m.get_type() == "HEARTBEAT":
                    beats.append((time.monotonic(), m))
        assert len(beats) == 2 and beats[0][1].type == mavlink.MAV_TYPE_GCS
        deadline = time.monotonic() + 5.0
        while runner.health().bad_crc_total < 5 and time.monotonic() < deadline:
            time.sleep(0.05)  # the next health refresh
        h = runner.health()
        assert h.bad_crc_total == 5
        # 5 corrupted frames lost their sequence numbers too: counted as gaps, not as frames
        assert h.seq_lost_total == 5
        assert runner.params is not None and runner.params.config.bytewise  # PX4 spotted
    recorder.close()
    raw = [d for _, _, d in read_messages(tmp_path / "frames.mcap", MAVLINK_RAW.topic)]
    dropped = [d for d in raw if d["direction"] == "rx_bad"]
    assert len(dropped) == 5  # the dropped frames are kept raw, with what their header says
    assert all(d["msg_id"] == 0 and d["system_id"] == 7 and "CRC" in d["msg_name"] for d in dropped)
    assert {d["system_id"] for d in raw if d["direction"] == "rx"} == {7, 200}
    # 1 Hz, on the link thread's own clock as it sent them (never early; late only by as much
    # as that thread was held up)
    sent = [t for _, t, d in read_messages(tmp_path / "frames.mcap", MAVLINK_RAW.topic)
            if d["direction"] == "tx" and d["msg_name"] == "HEARTBEAT"]  # fmt: skip
    assert len(sent) >= 2 and all(0.95 <= (b - a) / 1e9 <= 1.3 for a, b in pairwise(sent))


@pytest.mark.parametrize(
    ("text", "scheme", "address", "baud"),
    [
        ("udpin:0.0.0.0:14550", "udpin", "0.0.0.0:14550", 57600),
        ("udpout:127.0.0.1:14550", "udpout", "127.0.0.1:14550", 57600),
        ("udp:127.0.0.1:14550", "udpin", "127.0.0.1:14550", 57600),
        ("tcp:localhost:5760", "tcp", "localhost:5760", 57600),
        ("tcpin:127.0.0.1:5760", "tcpin", "127.0.0.1:5760", 57600),
        ("/dev/ttyUSB0,921600", "serial", "/dev/ttyUSB0", 921600),
        ("/dev/ttyACM0", "serial", "/dev/ttyACM0", 57600),
        ("COM3,115200", "serial", "COM3", 115200),
    ],
)
def test_connection_strings_as_pymavlink_spells_them(
    text: str, scheme: str, address: str, baud: int
) -> None:
    ep = parse_connection(text)
    assert (ep.scheme, ep.address, ep.baud, str(ep)) == (scheme, address, baud, text)


@pytest.mark.parametrize(
    "text", ["udpin:127.0.0.1", "tcp:host:notaport", "http://x:80", "", "/dev/tty,fast"]
)
def test_bad_connection_strings_refused(text: str) -> None:
    with pytest.raises(LinkError, match="bad connection string"):
        parse_connection(text)
