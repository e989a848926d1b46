"""The link's rate meter: a type that carries the vehicle's clock is measured on it, so a stall
on either side is not a change of rate; losses still are; without usable stamps, receive
counts are used."""

from __future__ import annotations

import pytest

from coaxgcs.link.health import RateMeter
from coaxgcs.wire.codec import mavlink
from coaxgcs.wire.samples import vehicle_time_s

PERIOD_S = 0.02  # 50 Hz on the vehicle's clock


def _window(meter: RateMeter, received_at: list[float], sent_at: list[float], end: float) -> None:
    for now, stamp in zip(received_at, sent_at, strict=True):
        meter.count("ATTITUDE", now, stamp_s=stamp)
        meter.count("HEARTBEAT", now)
    assert meter.tick(end)


def test_a_backlog_read_at_once_is_the_rate_it_was_sent_at() -> None:
    meter = RateMeter(1.0)
    meter.tick(0.0)
    # 90 messages sent 20 ms apart (1.8 s of the vehicle's time) all read within one 1 s
    # window, after this process or the vehicle had stalled: 90 Hz counted on arrival.
    sent = [k * PERIOD_S for k in range(90)]
    received = [0.5 + k * 0.005 for k in range(90)]
    _window(meter, received, sent, 1.0)
    assert meter.rate("ATTITUDE") == pytest.approx(50.0)
    assert meter.rate("HEARTBEAT") == pytest.approx(90.0)  # no stamps: receive counts


def test_losses_lower_the_rate_on_the_vehicle_s_clock_too() -> None:
    meter = RateMeter(1.0)
    meter.tick(0.0)
    sent = [k * PERIOD_S for k in range(50) if k % 2 == 0]  # every other one lost
    _window(meter, [s + 0.001 for s in sent], sent, 1.0)
    assert meter.rate("ATTITUDE") == pytest.approx(25.0, rel=0.03)


@pytest.mark.parametrize(
    "sent",
    [
        [0.0, 0.0, 0.0],  # a vehicle that fills in no time
        [10.0, 10.02, 0.0, 0.02],  # a reboot in the window
        [0.0, 0.02],  # too few to span anything
    ],
)
def test_unusable_stamps_fall_back_to_receive_counts(sent: list[float]) -> None:
    meter = RateMeter(1.0)
    meter.tick(0.0)
    _window(meter, [0.1 * (k + 1) for k in range(len(sent))], sent, 1.0)
    assert meter.rate("ATTITUDE") == pytest.approx(len(sent) / 1.0)


def test_the_vehicle_clock_of_a_message() -> None:
    attitude = mavlink.MAVLink_attitude_message(12_345, 0, 0, 0, 0, 0, 0)
    servo = mavlink.MAVLink_servo_output_raw_message(2_000_000, 0, 1500, 1500, 1500, 0, 0, 0, 0, 0)
    heartbeat = mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 0, 3)
    assert vehicle_time_s(attitude) == pytest.approx(12.345)
    assert vehicle_time_s(servo) == pytest.approx(2.0)
    assert vehicle_time_s(heartbeat) is None
