"""Heartbeat, stream rates and the non-UDP links, over real loopback sockets and a pty."""

from __future__ import annotations

import time
from collections.abc import Callable

import pytest

from coaxgcs.sitl.launcher import SitlProcess, SitlThread
from coaxgcs.wire.codec import mavlink, mavutil
from tests.coaxgcs.sitl.helpers import collect, command, connect, of_type, wait_for

pytestmark = pytest.mark.slow

StartSitl = Callable[..., SitlProcess]


def test_heartbeat_type_mode_and_ids(start_sitl: StartSitl) -> None:
    sitl = start_sitl(speedup=5, sysid=7, compid=3)
    conn = connect(sitl)
    hb = wait_for(conn, lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 7)
    assert hb.get_srcComponent() == 3
    assert hb.type == mavlink.MAV_TYPE_COAXIAL
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == 1  # ONBOARD_ATTITUDE at boot
    # 1 Hz in vehicle time, and ATTITUDE at its 100 Hz default
    msgs = collect(conn, 4.0)
    beats = [m.get_srcSystem() for m in of_type(msgs, "HEARTBEAT")]
    assert 3 <= len(beats) <= 5
    att = of_type(msgs, "ATTITUDE")
    span = (att[-1].time_boot_ms - att[0].time_boot_ms) / 1000.0
    assert abs((len(att) - 1) / span - 100.0) < 5.0


@pytest.mark.parametrize("link", ["udpin:127.0.0.1:0", "tcpin:127.0.0.1:0"])
def test_a_ground_station_heard_first_gets_a_heartbeat_at_once(
    start_sitl: StartSitl, link: str
) -> None:
    """On udpin/tcpin the vehicle's first heartbeats go out before anyone listens; the first
    ground station heard is answered at the next step, not up to 1 s later (every test and
    every `coaxgcs fly` against a fresh SITL waited for it). Judged on the vehicle's clock: the
    heartbeat comes before any ATTITUDE 50 ms newer than the first one received."""
    sitl = start_sitl(link, speedup=1)
    conn = mavutil.mavlink_connection(sitl.gcs_link, source_system=255, source_component=190)
    conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    first_att_ms: int | None = None
    deadline = time.monotonic() + 10.0  # only a bound on a test gone wrong
    while time.monotonic() < deadline:
        msg = conn.recv_match(type=["HEARTBEAT", "ATTITUDE"], blocking=True, timeout=0.5)
        if msg is None:
            continue
        if msg.get_type() == "HEARTBEAT":
            break
        first_att_ms = msg.time_boot_ms if first_att_ms is None else first_att_ms
        assert msg.time_boot_ms - first_att_ms < 50, "ATTITUDE streams, no heartbeat yet"
    else:
        raise AssertionError("no HEARTBEAT from the SITL")
    conn.close()


@pytest.mark.parametrize("rate_hz", [250.0, 40.0])
def test_message_interval_is_honoured(start_sitl: StartSitl, rate_hz: float) -> None:
    """Counted in vehicle time over 2 s: within 5 % of the asked rate (at 1x real time)."""
    sitl = start_sitl(speedup=1)
    conn = connect(sitl)
    interval_us = 1e6 / rate_hz
    assert command(conn, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 30, interval_us) == 0
    assert command(conn, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 36, -1) == 0
    # the change is visible in the interval the vehicle reports
    conn.mav.command_long_send(
        conn.target_system, conn.target_component, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, 0,
        30, 0, 0, 0, 0, 0, 0,
    )  # fmt: skip
    iv = wait_for(conn, lambda m: m.get_type() == "MESSAGE_INTERVAL" and m.message_id == 30)
    assert iv.interval_us == round(interval_us)
    collect(conn, 0.3)  # let the new schedule start
    msgs = collect(conn, 2.0)
    att = of_type(msgs, "ATTITUDE")
    span = (att[-1].time_boot_ms - att[0].time_boot_ms) / 1000.0
    measured = (len(att) - 1) / span
    assert abs(measured - rate_hz) <= 0.05 * rate_hz, measured
    # and in wall-clock terms the stream keeps up too (loose: a loaded CI machine)
    assert len(att) >= 0.8 * rate_hz * 2.0
    assert not of_type(msgs[len(msgs) // 2 :], "SERVO_OUTPUT_RAW")  # turned off


def test_unsupported_and_out_of_range_intervals(start_sitl: StartSitl) -> None:
    sitl = start_sitl(speedup=5)
    conn = connect(sitl)
    assert (
        command(conn, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 100.0) == mavlink.MAV_RESULT_DENIED
    )
    assert (
        command(conn, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 24, 10000.0)
        == mavlink.MAV_RESULT_UNSUPPORTED
    )
    assert command(conn, 31000) == mavlink.MAV_RESULT_UNSUPPORTED


def test_timesync_reply(start_sitl: StartSitl) -> None:
    sitl = start_sitl(speedup=5)
    conn = connect(sitl)
    conn.mav.timesync_send(0, 123456789)
    ts = wait_for(conn, lambda m: m.get_type() == "TIMESYNC" and m.ts1 == 123456789)
    assert ts.tc1 > 0


def test_serial_link_over_a_pty(start_sitl: StartSitl) -> None:
    sitl = start_sitl("pty", speedup=5)
    assert sitl.serial_device is not None and sitl.serial_device.startswith("/dev/")
    conn = connect(sitl)
    assert command(conn, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    att = wait_for(conn, lambda m: m.get_type() == "ATTITUDE")
    assert abs(att.roll) < 0.05
    # a whole parameter list crosses the serial line
    conn.mav.param_request_list_send(conn.target_system, conn.target_component)
    first = wait_for(conn, lambda m: m.get_type() == "PARAM_VALUE")
    seen = {first.param_index}
    while len(seen) < first.param_count:
        seen.add(wait_for(conn, lambda m: m.get_type() == "PARAM_VALUE").param_index)
    assert len(seen) == first.param_count


def test_tcp_server_link(start_sitl: StartSitl) -> None:
    sitl = start_sitl("tcpin:127.0.0.1:0", speedup=5)
    assert sitl.gcs_link.startswith("tcp:127.0.0.1:")
    conn = connect(sitl)
    assert wait_for(conn, lambda m: m.get_type() == "ATTITUDE") is not None
    half = mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    conn.write(half.pack(mavlink.MAVLink(None, 255, 190))[:12])  # leaves mid-frame
    time.sleep(0.2)
    conn.close()
    conn = connect(sitl)  # a second client is served after the first left, from a clean parser
    assert command(conn, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    status = wait_for(conn, lambda m: m.get_type() == "SYS_STATUS")
    assert status.errors_comm == 0  # the old half frame did not corrupt the new client's frames


def test_in_process_sitl_thread() -> None:
    with SitlThread("udpin:127.0.0.1:0", speedup=5) as sitl:
        conn = connect(sitl)
        assert command(conn, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        wait_for(conn, lambda m: m.get_type() == "HEARTBEAT" and m.base_mode & 128)
        assert sitl.vehicle.armed


def test_launcher_kill_and_restart_keep_the_link(start_sitl: StartSitl) -> None:
    sitl = start_sitl(speedup=5)
    link, pid = sitl.link, sitl.pid
    sitl.kill()
    assert not sitl.alive and sitl.returncode == -9
    sitl.restart()
    assert sitl.alive and sitl.link == link and sitl.pid != pid
    conn = connect(sitl)
    assert wait_for(conn, lambda m: m.get_type() == "ATTITUDE") is not None
