"""The ground station's sans-IO protocol and parameter client wired to the SITL's sans-IO vehicle
in memory: real frames both ways (packed, numbered, parsed), one simulated clock, no sockets."""

from __future__ import annotations

from typing import Any

import pytest

from coaxgcs.link.protocol import LinkConfig, LinkProtocol
from coaxgcs.params.client import DownloadDone, ParamClient, SetDone
from coaxgcs.sitl.config import load_sitl
from coaxgcs.sitl.vehicle import Vehicle
from coaxgcs.wire.codec import mavlink
from coaxgcs.wire.events import IntervalRequestResult, LinkLost, VehicleFound
from controller.params import InvalidParameter


class Wire:
    """Both directions of a link: each side packs with its own ids and parses the other's."""

    def __init__(self, vehicle: Vehicle) -> None:
        self.vehicle = vehicle
        self.v_mav = mavlink.MAVLink(None, srcSystem=vehicle.sysid, srcComponent=vehicle.compid)
        self.g_mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        for mav in (self.v_mav, self.g_mav):
            mav.robust_parsing = True
        self.vehicle_alive = True

    @staticmethod
    def _carry(msgs: list[Any], sender: Any, receiver: Any) -> list[Any]:
        out: list[Any] = []
        for m in msgs:
            buf = m.pack(sender)
            sender.seq = (sender.seq + 1) % 256
            out += receiver.parse_buffer(buf) or []
        return out

    def to_gcs(self) -> list[Any]:
        msgs = self.vehicle.take_outgoing()
        return self._carry(msgs, self.v_mav, self.g_mav) if self.vehicle_alive else []

    def to_vehicle(self, msgs: list[Any]) -> None:
        if self.vehicle_alive:
            for m in self._carry(msgs, self.g_mav, self.v_mav):
                self.vehicle.receive(m)


def _run(
    wire: Wire,
    link: LinkProtocol,
    until_s: float,
    t0: float = 0.0,
    params: ParamClient | None = None,
) -> tuple[list[Any], dict[str, int]]:
    """Step both sides every 2 ms of simulated time; events and received message counts."""
    events: list[Any] = []
    counts: dict[str, int] = {}
    t = t0
    while t < until_s:
        t = round(t + 0.002, 6)
        wire.vehicle.advance_to(t)
        for msg in wire.to_gcs():
            counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
            events += link.receive(msg, t)
            if params is not None:
                events += params.receive(msg, t)
        events += link.poll(t)
        out = link.take_outgoing()
        if params is not None:
            events += params.poll(t)
            out += params.take_outgoing()
        wire.to_vehicle(out)
    return events, counts


@pytest.fixture
def wire() -> Wire:
    return Wire(Vehicle(load_sitl(), seed=3))


def test_vehicle_found_intervals_granted_and_rates_achieved_in_simulated_time(wire: Wire) -> None:
    link = LinkProtocol(LinkConfig(intervals_hz={"ATTITUDE": 100.0, "SERVO_OUTPUT_RAW": 100.0}))
    events, _ = _run(wire, link, 2.0)
    assert VehicleFound(1, 1, mavlink.MAV_TYPE_COAXIAL, mavlink.MAV_AUTOPILOT_GENERIC) in events
    granted = [e for e in events if isinstance(e, IntervalRequestResult)]
    assert [(g.message, g.accepted) for g in granted] == [
        ("ATTITUDE", True),
        ("SERVO_OUTPUT_RAW", True),
    ]
    events, counts = _run(wire, link, 5.0, t0=2.0)
    assert counts["ATTITUDE"] == pytest.approx(300, abs=2)  # 3 simulated seconds at 100 Hz
    assert counts["SERVO_OUTPUT_RAW"] == pytest.approx(300, abs=2)
    h = link.health(5.0)
    assert h.rates_hz["ATTITUDE"] == pytest.approx(100.0, rel=0.02)
    assert h.shortfalls(0.2) == {} and h.seq_lost_total == 0
    assert h.latency_s is not None and h.latency_s < 0.01  # TIMESYNC answered within a step


