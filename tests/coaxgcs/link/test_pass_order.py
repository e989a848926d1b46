"""A pass of the link loop acts right after its newest ATTITUDE: the pass listeners (the
off-board loop) run before the messages read after that sample are handled, so the frames that
came in the same burst (SERVO_OUTPUT_RAW, ATTITUDE_TARGET) do not hold the command back; every
message up to the newest sample was handled first (after a backlog, one command on the newest)."""

from __future__ import annotations

import socket
import threading
from typing import Any

import pytest

from coaxgcs.errors import LinkError
from coaxgcs.link import runner as link_runner
from coaxgcs.link.protocol import LinkConfig
from coaxgcs.link.runner import LinkRunner
from coaxgcs.sitl.launcher import free_udp_port
from coaxgcs.wire.codec import mavlink
from tests.coaxgcs.link.vehicle_frames import FrameWire


@pytest.mark.e2e
def test_pass_listeners_run_after_the_newest_attitude_before_the_frames_behind_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # One datagram holds the whole burst, and the pass may read for as long as it likes: the
    # burst is read in one pass whatever the machine's load.
    monkeypatch.setattr(link_runner, "MAX_PASS_S", 60.0)
    port = free_udp_port()
    wire = FrameWire()
    burst = [
        mavlink.MAVLink_attitude_message(10, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0),
        mavlink.MAVLink_servo_output_raw_message(10_000, 0, *([1500] * 8)),
        mavlink.MAVLink_attitude_message(20, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0),
        mavlink.MAVLink_servo_output_raw_message(20_000, 0, *([1500] * 8)),
        mavlink.MAVLink_attitude_target_message(20, 0, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0),
    ]
    seen: list[str] = []
    read_s: list[float] = []
    done = threading.Event()
    with (
        LinkRunner(f"udpin:127.0.0.1:{port}", link_config=LinkConfig(intervals_hz={})) as link,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as vehicle,
    ):
        # The link opens its socket on its own thread: heartbeats until it has heard one.
        for _ in range(100):
            vehicle.sendto(wire._pack(wire.heartbeat_msg()), ("127.0.0.1", port))
            try:
                link.wait_for_vehicle(0.2)
                break
            except LinkError:
                continue
        assert link.vehicle is not None

        def on_message(msg: Any, _ns: int) -> None:
            t = msg.get_type()
            if t in ("ATTITUDE", "SERVO_OUTPUT_RAW", "ATTITUDE_TARGET"):
                seen.append(f"{t}@{getattr(msg, 'time_boot_ms', '')}")
                read_s.append(link.message_read_s)
            if t == "ATTITUDE_TARGET":
                done.set()

        link.add_listener(on_message)
        link.add_pass_listener(lambda _now: seen.append("PASS") if seen else None)
        vehicle.sendto(b"".join(wire._pack(m) for m in burst), ("127.0.0.1", port))
        assert done.wait(10.0)
        flushed = threading.Event()
        link.call_soon(lambda _now: flushed.set())  # the pass is over
        assert flushed.wait(10.0)
    assert seen == [
        "ATTITUDE@10",
        "SERVO_OUTPUT_RAW@",
        "ATTITUDE@20",
        "PASS",
        "SERVO_OUTPUT_RAW@",
        "ATTITUDE_TARGET@20",
    ]
    # Each message's read time is when it came off the socket: in order, before its handling.
    assert read_s == sorted(read_s)
