"""100,000 hostile datagrams at a running SITL over loopback UDP (issue 10 item 1), and ten
extra ground stations beside a good one (item 9). Rates are judged on the vehicle's clock
(``time_boot_ms``), never on the wall clock.

The fuzzer sends from this process to the SITL's real UDP port, in batches closed by a TIMESYNC
round trip, so the kernel never drops a datagram for a full buffer and every bad frame must be
counted. Seeded: the same frames every run.
"""

from __future__ import annotations

import random
import re
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest

from coaxgcs.sitl.launcher import SitlProcess
from coaxgcs.wire.codec import mavlink
from tests.coaxgcs.sitl.fuzz_frames import hostile_message, malformed_datagram, pick_handled
from tests.coaxgcs.sitl.helpers import (
    arm,
    command,
    connect,
    disarm,
    read_param,
    send_torques,
    set_mode,
    set_param,
    wait_for,
)

pytestmark = pytest.mark.e2e

FRAMES = 100_000
BATCH = 1_000
#: The least vehicle time the rates are judged over while the fuzz goes on (s).
MIN_SPAN_S = 5.0
ATTITUDE_HZ = 50.0
FUZZ_SYS, FUZZ_COMP = 250, 190
_PARSER = mavlink.MAVLink(None, FUZZ_SYS, FUZZ_COMP)


@dataclass
class Watch:
    """What a well-behaved ground station saw (filled by its reader thread)."""

    attitude_ms: list[int] = field(default_factory=list)
    heartbeat_at_ms: list[int] = field(default_factory=list)  # vehicle time of each heartbeat
    servo: list[tuple[int, int, int]] = field(default_factory=list)
    stop: threading.Event = field(default_factory=threading.Event)

    def window(self, t0_ms: int, t1_ms: int) -> tuple[float, float, float]:
        """(vehicle seconds, ATTITUDE Hz, HEARTBEAT Hz) between two vehicle times."""
        span = (t1_ms - t0_ms) / 1000.0
        n_att = sum(t0_ms < t <= t1_ms for t in self.attitude_ms)
        n_hb = sum(t0_ms < t <= t1_ms for t in self.heartbeat_at_ms)
        return span, n_att / span, n_hb / span


def _watch(conn: Any, watch: Watch) -> None:
    """A ground station that behaves: reads everything, heartbeat at 1 Hz."""
    next_hb = 0.0
    while not watch.stop.is_set():
        now = time.monotonic()
        if now >= next_hb:
            conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            next_hb = now + 1.0
        msg = conn.recv_match(blocking=True, timeout=0.1)
        if msg is None or msg.get_srcSystem() != 1:
            continue
        kind = msg.get_type()
        if kind == "ATTITUDE":
            watch.attitude_ms.append(msg.time_boot_ms)
        elif kind == "HEARTBEAT" and watch.attitude_ms:
            watch.heartbeat_at_ms.append(watch.attitude_ms[-1])
        elif kind == "SERVO_OUTPUT_RAW":
            watch.servo.append((msg.servo1_raw, msg.servo2_raw, msg.servo3_raw))


def _all_params(conn: Any) -> dict[str, float]:
    """Every parameter (PARAM_REQUEST_LIST, lost ones read again by index)."""
    conn.mav.param_request_list_send(conn.target_system, conn.target_component)
    values: dict[int, tuple[str, float]] = {}
    count = None
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline and (count is None or len(values) < count):
        m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
        if m is None:
            if count is not None:
                for i in set(range(count)) - set(values):
                    conn.mav.param_request_read_send(1, 1, b"", i)
            continue
        count = m.param_count
        values[m.param_index] = (m.param_id, m.param_value)
    assert count is not None and len(values) == count, "parameter download incomplete"
    return dict(values.values())


