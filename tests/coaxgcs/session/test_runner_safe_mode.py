"""The flight runner: a cycle with no vehicle is not logged as sent; the safing summary names
the autopilot's safe mode (LAND on ArduPilot)."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from coaxgcs.config import CONFIG_DIR, load_airframe, load_controller
from coaxgcs.link.runner import LinkRunner
from coaxgcs.session.autopilot_vehicle import ArduPilotVehicle
from coaxgcs.session.card import load_card
from coaxgcs.session.events import AttitudeSample, ControlCycle, VehicleReport
from coaxgcs.session.machine import Session
from coaxgcs.session.offboard import CycleRecord, OffboardLoop, offboard_controller
from coaxgcs.session.runner import FlightRunner
from coaxgcs.session.safing import Safing

AIRFRAME = load_airframe()
CFG = load_controller()


def _offboard_card():  # type: ignore[no-untyped-def]
    card = load_card(CONFIG_DIR / "cards" / "short-roll-step.toml")
    return dataclasses.replace(card, mode="offboard")


def test_a_cycle_with_no_vehicle_is_withdrawn_not_logged_as_sent() -> None:
    link = LinkRunner("udpin:127.0.0.1:14999")  # never started: no vehicle is known
    loop = OffboardLoop(
        offboard_controller(AIRFRAME, CFG), AIRFRAME, telemetry_period_s=0.01, clock=time.monotonic
    )
    loop.reset()
    runner = FlightRunner(link, Session(_offboard_card()), AIRFRAME, loop=loop)
    records: list[CycleRecord] = []

    class Seen:
        def on_cycle(self, rec: CycleRecord) -> None:
            records.append(rec)

    runner.add_observer(Seen())  # type: ignore[arg-type]
    now = time.monotonic()
    sample = AttitudeSample(now, 10.0, np.zeros(3), np.zeros(3))
    runner._control(ControlCycle(sample, np.array([0.1, 0.0, 0.0]), 0.0), now)
    assert len(records) == 1 and not records[0].sent
    assert records[0].reason == "not sent: no vehicle"
    assert (loop.counters.sent, loop.counters.stale) == (0, 1)


def test_the_safing_summary_names_the_autopilots_safe_mode() -> None:
    adapter = ArduPilotVehicle()
    card = load_card(CONFIG_DIR / "cards" / "figure9-ardupilot.toml")
    session = Session(dataclasses.replace(card, mode="onboard"))
    FlightRunner(LinkRunner("udpin:127.0.0.1:14999"), session, AIRFRAME, vehicle=adapter)
    assert session.safe_mode_name == "LAND"
    safing = Safing(disarm=True, safe_mode_name=session.safe_mode_name)
    safing.start(0.0)
    safing.handle(VehicleReport(0.5, False, "hold"))
    assert safing.summary == "vehicle confirmed LAND + disarmed at +0.5 s"
    assert Safing().safe_mode_name == "HOLD"  # this project's SITL
