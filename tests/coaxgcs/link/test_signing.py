"""MAVLink 2 signing on both sides (issue 10 item 2): a forged frame never locks a stream out;
unsigned, wrongly signed, replayed and older frames are refused; key files that are not text
are refused with one line naming the file."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from coaxgcs.errors import ConfigError
from coaxgcs.link import signing
from coaxgcs.link.runner import LinkRunner
from coaxgcs.sitl.launcher import SitlProcess, free_udp_port
from coaxgcs.wire.codec import mavlink
from tests.coaxgcs.sitl.helpers import GCS_COMP, GCS_SYS, command, connect, wait_for

ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
YEAR_S = 365 * 86400.0
LINK_ID = 7
WRONG_KEY = b"\x01" * 32


def _signer(key: bytes, sysid: int, compid: int, link_id: int, timestamp: int) -> Any:
    mav = mavlink.MAVLink(None, sysid, compid)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id
    mav.signing.timestamp = timestamp
    return mav


def _force_arm() -> Any:
    return mavlink.MAVLink_command_long_message(1, 1, ARM, 0, 1, 21196, 0, 0, 0, 0, 0)


def _arm_acks_before_marker(conn: Any) -> int:
    """ARM acks the vehicle sent before answering a signed marker command now (the vehicle
    handles one link's frames in order, so every answer to earlier frames comes first)."""
    marker = mavlink.MAV_CMD_GET_MESSAGE_INTERVAL
    conn.mav.command_long_send(1, 1, marker, 0, 30, 0, 0, 0, 0, 0, 0)
    acks = 0
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        m = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
        if m is None:
            continue
        if m.command == marker:
            return acks
        if m.command == ARM and m.result == ACCEPTED:
            acks += 1
    raise AssertionError("no answer to the marker command")


def _armed(conn: Any) -> bool:
    conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.1)  # drop a stale one
    hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=3.0)
    assert hb is not None
    return bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


@pytest.mark.e2e
def test_a_forged_future_frame_does_not_lock_the_ground_station_out_of_the_vehicle(
    tmp_path: Path,
) -> None:
    key_file = tmp_path / "key"
    key_file.write_text("correct horse battery staple\n")
    key = signing.load_key(key_file)
    with SitlProcess("udpin:127.0.0.1:0", speedup=1, signing_key=key_file) as sitl:
        conn = connect(sitl)
        conn.setup_signing(key, sign_outgoing=True, link_id=LINK_ID,
                           allow_unsigned_callback=signing.allow_unsigned)  # fmt: skip
        assert command(conn, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, 30) == ACCEPTED
        # One frame on the ground station's own (link id, system, component) stream, signed with
        # the wrong key and stamped a year ahead (pymavlink 2.4.50 stored that timestamp).
        forger = _signer(WRONG_KEY, GCS_SYS, GCS_COMP, LINK_ID,
                         signing.signing_time(time.time() + YEAR_S))  # fmt: skip
        conn.write(_force_arm().pack(forger))
        results = []
        for i in range(20):  # the real ground station: arm, disarm, ..., ending disarmed
            results.append(command(conn, ARM, *((0,) if i % 2 else (1, 21196))))
        assert results == [ACCEPTED] * 20
        assert not _armed(conn)

        # the cases that must stay refused: 0 of 20 each
        plain = mavlink.MAVLink(None, GCS_SYS, GCS_COMP)
        for _ in range(20):
            conn.write(_force_arm().pack(plain))
        assert _arm_acks_before_marker(conn) == 0, "unsigned"
        wrong = _signer(WRONG_KEY, GCS_SYS, GCS_COMP, LINK_ID, conn.mav.signing.timestamp + 10)
        for _ in range(20):
            conn.write(_force_arm().pack(wrong))
        assert _arm_acks_before_marker(conn) == 0, "wrong key"
        genuine = _force_arm().pack(conn.mav)  # signed on conn's own stream, next timestamp
        conn.write(genuine)
        ack = wait_for(conn, lambda m: m.get_type() == "COMMAND_ACK" and m.command == ARM)
        assert ack.result == ACCEPTED  # it armed: disarm again
        assert command(conn, ARM, 0) == ACCEPTED
        for _ in range(20):
            conn.write(genuine)
        assert _arm_acks_before_marker(conn) == 0, "replayed"
        older = _signer(key, GCS_SYS, GCS_COMP, LINK_ID, conn.mav.signing.timestamp - 50_000)
        for _ in range(20):
            conn.write(_force_arm().pack(older))
        assert _arm_acks_before_marker(conn) == 0, "older timestamp"
        # a genuinely signed frame stamped more than 60 s ahead of the vehicle's clock
        ahead = _signer(key, GCS_SYS, GCS_COMP, LINK_ID + 1,
                        signing.signing_time(time.time() + 120))  # fmt: skip
        for _ in range(20):
            conn.write(_force_arm().pack(ahead))
        assert _arm_acks_before_marker(conn) == 0, "60 s ahead"
        assert not _armed(conn)
        assert command(conn, ARM, 1, 21196) == ACCEPTED  # and the real one still commands
        assert command(conn, ARM, 0) == ACCEPTED