def _sync(sock: socket.socket, port: int, framer: Any, token: int) -> None:
    """A TIMESYNC request after a batch; returns when the SITL answered it (so it has read
    everything sent before)."""
    sock.sendto(mavlink.MAVLink_timesync_message(0, token).pack(framer), ("127.0.0.1", port))
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        try:
            data = sock.recv(2048)
        except TimeoutError:
            sock.sendto(
                mavlink.MAVLink_timesync_message(0, token).pack(framer), ("127.0.0.1", port)
            )
            continue
        if len(data) > 12 and data[0] == 0xFD and data[7] | data[8] << 8 | data[9] << 16 == 111:
            reply = _PARSER.decode(bytearray(data))  # MAVLink 2 trims the payload's zeros
            if reply.ts1 == token:
                return
    raise AssertionError(f"the SITL did not answer TIMESYNC {token}")


def _summary(sitl: SitlProcess) -> dict[str, int]:
    line = next(s for s in sitl.stderr_text().splitlines() if s.startswith("SITL STOPPED"))
    return {k: int(v) for k, v in re.findall(r"(\w+)=(\d+)(?!\.)", line)}


@pytest.fixture
def sitl() -> Iterator[SitlProcess]:
    with SitlProcess("udpin:127.0.0.1:0", speedup=1, seed=3) as s:
        yield s


def _good_client(sitl: SitlProcess) -> Any:
    """A connected ground station that asked for ATTITUDE at :data:`ATTITUDE_HZ`."""
    conn = connect(sitl)
    interval = 1e6 / ATTITUDE_HZ
    assert command(conn, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 30, interval) == 0
    return conn


def _start_watch(conn: Any, watch: Watch) -> threading.Thread:
    t = threading.Thread(target=_watch, args=(conn, watch), daemon=True)
    t.start()
    return t


def _wait_vehicle_time(watch: Watch, seconds: float) -> None:
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        if len(watch.attitude_ms) > 1 and watch.attitude_ms[-1] - watch.attitude_ms[0] > (
            seconds * 1000
        ):
            return
        time.sleep(0.05)  # polling the reader thread's progress, not a timing assertion
    raise AssertionError("vehicle time did not advance")


def test_100k_hostile_frames_leave_the_vehicle_alive_unchanged_and_on_rate(
    sitl: SitlProcess,
) -> None:
    conn, watch = _good_client(sitl), Watch()
    before = _all_params(conn)
    pwm_min, pwm_max = before["PWM_MIN"], before["PWM_MAX"]
    reader = _start_watch(conn, watch)
    _wait_vehicle_time(watch, 0.5)
    t0_ms = watch.attitude_ms[-1]

    rng = random.Random(20261220)
    framer = mavlink.MAVLink(None, FUZZ_SYS, FUZZ_COMP)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(1.0)
    port = int(sitl.link.rsplit(":", 1)[1])
    malformed = {"unknown_id": 0, "other": 0}
    hostile = 0
    wall0 = time.monotonic()
    # At least FRAMES, and on until the rates below are judged over MIN_SPAN_S of vehicle time
    # under fuzz (on a quiet machine the 100,000 went by in 4.4 s of it).
    i = -1
    while (i := i + 1) < FRAMES or watch.attitude_ms[-1] - t0_ms < MIN_SPAN_S * 1000:
        if i % 2:
            kind, data = malformed_datagram(rng)
            malformed["unknown_id" if kind == "unknown_id" else "other"] += 1
        else:
            name = "PARAM_REQUEST_LIST" if i % 10_000 == 0 else pick_handled(rng)
            data = hostile_message(rng, name).pack(framer)
            hostile += 1
        sock.sendto(data, ("127.0.0.1", port))
        if i % BATCH == BATCH - 1:
            _sync(sock, port, framer, i)
            assert sitl.alive, f"the SITL died after {i + 1} frames"
    sent = i
    fuzz_wall_s = time.monotonic() - wall0
    sock.close()
    t1_ms = watch.attitude_ms[-1]
    _wait_vehicle_time(watch, (t1_ms - watch.attitude_ms[0]) / 1000 + 0.5)
    watch.stop.set()
    reader.join(5.0)

    assert sitl.alive
    span_s, att_hz, hb_hz = watch.window(t0_ms, t1_ms)
    assert span_s >= MIN_SPAN_S and sent >= FRAMES
    assert abs(att_hz / ATTITUDE_HZ - 1) <= 0.05, f"ATTITUDE {att_hz:.2f} Hz over {span_s:.1f} s"
    assert abs(hb_hz * span_s - span_s) <= max(1.0, 0.05 * span_s), f"HEARTBEAT {hb_hz:.2f} Hz"
    assert watch.servo and all(pwm_min <= p <= pwm_max for s in watch.servo for p in s)
    after = _all_params(conn)
    assert after == before
    assert read_param(conn, "SR_ATTITUDE").param_value == ATTITUDE_HZ
    sitl.stop()
    counts = _summary(sitl)
    assert "Traceback" not in sitl.stderr_text()
    assert counts["faults"] == 0
    assert counts["bad"] >= malformed["other"]
    assert counts["unknown"] >= malformed["unknown_id"]
    # Counted refusals of the hostile frames; not counted are those a vehicle rightly just
    # ignores (torques outside OFFBOARD, TIMESYNC answers, unsupported command ids, unknown
    # names read), about half. The frames are seeded; how many follows the machine's speed.
    assert counts["invalid"] + counts["wrong_target"] + counts["params_refused"] > 0.45 * hostile
    print(
        f"\nfuzz: {sent} frames in {fuzz_wall_s:.1f} s wall; vehicle {span_s:.1f} s; "
        f"ATTITUDE {att_hz:.2f} Hz (asked {ATTITUDE_HZ:g}), HEARTBEAT {hb_hz:.3f} Hz; "
        f"counted bad={counts['bad']} unknown={counts['unknown']} invalid={counts['invalid']} "
        f"wrong_target={counts['wrong_target']} params_refused={counts['params_refused']} "
        f"(sent {malformed['other']} malformed, {malformed['unknown_id']} unknown-id, "
        f"{hostile} hostile); lag_resets={counts['lag_resets']}"
    )


