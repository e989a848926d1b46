"""A stalled SITL process catches up without tripping the off-board failsafe on commands that
arrived on time while it was stopped (SIGSTOP/SIGCONT: a real stall, shorter than MAX_LAG_S).

Before the fix the server advanced the whole lag in one go and read its socket afterwards: a
stall of 180 ms tripped the 100 ms failsafe on every run although the commands were waiting.
"""

from __future__ import annotations

import itertools
import os
import signal
import time
from collections.abc import Callable
from typing import Any

import pytest

from coaxgcs.sitl.launcher import SitlProcess, free_tcp_port
from coaxgcs.sitl.server import MAX_LAG_S
from coaxgcs.wire.codec import mavlink
from tests.coaxgcs.sitl.helpers import (
    arm,
    connect,
    quiet_streams,
    send_torques,
    set_mode,
    set_param,
)

# Serial: the trial counts only when this process kept its 20 ms cadence within 60 ms (a
# lateness in milliseconds is its subject). Beside other tests at load 6 it missed that in
# three trials running (largest gap 113 ms).
pytestmark = [pytest.mark.slow, pytest.mark.serial]

StartSitl = Callable[..., SitlProcess]
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
OFFBOARD, HOLD = 2, 3
COMMAND_PERIOD_S = 0.02  # vehicle time
STALLS = 4


def _fly_through_stalls(
    conn: Any, pid: int, stall_s: float, period_s: float
) -> tuple[float, list[str], list[int]]:
    """Commands every ``period_s`` for 3.5 s while the SITL is stopped 4 times for
    ``stall_s`` (wall time); the largest gap between two sends, the failsafe texts seen and
    the modes of the heartbeats after the last stall."""
    texts: list[str] = []
    modes: list[int] = []
    # From the call on (right after the arm or mode ACK): a late first send counts as a gap
    sends: list[float] = [time.monotonic()]
    t0 = sends[0]
    stall_at = [0.3 + 0.5 * k for k in range(STALLS)]
    stopped_since: float | None = None
    k = 0
    while True:
        now = time.monotonic() - t0
        if stopped_since is None and stall_at and now >= stall_at[0]:
            stall_at.pop(0)
            os.kill(pid, signal.SIGSTOP)
            stopped_since = now
        elif stopped_since is not None and now - stopped_since >= stall_s:
            os.kill(pid, signal.SIGCONT)
            stopped_since = None
        if stopped_since is None and not stall_at and now > 3.5:
            break
        send_torques(conn, 0.05 if k % 2 else -0.05)
        sends.append(time.monotonic())
        k += 1
        while (msg := conn.recv_match(blocking=False)) is not None:
            if msg.get_type() == "STATUSTEXT" and "Failsafe" in msg.text:
                texts.append(msg.text)
            elif msg.get_type() == "HEARTBEAT" and not stall_at and stopped_since is None:
                modes.append(msg.custom_mode)
        time.sleep(max(0.0, t0 + k * period_s - time.monotonic()))
    gap = max(b - a for a, b in itertools.pairwise(sends))
    return gap, texts, modes


@pytest.mark.parametrize(
    ("link", "speedup", "stall_s", "timeout_ms"),
    [
        # the default timeout; kernel arrival times: caught up exactly
        ("udpin:127.0.0.1:0", 1.0, 0.18, 100),
        # 220 ms of vehicle time behind; the timeout leaves this process 100 ms of wall time
        ("udpin:127.0.0.1:0", 2.0, 0.11, 200),
        # a stream: re-anchored instead of catching up
        ("tcpin", 1.0, 0.18, 100),
    ],
)
def test_a_stall_shorter_than_the_lag_bound_does_not_trip_the_offboard_failsafe(
    start_sitl: StartSitl, link: str, speedup: float, stall_s: float, timeout_ms: int
) -> None:
    # longer than the timeout, shorter than the lag the SITL catches up on (vehicle time)
    assert timeout_ms / 1000 < stall_s * speedup < MAX_LAG_S
    # A trial counts only if this test process itself sent on time: a failsafe after a late
    # *send* is right, and not what is tested here.
    period_s = COMMAND_PERIOD_S / speedup  # wall time
    max_send_gap_s = (timeout_ms / 1000 / speedup - period_s) * 0.75
    if link == "tcpin":
        link = f"tcpin:127.0.0.1:{free_tcp_port()}"
    sitl = start_sitl(link, speedup=speedup)
    assert sitl.pid is not None
    conn = connect(sitl)
    quiet_streams(conn, attitude_hz=20.0)  # little to read: this process keeps its cadence
    assert set_param(conn, "FS_OFFB_TO_MS", timeout_ms).param_value == timeout_ms
    assert set_mode(conn, OFFBOARD) == ACCEPTED
    assert arm(conn) == ACCEPTED
    try:
        for _ in range(3):
            gap, texts, modes = _fly_through_stalls(conn, sitl.pid, stall_s, period_s)
            if gap <= max_send_gap_s:
                break
            # this process was descheduled: a failsafe would be right; fly again
            if texts:
                assert set_mode(conn, OFFBOARD) == ACCEPTED
        else:
            pytest.fail(f"this test process never sent on time (largest gap {gap * 1e3:.0f} ms)")
    finally:
        os.kill(sitl.pid, signal.SIGCONT)
    assert texts == [], texts
    assert modes and all(m == OFFBOARD for m in modes), modes
