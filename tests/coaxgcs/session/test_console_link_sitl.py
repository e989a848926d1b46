"""Many cards on one link, as the console runs them: against the real SITL over loopback UDP.

Each card attaches a listener to the shared :class:`LinkRunner` and each gain upload subscribes
an event queue; a long console session must not pile them up. The cards are short (one 5 deg
step and back) so the whole file stays near half a minute on the shared machine.
"""

from __future__ import annotations

import gc
import re
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from coaxgcs.config import from_mapping, load_airframe, load_controller
from coaxgcs.link.protocol import LinkConfig
from coaxgcs.link.runner import LinkRunner
from coaxgcs.params.gains import upload_gains
from coaxgcs.session.card import StepCard
from coaxgcs.session.flight import io_checks
from coaxgcs.session.machine import Session
from coaxgcs.session.offboard import OffboardLoop, offboard_controller
from coaxgcs.session.results import FlightResult
from coaxgcs.session.runner import FlightRunner
from coaxgcs.sitl.launcher import SitlProcess

pytestmark = pytest.mark.slow

#: What the console asks for when it connects (coaxgcs.console.engine, default telemetry rate).
CONSOLE_INTERVALS_HZ = {"ATTITUDE": 100.0, "SERVO_OUTPUT_RAW": 100.0, "ATTITUDE_TARGET": 50.0}


def _card(mode: str, telemetry_rate_hz: float) -> StepCard:
    return from_mapping(
        StepCard,
        {
            "name": f"console-{mode}-{telemetry_rate_hz:g}",
            "mode": mode,
            "telemetry_rate_hz": telemetry_rate_hz,
            "settle_s": 0.5,
            "limits": {"max_link_silence_s": 0.3, "max_abs_roll_deg": 20.0},
            "roll": [
                {"kind": "step", "angle_deg": 5.0, "duration_s": 1.5},
                {"kind": "step", "angle_deg": 0.0, "duration_s": 1.0},
            ],
        },
    )


def _fly_card(link: LinkRunner, card: StepCard, running: list[float]) -> FlightResult:
    """Fly ``card``; ``running`` gets the (monotonic) time of each status line while it runs."""
    airframe, controller = load_airframe(), load_controller()
    loop = None
    if card.mode == "offboard":
        loop = OffboardLoop(
            offboard_controller(airframe, controller),
            airframe,
            telemetry_period_s=1.0 / card.telemetry_rate_hz,
            clock=time.monotonic,
        )
        loop.reset()
    period = controller.sample_time_s

    checks = io_checks(link, card, airframe, controller, period)  # the console's checks
    gc_during: list[bool] = []
    verify = checks["parameters_verified"]

    def verify_noting_gc() -> tuple[bool, str]:
        gc_during.append(gc.isenabled())
        return verify()

    checks["parameters_verified"] = verify_noting_gc

    def on_status(line: str) -> None:
        if line.startswith("running"):
            running.append(time.monotonic())

    runner = FlightRunner(
        link, Session(card), airframe, loop=loop, checks=checks, on_status=on_status
    )
    result = runner.run(timeout_s=60.0)
    # No collector pause inside a card: off while it runs, on again afterwards.
    assert gc_during == [False] and gc.isenabled()
    return result


def _checked_rates(result: FlightResult) -> dict[str, float]:
    """The rates the ``message_rates`` check measured, from its detail."""
    detail = next(d for name, ok, d in result.checks if name == "message_rates" and ok)
    found = re.findall(r"([A-Z_]+) ([0-9.]+) Hz", detail)
    return {name: float(hz) for name, hz in found}