def _heartbeats(conns: list[Any], stop: threading.Event) -> None:
    while not stop.wait(1.0):
        for c in conns:
            c.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)


def test_ten_more_ground_stations_neither_take_over_nor_slow_the_good_one(
    sitl: SitlProcess,
) -> None:
    conn, watch = _good_client(sitl), Watch()
    reader = _start_watch(conn, watch)
    others = [connect(sitl) for _ in range(10)]  # each is served: it saw the vehicle's heartbeat
    stop = threading.Event()
    beats = threading.Thread(target=_heartbeats, args=(others, stop), daemon=True)
    beats.start()
    try:
        _wait_vehicle_time(watch, 0.5)
        t0_ms = watch.attitude_ms[-1]
        _wait_vehicle_time(watch, (t0_ms - watch.attitude_ms[0]) / 1000 + 6.0)
        span_s, att_hz, _ = watch.window(t0_ms, watch.attitude_ms[-1])
        assert abs(att_hz / ATTITUDE_HZ - 1) <= 0.05, f"ATTITUDE {att_hz:.2f} Hz, {span_s:.1f} s"
        print(f"\nten extra clients: ATTITUDE {att_hz:.2f} Hz over {span_s:.1f} s of vehicle time")
        watch.stop.set()
        reader.join(5.0)
        # fly-style: arm, OFFBOARD torques at 50 Hz of vehicle time for 2 s, no failsafe, disarm
        # A 1 s command timeout: the good client's commands must get through (a taken-over
        # link would trip it), but this test process may be descheduled for 100 ms under load.
        assert set_param(conn, "FS_OFFB_TO_MS", 1000).param_value == 1000
        assert set_mode(conn, 2) == 0 and arm(conn, force=True) == 0
        start_ms = None
        while True:
            att = wait_for(conn, lambda m: m.get_type() == "ATTITUDE")
            start_ms = att.time_boot_ms if start_ms is None else start_ms
            send_torques(conn, 0.05)
            if att.time_boot_ms - start_ms >= 2000:
                break
        status = wait_for(conn, lambda m: m.get_type() == "SYS_STATUS")
        hb = wait_for(conn, lambda m: m.get_type() == "HEARTBEAT")
        assert status.errors_count3 == 0 and hb.custom_mode == 2
        assert disarm(conn) == 0
    finally:
        stop.set()
        beats.join(5.0)
        for c in others:
            c.close()
