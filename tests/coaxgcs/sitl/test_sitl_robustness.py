"""Signing and bad input over loopback UDP: rejected, counted, never stops the vehicle."""

from __future__ import annotations

import random
import struct
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from coaxgcs.link.signing import load_key
from coaxgcs.sitl.launcher import SitlProcess
from coaxgcs.wire.codec import mavlink
from tests.coaxgcs.sitl.helpers import command, connect, wait_for

pytestmark = pytest.mark.slow

StartSitl = Callable[..., SitlProcess]
ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM


def test_signing_rejects_unsigned_and_badly_signed_commands(
    start_sitl: StartSitl, tmp_path: Path
) -> None:
    key_file = tmp_path / "key"
    key_file.write_text("correct horse battery staple")
    sitl = start_sitl(speedup=5, signing_key=key_file)
    unsigned = connect(sitl)  # the vehicle's own frames are signed; a keyless receiver reads them
    with pytest.raises(AssertionError):
        command(unsigned, ARM, 1, timeout_s=1.5)
    wrong = connect(sitl)
    wrong.setup_signing(b"\x01" * 32, sign_outgoing=True)
    with pytest.raises(AssertionError):
        command(wrong, ARM, 1, timeout_s=1.5)
    signed = connect(sitl)
    signed.setup_signing(load_key(key_file), sign_outgoing=True)
    assert command(signed, ARM, 1) == mavlink.MAV_RESULT_ACCEPTED
    status = wait_for(signed, lambda m: m.get_type() == "SYS_STATUS")
    assert status.errors_count1 >= 2  # both rejected commands (and heartbeats) counted


def _frame(msg_id: int, payload: bytes, sysid: int = 255, crc_ok: bool = True) -> bytes:
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, 0, sysid, 190,
                         msg_id & 0xFFFF, msg_id >> 16)  # fmt: skip
    crc = mavlink.x25crc(header[1:] + payload)
    extra = mavlink.mavlink_map[msg_id].crc_extra if msg_id in mavlink.mavlink_map else 0
    crc.accumulate(bytes([extra]))
    value = crc.crc if crc_ok else crc.crc ^ 0x5A5A
    return header + payload + struct.pack("<H", value)


def test_random_and_corrupted_bytes_leave_it_running_and_answering(start_sitl: StartSitl) -> None:
    sitl = start_sitl(speedup=5)
    conn = connect(sitl)
    rng = random.Random(7)
    good = mavlink.MAVLink_command_long_message(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
    packed = good.pack(mavlink.MAVLink(None, 255, 190))
    for i in range(300):
        kind = i % 5
        if kind == 0:
            data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
        elif kind == 1:
            data = packed[: rng.randrange(3, len(packed) - 1)]  # truncated
        elif kind == 2:
            data = _frame(mavlink.MAVLINK_MSG_ID_COMMAND_LONG, packed[10:-2], crc_ok=False)
        elif kind == 3:
            data = _frame(0x7ABCD, b"\x01\x02\x03")  # an id no dialect has
        else:  # a valid arm command for system 42
            other = mavlink.MAVLink_command_long_message(42, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
            data = other.pack(mavlink.MAVLink(None, 255, 190))
        conn.write(data)
        if i % 100 == 99:
            time.sleep(0.05)  # bursts of 100: a flood, but not one the kernel drops on the floor
    assert command(conn, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mavlink.MAV_RESULT_ACCEPTED
    hb = wait_for(conn, lambda m: m.get_type() == "HEARTBEAT")
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # system 42's arm was ignored
    status = wait_for(conn, lambda m: m.get_type() == "SYS_STATUS")
    # every garbage, truncated and bad-CRC datagram counted at least once (garbage often more)
    assert status.errors_comm >= 180
    # every unknown-id frame and every command for system 42: none swallowed by the bad ones
    assert status.errors_count2 >= 120
    assert sitl.alive
    a1 = wait_for(conn, lambda m: m.get_type() == "ATTITUDE")
    a2 = wait_for(
        conn, lambda m: m.get_type() == "ATTITUDE" and m.time_boot_ms > a1.time_boot_ms + 200
    )
    assert a2 is not None  # time still runs
