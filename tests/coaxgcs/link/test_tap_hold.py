"""While a card flies (a pass listener attached), the taps' share of a pass up to its control
action waits until the command was written: recording the ATTITUDE does not hold back the
command it causes. The taps still see every frame and message, in the order they would have,
with the same times; a PARAM_VALUE is still shown before the parameter client handles it.

One pass of the link thread is run here by hand over real loopback UDP (``_step``), so the
whole burst is surely read in one pass."""

from __future__ import annotations

import socket
from collections.abc import Iterator
from typing import Any

import pytest

from coaxgcs.link import runner as link_runner
from coaxgcs.link.protocol import LinkConfig
from coaxgcs.link.runner import LinkRunner, LinkTap
from coaxgcs.sitl.launcher import free_udp_port
from coaxgcs.wire.codec import mavlink
from coaxgcs.wire.samples import Sample
from tests.coaxgcs.link.vehicle_frames import FrameWire

pytestmark = pytest.mark.e2e  # real UDP sockets on loopback


def _name(msg: Any) -> str:
    t = msg.get_type()
    when = getattr(msg, "time_boot_ms", None)
    return t if when is None else f"{t}@{when}"


class CallLog(LinkTap):
    """Every tap call as a line; for a PARAM_VALUE frame also whether the link's parameter
    client already held its value when the tap saw it."""

    def __init__(self, link: LinkRunner) -> None:
        self.link = link
        self.calls: list[str] = []
        self.times: dict[str, int] = {}
        self.param_known_at_frame: bool | None = None

    def on_frame(self, direction: str, msg: Any, ground_ns: int) -> None:
        line = f"{direction} {_name(msg)}"
        self.calls.append(line)
        self.times[line] = ground_ns
        if direction == "rx" and msg.get_type() == "PARAM_VALUE":
            assert self.link.params is not None
            self.param_known_at_frame = msg.param_id in self.link.params.values

    def on_message(self, msg: Any, sample: Sample | None, ground_ns: int) -> None:
        line = f"msg {_name(msg)}"
        self.calls.append(line)
        self.times[line] = ground_ns


@pytest.fixture
def link_and_vehicle(monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[LinkRunner, Any]]:
    """A udpin link whose vehicle (system 1) was found, and the vehicle's socket."""
    monkeypatch.setattr(link_runner, "MAX_PASS_S", 60.0)  # the whole burst in one pass
    port = free_udp_port()
    runner = LinkRunner(f"udpin:127.0.0.1:{port}", link_config=LinkConfig(intervals_hz={}))
    wire = FrameWire()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as vehicle:
        vehicle.bind(("127.0.0.1", 0))
        vehicle.settimeout(5.0)
        vehicle.connect(("127.0.0.1", port))
        try:
            runner._step()  # opens the udpin socket
            for _ in range(50):
                vehicle.send(wire._pack(wire.heartbeat_msg()))
                runner._wait_readable(0.1)
                runner._step()
                if runner.vehicle is not None:
                    break
            assert runner.vehicle is not None and runner.params is not None
            yield runner, (vehicle, wire)
        finally:
            runner._drop_connection("test over")


def _fly_one_pass(link: LinkRunner, vehicle: Any, burst: list[Any]) -> tuple[CallLog, list[str]]:
    """Send ``burst`` in one datagram, run one pass with a pass listener that writes a
    command (as the off-board loop does); the tap's calls and what it had seen at the pass."""
    sock, wire = vehicle
    tap = CallLog(link)
    link.add_tap(tap)
    seen_at_pass: list[str] = []
    command = mavlink.MAVLink_set_actuator_control_target_message(
        20_000, 0, 1, 1, [0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    )

    def on_pass(now: float) -> None:
        seen_at_pass.extend(tap.calls)
        assert link.send_now(command, now, lambda: True)

    link.add_pass_listener(on_pass)
    sock.send(b"".join(wire._pack(m) for m in burst))
    link._wait_readable(5.0)
    link._step()
    assert sock.recv(1024)  # the command reached the vehicle
    return tap, seen_at_pass


def _att(t_ms: int) -> Any:
    return mavlink.MAVLink_attitude_message(t_ms, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0)


def _servo(t_ms: int) -> Any:
    return mavlink.MAVLink_servo_output_raw_message(t_ms * 1000, 0, *([1500] * 8))


def test_the_command_is_written_before_the_pass_is_recorded_in_unchanged_order(
    link_and_vehicle: tuple[LinkRunner, Any],
) -> None:
    link, vehicle = link_and_vehicle
    target = mavlink.MAVLink_attitude_target_message(20, 0, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0)
    tap, seen_at_pass = _fly_one_pass(link, vehicle, [_att(10), _servo(10), _att(20), target])
    assert seen_at_pass == []  # nothing of the pass was recorded before the command left
    assert tap.calls == [
        "rx ATTITUDE@10",
        "msg ATTITUDE@10",
        "rx SERVO_OUTPUT_RAW",
        "msg SERVO_OUTPUT_RAW",
        "rx ATTITUDE@20",
        "msg ATTITUDE@20",
        "tx SET_ACTUATOR_CONTROL_TARGET",
        "rx ATTITUDE_TARGET@20",
        "msg ATTITUDE_TARGET@20",
    ]
    # Each frame keeps its read's time (in order, before the command's write), its message too.
    assert tap.times["rx ATTITUDE@20"] == tap.times["msg ATTITUDE@20"]
    assert tap.times["rx ATTITUDE@10"] <= tap.times["rx ATTITUDE@20"]
    assert tap.times["rx ATTITUDE@20"] <= tap.times["tx SET_ACTUATOR_CONTROL_TARGET"]


def test_a_param_value_is_shown_at_once_before_the_parameter_client_handles_it(
    link_and_vehicle: tuple[LinkRunner, Any],
) -> None:
    link, vehicle = link_and_vehicle
    param = mavlink.MAVLink_param_value_message(
        b"ESO_L_0_1", 2.5, mavlink.MAV_PARAM_TYPE_REAL32, 10, 3
    )
    tap, seen_at_pass = _fly_one_pass(link, vehicle, [_att(10), param, _att(20)])
    # What came before the PARAM_VALUE was shown first, then the PARAM_VALUE itself, before
    # the parameter client took its value in; the newest ATTITUDE waits for the command.
    assert seen_at_pass == [
        "rx ATTITUDE@10",
        "msg ATTITUDE@10",
        "rx PARAM_VALUE",
        "msg PARAM_VALUE",
    ]
    assert tap.param_known_at_frame is False
    assert link.params is not None and "ESO_L_0_1" in link.params.values
    assert tap.calls == [*seen_at_pass, "rx ATTITUDE@20", "msg ATTITUDE@20",
                         "tx SET_ACTUATOR_CONTROL_TARGET"]  # fmt: skip


def test_without_a_card_the_taps_see_each_frame_before_it_is_handled(
    link_and_vehicle: tuple[LinkRunner, Any],
) -> None:
    """No pass listener (no card flying): nothing is held back, as before."""
    link, (sock, wire) = link_and_vehicle
    tap = CallLog(link)
    link.add_tap(tap)
    seen_by_listener: list[list[str]] = []
    link.add_listener(lambda msg, _ns: seen_by_listener.append(list(tap.calls)))
    sock.send(b"".join(wire._pack(m) for m in [_att(10), _att(20)]))
    link._wait_readable(5.0)
    link._step()
    assert seen_by_listener == [
        ["rx ATTITUDE@10", "msg ATTITUDE@10"],
        ["rx ATTITUDE@10", "msg ATTITUDE@10", "rx ATTITUDE@20", "msg ATTITUDE@20"],
    ]
