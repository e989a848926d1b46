"""The sans-IO link protocol with a fake clock and real frames packed in memory."""

from __future__ import annotations

from typing import Any

import pytest

from coaxgcs.link.protocol import LinkConfig, LinkProtocol
from coaxgcs.wire.codec import mavlink
from coaxgcs.wire.events import (
    IntervalRequestResult,
    LinkLost,
    LinkRegained,
    ModeChanged,
    RateShortfall,
    VehicleFound,
)
from controller.params import InvalidParameter
from tests.coaxgcs.link.vehicle_frames import FrameWire

SET_INTERVAL = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL


def _types(msgs: list[Any]) -> list[str]:
    return [m.get_type() for m in msgs]


def _interval_requests(msgs: list[Any]) -> list[tuple[int, float]]:
    return [
        (int(m.param1), m.param2)
        for m in msgs
        if m.get_type() == "COMMAND_LONG" and m.command == SET_INTERVAL
    ]


def test_gcs_heartbeat_once_per_second_even_before_a_vehicle() -> None:
    link = LinkProtocol()
    sent = []
    for i in range(50):  # 5 s at 10 Hz polls
        link.poll(i * 0.1)
        sent += link.take_outgoing()
    beats = [m for m in sent if m.get_type() == "HEARTBEAT"]
    assert len(beats) == 5
    assert all(m.type == mavlink.MAV_TYPE_GCS for m in beats)


def test_vehicle_found_by_system_and_component_ignoring_other_gcs_and_cameras() -> None:
    link = LinkProtocol()
    gcs = FrameWire(system_id=254, component_id=190)
    gcs_beat = gcs.carry(
        mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
        )
    )
    camera = FrameWire(system_id=1, component_id=100)
    cam_beat = camera.carry(
        mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_CAMERA, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
        )
    )
    assert link.receive(gcs_beat, 0.0) == []
    assert link.receive(cam_beat, 0.1) == []
    vehicle = FrameWire(system_id=1, component_id=1)
    events = link.receive(vehicle.heartbeat(), 0.2)
    assert VehicleFound(1, 1, mavlink.MAV_TYPE_COAXIAL, mavlink.MAV_AUTOPILOT_GENERIC) in events
    assert link.vehicle == (1, 1) and link.link_up


def test_link_lost_after_silence_and_regained_with_intervals_asked_again() -> None:
    link = LinkProtocol(LinkConfig(link_timeout_s=2.0, intervals_hz={"ATTITUDE": 50.0}))
    v = FrameWire()
    link.receive(v.heartbeat(), 0.0)
    link.poll(0.0)
    assert _interval_requests(link.take_outgoing()) == [(30, 20_000.0)]
    link.receive(v.ack(SET_INTERVAL, mavlink.MAV_RESULT_ACCEPTED), 0.05)
    assert link.poll(1.9) == [] and link.link_up
    events = link.poll(2.01)
    assert events == [LinkLost(pytest.approx(2.01))]  # type: ignore[arg-type]
    assert not link.link_up and link.health(2.5).heartbeat_age_s == pytest.approx(2.5)
    link.take_outgoing()
    # while lost only our heartbeat goes out
    for t in (3.0, 4.0, 5.0):
        link.poll(t)
    assert set(_types(link.take_outgoing())) == {"HEARTBEAT"}
    events = link.receive(v.heartbeat(), 6.0)
    assert LinkRegained(pytest.approx(6.0 - 2.01)) in events
    assert link.reconnects == 1 and link.link_up
    link.poll(6.0)
    assert _interval_requests(link.take_outgoing()) == [(30, 20_000.0)]


def test_interval_request_retried_then_given_up_and_refusal_reported() -> None:
    cfg = LinkConfig(
        intervals_hz={"ATTITUDE": 100.0, "SERVO_OUTPUT_RAW": 100.0},
        interval_retry_s=1.0,
        interval_attempts=3,
        link_timeout_s=100.0,
    )
    link = LinkProtocol(cfg)
    v = FrameWire()
    link.receive(v.heartbeat(), 0.0)
    events: list[Any] = []
    requests: list[tuple[float, int]] = []
    for i in range(45):
        t = i * 0.1
        events += link.poll(t)
        requests += [(t, mid) for mid, _ in _interval_requests(link.take_outgoing())]
    # ATTITUDE: asked at 0, 1, 2 s, no answer -> given up at 3 s, then SERVO_OUTPUT_RAW asked
    assert [mid for _, mid in requests[:3]] == [30, 30, 30]
    assert [round(t, 1) for t, _ in requests[:3]] == [0.0, 1.0, 2.0]
    assert IntervalRequestResult("ATTITUDE", 100.0, False, None) in events
    assert requests[3][1] == 36 and round(requests[3][0], 1) == 3.0
    refused = link.receive(v.ack(SET_INTERVAL, mavlink.MAV_RESULT_DENIED), 4.5)
    assert refused == [
        IntervalRequestResult("SERVO_OUTPUT_RAW", 100.0, False, mavlink.MAV_RESULT_DENIED)
    ]
    assert link.intervals_settled


