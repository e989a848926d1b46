"""An on-board card flown on ArduPilot's own SITL: armed in GUIDED_NOGPS, climbed to the card's
take-off altitude, the roll steps flown as SET_ATTITUDE_TARGET with a climb-rate thrust, then
LAND and the vehicle's own disarm; replay finds the card's steps in the MCAP and in the
vehicle's DataFlash log of the same flight.

The SITL is started here (``COAXGCS_ARDUPILOT_SITL``) and stopped at the end; timing is the
vehicle's (the SITL's pre-arm checks pass on its clock, the card runs on its telemetry).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from coaxgcs.session.flight import fly, load_setup
from replay.log import load
from replay.steps import find_steps
from tests.coaxgcs.ardupilot.sitl import (
    FAST_ATTITUDE_LOGGING,
    ArduPilotSitl,
    binary,
    dataflash_logs,
    skip_reason,
    wait_until_armable,
)

pytestmark = [pytest.mark.ardupilot, pytest.mark.e2e, pytest.mark.slow]

CARD = Path("configs/cards/short-roll-step.toml")


def test_short_card_flies_onboard_on_ardupilot_and_replay_finds_its_steps(tmp_path: Path) -> None:
    exe = binary()
    if exe is None:
        pytest.skip(skip_reason())
    log_path = tmp_path / "flight.mcap"
    setup = load_setup(CARD, mode="onboard", log_path=log_path)
    with ArduPilotSitl(exe, params=FAST_ATTITUDE_LOGGING) as sitl:
        wait_until_armable(sitl.link)
        result = fly(sitl.link, setup, vehicle_timeout_s=60.0)
        bins = dataflash_logs(sitl.workdir)
        bin_log = load(bins[-1]) if bins else None

    checks = {name: (ok, detail) for name, ok, detail in result.checks}
    assert result.outcome == "completed", (result.reason, result.checks)
    assert checks["parameters_verified"][0] and "GUID_OPTIONS" in checks["parameters_verified"][1]
    assert result.safe_confirmed, result.safe_state
    # Both steps of the card flown, each reaching its new level (rise time measured).
    assert [r.label for r in result.steps] == ["roll[0] step", "roll[1] step"]
    for r in result.steps:
        rise = r.values.get("rise_time_s")
        assert rise is not None and 0 < rise < 1.5, (r.label, r.values, r.reasons)
        assert math.isfinite(r.final_error_rad) and abs(r.final_error_rad) < math.radians(2)

    flown = load(log_path)
    steps = find_steps(flown, "roll")
    levels = [round(math.degrees(s.final_rad)) for s in steps]
    assert levels == [8, 0], [(s.start_s, s.final_rad, s.source) for s in steps]
    assert all(s.marked for s in steps)  # the session's step markers are in the log

    assert bin_log is not None, f"no DataFlash log under {sitl.workdir / 'logs'}"
    assert bin_log.rate_hz > 100  # ANG at the loop rate, not ATT's 10 Hz
    # ArduPilot's logged attitude target (ANG.DesRoll) is its input-shaped ramp (~0.5 s for
    # 8-15 deg), not the step sent: replay's default detection allows it by itself.
    bin_steps = find_steps(bin_log, "roll")
    assert [round(math.degrees(s.final_rad)) for s in bin_steps] == [8, 0], [
        (s.start_s, s.final_rad, s.source) for s in bin_steps
    ]