def test_rates_requested_later_replace_the_configured_ones_and_are_measured_afresh(
    wire: Wire,
) -> None:
    link = LinkProtocol(LinkConfig(intervals_hz={"ATTITUDE": 100.0, "SERVO_OUTPUT_RAW": 100.0}))
    _run(wire, link, 3.0)
    assert link.rates_measured and link.health(3.0).rates_hz["ATTITUDE"] == pytest.approx(
        100, rel=0.02
    )
    link.request_intervals({"ATTITUDE": 50.0, "SERVO_OUTPUT_RAW": 100.0, "ATTITUDE_TARGET": 25.0})
    # the 100 Hz window is no measure of the new rates
    assert not link.rates_measured
    events, _ = _run(wire, link, 3.1, t0=3.0)
    granted = [
        (e.message, e.rate_hz, e.accepted) for e in events if isinstance(e, IntervalRequestResult)
    ]
    # SERVO_OUTPUT_RAW is unchanged: not asked again
    assert granted == [("ATTITUDE", 50.0, True), ("ATTITUDE_TARGET", 25.0, True)]
    assert not link.rates_measured  # answered, but no whole window since
    measured_at = None
    t = 3.1
    while measured_at is None and t < 6.0:
        _run(wire, link, t + 0.1, t0=t)
        t = round(t + 0.1, 6)
        if link.rates_measured:
            measured_at = t
    assert measured_at is not None and measured_at <= 3.1 + 2 * link.config.rate_window_s + 0.1
    h = link.health(t)
    assert h.rates_hz["ATTITUDE"] == pytest.approx(50.0, rel=0.05)
    assert h.rates_hz["SERVO_OUTPUT_RAW"] == pytest.approx(100.0, rel=0.05)
    assert h.requested_hz == {"ATTITUDE": 50.0, "SERVO_OUTPUT_RAW": 100.0, "ATTITUDE_TARGET": 25.0}
    assert h.shortfalls(0.2) == {}
    with pytest.raises(InvalidParameter, match="ATTITUDEX"):
        link.request_intervals({"ATTITUDEX": 10.0})
    assert "ATTITUDEX" not in link.config.intervals_hz and link.rates_measured


def test_silent_vehicle_is_lost_after_the_timeout(wire: Wire) -> None:
    link = LinkProtocol(LinkConfig(link_timeout_s=1.5, intervals_hz={}))
    _run(wire, link, 1.2)
    assert link.link_up
    wire.vehicle_alive = False
    events, _ = _run(wire, link, 4.0, t0=1.2)
    (lost,) = [e for e in events if isinstance(e, LinkLost)]
    assert 1.5 < lost.silence_s < 1.6


def test_parameter_download_and_verified_sets_against_the_vehicle(wire: Wire) -> None:
    link = LinkProtocol(LinkConfig(intervals_hz={}))
    params = ParamClient((1, 1))
    _run(wire, link, 0.5)
    params.download(0.5)
    events, _ = _run(wire, link, 2.0, t0=0.5, params=params)
    (done,) = [e for e in events if isinstance(e, DownloadDone)]
    assert done.complete and done.total == len(wire.vehicle.params)
    assert {k: v.value for k, v in done.values.items()} == wire.vehicle.params.snapshot()
    params.set("MPC_Q2", 55.5, 2.0)
    params.set("MPC_N", 31.0, 2.0)  # beyond the vehicle's range [1, 30]
    events, _ = _run(wire, link, 3.0, t0=2.0, params=params)
    results = {e.name: e for e in events if isinstance(e, SetDone)}
    assert results["MPC_Q2"].ok and wire.vehicle.params["MPC_Q2"] == 55.5
    assert not results["MPC_N"].ok and results["MPC_N"].actual == 4.0
    assert wire.vehicle.params["MPC_N"] == 4.0