def _attitude_granted_at_100_hz() -> tuple[LinkProtocol, FrameWire]:
    """A link whose vehicle was found at 0 s and answered its ATTITUDE request at once."""
    link = LinkProtocol(LinkConfig(intervals_hz={"ATTITUDE": 100.0}, link_timeout_s=100.0))
    v = FrameWire()
    link.receive(v.heartbeat(), 0.0)
    link.poll(0.0)
    link.receive(v.ack(SET_INTERVAL, mavlink.MAV_RESULT_ACCEPTED), 0.0)
    return link, v


def test_achieved_rates_checked_against_requests() -> None:
    link, v = _attitude_granted_at_100_hz()
    events: list[Any] = []
    for k in range(1, 400):  # 4 s at 100 Hz
        t = k * 0.01
        link.receive(v.attitude(k * 10), t)
        events += link.poll(t)
    assert not any(isinstance(e, RateShortfall) for e in events)
    assert link.health(4.0).rates_hz["ATTITUDE"] == pytest.approx(100.0, rel=0.03)
    for k in range(400, 800, 2):  # then 50 Hz
        t = k * 0.01
        link.receive(v.attitude(k * 10), t)
        events += link.poll(t)
    shortfalls = [e for e in events if isinstance(e, RateShortfall)]
    assert len(shortfalls) == 1  # reported once, not at every window
    assert shortfalls[0].message == "ATTITUDE"
    assert shortfalls[0].achieved_hz == pytest.approx(50.0, rel=0.05)


def test_sequence_losses_and_bad_frames_counted() -> None:
    link = LinkProtocol(LinkConfig(intervals_hz={}))
    v = FrameWire()
    link.receive(v.heartbeat(), 0.0)
    for k in range(10):
        link.receive(v.attitude(k), 0.01 * k)
    v.skip(7)
    link.receive(v.attitude(99), 0.2)
    link.bad_frame("invalid MAVLink CRC in msgID 30 0x1234 should be 0x4321")
    link.bad_frame("Invalid signature")
    h = link.health(0.3)
    assert h.seq_lost_total == 7
    assert h.seq_loss_percent == pytest.approx(100 * 7 / (12 + 7))
    assert (h.bad_crc_total, h.bad_signature_total) == (1, 1)


def test_timesync_round_trip_and_answering_the_vehicle() -> None:
    link = LinkProtocol(LinkConfig(intervals_hz={}))
    v = FrameWire()
    link.receive(v.heartbeat(), 10.0)
    link.poll(10.0)
    (req,) = [m for m in link.take_outgoing() if m.get_type() == "TIMESYNC"]
    assert req.tc1 == 0
    reply = v.carry(mavlink.MAVLink_timesync_message(123456789, req.ts1))
    link.receive(reply, 10.025)
    assert link.health(10.03).latency_s == pytest.approx(0.025, abs=1e-6)
    link.receive(v.carry(mavlink.MAVLink_timesync_message(0, 555)), 10.1)
    (answer,) = link.take_outgoing()
    assert answer.get_type() == "TIMESYNC" and answer.ts1 == 555 and answer.tc1 > 0


def test_mode_and_arming_changes_reported_once() -> None:
    link = LinkProtocol(LinkConfig(intervals_hz={}))
    v = FrameWire()
    events = link.receive(v.heartbeat(), 0.0)
    assert ModeChanged(False, 0, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) in events
    assert link.receive(v.heartbeat(), 1.0) == []
    events = link.receive(v.heartbeat(armed=True, custom_mode=2), 2.0)
    assert [type(e) for e in events] == [ModeChanged] and events[0].armed  # type: ignore[union-attr]


def test_config_refuses_unknown_messages_and_bad_times() -> None:
    with pytest.raises(InvalidParameter, match="unknown MAVLink message"):
        LinkConfig(intervals_hz={"ATTITUDEX": 10.0})
    with pytest.raises(InvalidParameter, match="link_timeout_s"):
        LinkConfig(link_timeout_s=0.0)


def test_long_statustext_reassembled_from_chunks() -> None:
    link = LinkProtocol(LinkConfig(intervals_hz={}))
    v = FrameWire()
    link.receive(v.heartbeat(), 0.0)
    text = "CTRL_REV: refused: CTRL_TS: 0.0512 s is not a multiple of the 0.001 s physics step"
    chunks = [text[i : i + 50] for i in range(0, len(text), 50)]
    events: list[Any] = []
    for seq, chunk in enumerate(chunks):
        msg = mavlink.MAVLink_statustext_message(4, chunk.encode(), 7, seq)
        events += link.receive(v.carry(msg), 0.1)
    assert [e.text for e in events] == [text]
    short = mavlink.MAVLink_statustext_message(6, b"armed", 0, 0)
    assert [e.text for e in link.receive(v.carry(short), 0.2)] == ["armed"]  # type: ignore[union-attr]


