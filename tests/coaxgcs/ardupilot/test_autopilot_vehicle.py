"""The vehicle adapter in memory: what the session's words mean on ArduPilot, and this SITL's
contract unchanged (no SITL needed)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from coaxgcs.contract.profiles import ARDUPILOT, COAXGCS
from coaxgcs.errors import ConfigError
from coaxgcs.session.autopilot_vehicle import (
    TAKEOFF_CLIMB_THRUST,
    ArduPilotVehicle,
    VehicleAdapter,
    vehicle_adapter,
)
from coaxgcs.session.card import load_card
from coaxgcs.session.events import CommandResult, VehicleReport
from coaxgcs.wire.codec import mavlink

GUIDED_NOGPS, LAND, STABILIZE = 20, 9, 0


def _alt(metres: float) -> object:
    return mavlink.MAVLink_global_position_int_message(0, 0, 0, 0, int(metres * 1000), 0, 0, 0, 0)


def test_contract_adapter_keeps_this_sitls_modes_and_attitude_only_setpoints() -> None:
    adapter = vehicle_adapter(COAXGCS)
    assert type(adapter) is VehicleAdapter
    assert adapter.mode_name(1) == "onboard" and adapter.mode_params("hold")[1] == 3.0
    msg = adapter.attitude_target(0, 1, 1, [0.1, 0.0, 0.0])
    assert msg.type_mask == 0b0100_0111 and msg.thrust == 0.0


def test_ardupilot_modes_and_climb_rate_thrust() -> None:
    ap = vehicle_adapter(ARDUPILOT, takeoff_altitude_m=2.0)
    assert isinstance(ap, ArduPilotVehicle)
    assert ap.mode_name(GUIDED_NOGPS) == "onboard" and ap.mode_name(LAND) == "hold"
    assert ap.mode_name(STABILIZE) == "unknown"
    assert ap.mode_params("onboard")[1] == GUIDED_NOGPS and ap.mode_params("hold")[1] == LAND
    msg = ap.attitude_target(0, 1, 1, [math.radians(10), 0.0, 0.0])
    assert msg.thrust == 0.5 and not msg.type_mask & 0b0100_0000  # thrust used: climb rate 0


def test_ardupilot_is_armed_for_the_session_only_at_the_takeoff_altitude() -> None:
    ap = ArduPilotVehicle(takeoff_altitude_m=2.0, reference_period_s=0.02)
    assert ap.filter(CommandResult(0.0, "arm", True, "ACCEPTED")) == []  # no clock start
    assert ap.filter(VehicleReport(0.1, True, "onboard")) == [VehicleReport(0.1, False, "onboard")]
    sent = ap.tick(0.2, 0, 1, 1)
    assert len(sent) == 1 and sent[0].thrust == TAKEOFF_CLIMB_THRUST  # climbing, level
    ap.observe(_alt(1.0), 0.5)
    assert ap.filter(VehicleReport(0.6, True, "onboard")) == [VehicleReport(0.6, False, "onboard")]
    ap.observe(_alt(1.95), 1.0)
    assert ap.filter(VehicleReport(1.1, True, "onboard")) == [VehicleReport(1.1, True, "onboard")]
    assert ap.tick(1.2, 0, 1, 1) == []  # the session's references from now on


def test_ardupilot_refusal_names_prearm_texts_and_a_disarm_in_takeoff_is_a_refusal() -> None:
    ap = ArduPilotVehicle()
    text = mavlink.MAVLink_statustext_message(3, b"PreArm: Throttle below failsafe")
    ap.observe(text, 0.0)
    (refusal,) = ap.filter(CommandResult(0.1, "arm", False, "FAILED"))
    assert isinstance(refusal, CommandResult) and not refusal.accepted
    assert refusal.detail == "FAILED (PreArm: Throttle below failsafe)"
    ap2 = ArduPilotVehicle()
    ap2.filter(VehicleReport(0.0, True, "onboard"))
    (gone,) = ap2.filter(VehicleReport(0.5, False, "onboard"))
    assert isinstance(gone, CommandResult) and "disarmed during take-off" in gone.detail


def test_card_takeoff_altitude_is_validated() -> None:
    card = load_card("configs/cards/short-roll-step.toml")
    assert card.takeoff_altitude_m == 2.0
    for bad in (math.nan, 0.2, 60.0):
        with pytest.raises((ConfigError, ValueError), match="takeoff_altitude_m"):
            dataclasses.replace(card, takeoff_altitude_m=bad)