# Serial: an off-board card flown from this process. Its loop_timing preflight rightly refuses a
# machine too loaded to close the loop in time (beside another test at load 6: loop p99 75.7 ms
# against the 50 ms stale limit), and a refused card is not what this test is about.
@pytest.mark.serial
def test_cards_on_one_link_get_their_rates_and_leave_no_listener_or_subscriber_behind(
    tmp_path: Path,
) -> None:
    parm = tmp_path / "sitl.parm"
    parm.write_text("FS_OFFB_TO_MS 300\n")  # as tests/coaxgcs/session/test_flight_sitl.py
    with (
        SitlProcess("udpin:127.0.0.1:0", speedup=1.0, params_file=parm) as sitl,
        LinkRunner(
            sitl.gcs_link, link_config=LinkConfig(intervals_hz=CONSOLE_INTERVALS_HZ)
        ) as link,
    ):
        link.wait_for_vehicle(15.0)
        # the console's own: telemetry for the plots, acks for the event log, link events
        attitude: list[tuple[float, int]] = []  # (ground monotonic s, vehicle time_boot_ms)

        def console_telemetry(msg: Any, _ns: int) -> None:
            if msg.get_type() == "ATTITUDE":
                attitude.append((time.monotonic(), int(msg.time_boot_ms)))

        link.add_listener(console_telemetry)
        console_events = link.subscribe()
        base = (link.listener_count, link.subscriber_count)
        assert base == (1, 1)

        running: list[float] = []
        offboard = _fly_card(link, _card("offboard", 50.0), running)
        assert offboard.outcome == "completed", offboard.reason
        assert (link.listener_count, link.subscriber_count) == base
        # The card asked 50 Hz of a link streaming 100 Hz: the vehicle sent 50 Hz during the
        # card (20 ms apart on its own clock), and preflight measured the new rate, not the
        # old one, on the vehicle's clock (counted on arrival, a window after a stall read 61
        # and 91 Hz on a loaded machine).
        assert _vehicle_interval_ms(attitude, *_last_seconds(running)) == pytest.approx(20, abs=1)
        got = _checked_rates(offboard)
        assert got["ATTITUDE"] == pytest.approx(50.0, rel=0.05), got
        assert got["SERVO_OUTPUT_RAW"] == pytest.approx(50.0, rel=0.05), got
        # ... and the console's own rate is back once the card is over
        deadline = time.monotonic() + 20.0  # a bound on a test gone wrong
        while time.monotonic() < deadline and not (
            link.requested_intervals_hz == CONSOLE_INTERVALS_HZ and link.rates_measured
        ):
            time.sleep(0.05)
        assert link.requested_intervals_hz == CONSOLE_INTERVALS_HZ and link.rates_measured
        # the next 100 attitudes heard are 10 ms apart on the vehicle's clock
        heard = len(attitude)
        while len(attitude) < heard + 101 and time.monotonic() < deadline:
            time.sleep(0.05)
        boot_ms = [ms for _, ms in attitude[heard : heard + 101]]
        assert len(boot_ms) == 101 and np.median(np.diff(boot_ms)) == pytest.approx(10, abs=1)

        running.clear()
        onboard = _fly_card(link, _card("onboard", 100.0), running)  # uploads gains in preflight
        assert onboard.outcome == "completed", onboard.reason
        assert "gains_uploaded" in [name for name, ok, _ in onboard.checks if ok]
        assert _vehicle_interval_ms(attitude, *_last_seconds(running)) == pytest.approx(10, abs=1)
        assert (link.listener_count, link.subscriber_count) == base

        # a second upload, straight from the console's parameter screen
        report = upload_gains(link, load_controller(), load_airframe())
        assert report.ok, report.summary()
        assert (link.listener_count, link.subscriber_count) == base
        assert not console_events.empty()  # the console's own subscription kept working


def _last_seconds(running: list[float], span_s: float = 1.5) -> tuple[float, float]:
    """The last ``span_s`` (at most) of ground time in which the card was seen running."""
    assert running, "the card never ran"
    return max(running[0], running[-1] - span_s), running[-1]


def _vehicle_interval_ms(samples: list[tuple[float, int]], t_from: float, t_to: float) -> float:
    """Median spacing of ATTITUDE on the vehicle's clock for those received in [from, to]."""
    boot_ms = [ms for t, ms in list(samples) if t_from <= t <= t_to]
    assert len(boot_ms) > 20, f"only {len(boot_ms)} ATTITUDE in the window"
    return float(np.median(np.diff(boot_ms)))
