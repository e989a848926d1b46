"""The flight runner places each ATTITUDE sample at its vehicle-clock instant: samples read in
one burst after a stall of the ground station keep their own 10 ms spacing in the step results,
instead of sharing the burst's read time (which would date a rise during the stall late)."""

from __future__ import annotations

import dataclasses

import numpy as np

from coaxgcs.config import CONFIG_DIR, load_airframe
from coaxgcs.link.runner import LinkRunner
from coaxgcs.session.card import load_card
from coaxgcs.session.machine import Phase, Session
from coaxgcs.session.runner import FlightRunner
from coaxgcs.session.vehicle_clock import VehicleClock
from coaxgcs.wire.codec import mavlink
from coaxgcs.wire.samples import decode

PERIOD_S = 0.01
STALL = range(50, 80)  # samples 50..79 wait in the socket and are read at once, at 79's time


def _runner() -> FlightRunner:
    card = dataclasses.replace(
        load_card(CONFIG_DIR / "cards" / "short-roll-step.toml"), mode="onboard"
    )
    session = Session(card)
    link = LinkRunner("udpin:127.0.0.1:14999")  # never started: the test hands it frames
    return FlightRunner(link, session, load_airframe())


def _feed(runner: FlightRunner, n: int, armed_at_s: float) -> None:
    runner.session.armed_at_s = armed_at_s
    runner.session.phase = Phase.RUNNING  # white box: a run in progress
    for i in range(n):
        vehicle_s = 20.0 + i * PERIOD_S
        delay_s = 0.002 + (0.0005 if i % 3 else 0.0)  # the link's own small jitter
        read_s = 100.0 + i * PERIOD_S + delay_s
        if i in STALL:
            read_s = 100.0 + STALL[-1] * PERIOD_S + delay_s + 0.001
        msg = mavlink.MAVLink_attitude_message(round(vehicle_s * 1000), 0.01 * i, 0, 0, 0, 0, 0)
        runner.link.message_read_s = read_s
        runner.link.message_sample = decode(msg)
        runner._on_message(msg, 0)


def test_samples_read_in_a_burst_keep_their_vehicle_clock_spacing() -> None:
    runner = _runner()
    _feed(runner, 120, armed_at_s=100.0)
    t = np.array([row[0] for row in runner._samples])
    assert t.size == 120
    # Every sample 10 ms after the one before, the burst included (within the jitter the
    # least-delay offset leaves: 0.5 ms).
    assert np.allclose(np.diff(t), PERIOD_S, atol=6e-4), np.diff(t)[45:85]
    # And on the run's time line: sample i at i periods, plus the least delay.
    assert np.allclose(t, np.arange(120) * PERIOD_S + 0.002, atol=6e-4)


def test_a_sample_placed_before_the_run_began_is_not_in_it() -> None:
    runner = _runner()
    # Armed as read 0.5 ms after the least-delay placement of sample 0: sample 0 falls before.
    _feed(runner, 5, armed_at_s=100.0 + 0.002 + 0.0005)
    t = np.array([row[0] for row in runner._samples])
    assert t.size == 4 and t.min() >= 0.0


def test_local_time_of_is_the_least_delay_placement() -> None:
    clock = VehicleClock()
    assert np.isnan(clock.local_time_of(1.0))
    clock.observe(1.0, 11.003)
    clock.observe(1.01, 11.012)  # the least delay seen: 2 ms
    clock.observe(1.02, 11.300)  # read 278 ms late
    # Placed at the least delay (2 ms), give or take the drift allowance (1e-3 x 0.29 s).
    assert abs(clock.local_time_of(1.02) - 11.022) < 5e-4