def test_a_rate_another_ground_station_changed_is_asked_again() -> None:
    # MAVProxy asks for its own rates every 15 s; behind it ours must be re-asserted.
    link = LinkProtocol(LinkConfig(intervals_hz={"ATTITUDE": 100.0}, link_timeout_s=100.0))
    v = FrameWire()
    link.receive(v.heartbeat(), 0.0)
    link.poll(0.0)
    first = _interval_requests(link.take_outgoing())
    link.receive(v.ack(SET_INTERVAL, mavlink.MAV_RESULT_ACCEPTED), 0.0)
    sent: list[Any] = []
    for k in range(1, 400):  # 4 s at 100 Hz: nothing asked again
        t = k * 0.01
        link.receive(v.attitude(k * 10), t)
        link.poll(t)
        sent += link.take_outgoing()
    assert first == [(mavlink.MAVLINK_MSG_ID_ATTITUDE, 1e4)] and not _interval_requests(sent)
    for k in range(400, 800, 25):  # someone else set 4 Hz
        t = k * 0.01
        link.receive(v.attitude(k * 10), t)
        link.poll(t)
        sent += link.take_outgoing()
    again = _interval_requests(sent)
    assert again[0] == (mavlink.MAVLINK_MSG_ID_ATTITUDE, 1e4)
    # One request (its retries carry a confirmation count), not one at every window.
    firsts = [m for m in sent if m.get_type() == "COMMAND_LONG" and m.confirmation == 0]
    assert len(firsts) == 1
    # The vehicle answers and sends at 100 Hz again: the rate is measured back.
    link.receive(v.ack(SET_INTERVAL, mavlink.MAV_RESULT_ACCEPTED), 8.0)
    for k in range(800, 1200):
        t = k * 0.01
        link.receive(v.attitude(k * 10), t)
        link.poll(t)
    assert link.health(12.0).rates_hz["ATTITUDE"] == pytest.approx(100.0, rel=0.03)
    assert link.intervals_settled


def test_reassert_intervals_asks_again_for_unchanged_rates() -> None:
    link, _ = _attitude_granted_at_100_hz()
    link.take_outgoing()
    link.request_intervals({"ATTITUDE": 100.0})  # unchanged: nothing to ask
    link.poll(0.1)
    assert not _interval_requests(link.take_outgoing())
    link.reassert_intervals(["ATTITUDE", "NOT_CONFIGURED"])
    link.poll(0.2)
    assert _interval_requests(link.take_outgoing()) == [(mavlink.MAVLINK_MSG_ID_ATTITUDE, 1e4)]


def test_rates_are_measured_only_after_the_last_interval_answer_heard() -> None:
    # The card asks 50 Hz while the connect's 100 Hz request is still unanswered: the late
    # answer to the dropped request is taken for the new one, and the real answer comes a
    # round trip later. Rates measured from the first "answer" would include 100 Hz traffic.
    link = LinkProtocol(LinkConfig(intervals_hz={"ATTITUDE": 100.0}, link_timeout_s=100.0))
    v = FrameWire()
    link.receive(v.heartbeat(), 0.0)
    link.poll(0.0)
    assert _interval_requests(link.take_outgoing()) == [(30, 1e4)]
    link.request_intervals({"ATTITUDE": 50.0})  # the 100 Hz request is dropped in flight
    link.poll(0.1)
    assert _interval_requests(link.take_outgoing()) == [(30, 2e4)]
    link.receive(v.ack(SET_INTERVAL, mavlink.MAV_RESULT_ACCEPTED), 0.2)  # the 100 Hz one's
    assert link.intervals_settled  # taken for the 50 Hz request's: it cannot tell
    for k in range(1, 40):
        link.poll(0.2 + 0.05 * k)
    assert link.rates_measured  # (windows after that answer)
    link.receive(v.ack(SET_INTERVAL, mavlink.MAV_RESULT_ACCEPTED), 2.2)  # the 50 Hz one's
    assert not link.rates_measured  # judged afresh from now
    t = 2.2
    while not link.rates_measured and t < 6.0:
        t = round(t + 0.05, 6)
        link.poll(t)
    assert 3.2 <= t <= 2.2 + 2 * link.config.rate_window_s + 0.1
    # Another ground station's answer (addressed to it) is not ours: the rates stay measured.
    other = v.carry(mavlink.MAVLink_command_ack_message(SET_INTERVAL, 0, 0, 0, 77, 190))
    link.receive(other, t)
    assert link.rates_measured


def test_a_health_snapshot_carries_the_measured_flag_of_its_own_rates() -> None:
    # A snapshot's rates go with its flag only: a session judged a snapshot's old rates by
    # the protocol's newer flag (57.5 Hz of a 50 Hz stream, a window from before the change).
    link, v = _attitude_granted_at_100_hz()
    t = 0.0
    while not link.rates_measured:
        t = round(t + 0.01, 6)
        link.receive(v.attitude(int(t * 1000)), t)
        link.poll(t)
    measured = link.health(t)
    assert measured.rates_measured and measured.rates_hz["ATTITUDE"] == pytest.approx(100, rel=0.05)
    link.request_intervals({"ATTITUDE": 50.0})
    assert measured.rates_measured  # that snapshot is what it was ...
    assert not link.health(t).rates_measured  # ... a new one says its rates are not measured