@pytest.mark.e2e
def test_a_forged_vehicle_frame_does_not_lock_the_ground_station_out_of_telemetry(
    tmp_path: Path,
) -> None:
    key_file = tmp_path / "key"
    key_file.write_text("f" * 64)
    key = signing.load_key(key_file)
    port = free_udp_port()
    with (
        SitlProcess(f"udpout:127.0.0.1:{port}", speedup=1, signing_key=key_file),
        LinkRunner(f"udpin:127.0.0.1:{port}", signing_key=key) as runner,
    ):
        found = runner.wait_for_vehicle(15.0)
        seen: list[int] = []
        got = threading.Event()

        def listener(msg: Any, _ns: int) -> None:
            if msg.get_type() == "ATTITUDE":
                seen.append(msg.time_boot_ms)
                if seen[-1] - seen[0] >= 1000:
                    got.set()

        forger = _signer(WRONG_KEY, found.system_id, found.component_id, 0,
                         signing.signing_time(time.time() + YEAR_S))  # fmt: skip
        hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_COAXIAL, 0, 0, 0, 0, 3)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(hb.pack(forger), ("127.0.0.1", port))
        runner.add_listener(listener)
        assert got.wait(20.0), f"telemetry stopped after the forged frame ({len(seen)} ATTITUDE)"
        runner.remove_listener(listener)
        assert runner.link_up


def _mav_with_key(key: bytes) -> Any:
    mav = _signer(key, 1, 1, 0, signing.signing_time(time.time()))
    mav.robust_parsing = True
    signing.install_checked_signing(mav)
    return mav


def test_signature_is_checked_before_the_stream_timestamp_moves() -> None:
    key = bytes(range(32))
    receiver = _mav_with_key(key)
    now = signing.signing_time(time.time())
    forged = _signer(WRONG_KEY, 255, 190, 3, now + int(YEAR_S * 100_000))
    real = _signer(key, 255, 190, 3, now)
    hb = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
    assert receiver.parse_char(bytearray(hb.pack(forged))).get_type() == "BAD_DATA"
    assert receiver.signing.stream_timestamps == {}
    for _ in range(20):
        assert receiver.parse_char(bytearray(hb.pack(real))).get_type() == "HEARTBEAT"
    replay = hb.pack(real)
    assert receiver.parse_char(bytearray(replay)).get_type() == "HEARTBEAT"
    assert receiver.parse_char(bytearray(replay)).get_type() == "BAD_DATA"
    ahead = _signer(key, 255, 190, 4, signing.signing_time(time.time() + 61))
    assert receiver.parse_char(bytearray(hb.pack(ahead))).get_type() == "BAD_DATA"
    soon = _signer(key, 255, 190, 5, signing.signing_time(time.time() + 30))
    assert receiver.parse_char(bytearray(hb.pack(soon))).get_type() == "HEARTBEAT"


@pytest.mark.parametrize(
    "content", [bytes(range(256)), b"\xff\xfe\x00\x01" * 8, b"pass\x00word", b"\x1b[2Jkey"]
)
def test_a_binary_key_file_is_refused_naming_the_file(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "key.bin"
    path.write_bytes(content)
    with pytest.raises(ConfigError) as err:
        signing.load_key(path)
    text = str(err.value)
    assert str(path) in text and "\n" not in text and "64 hex digits" in text
