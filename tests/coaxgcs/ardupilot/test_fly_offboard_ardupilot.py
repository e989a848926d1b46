"""An off-board card flown on ArduPilot's own SITL at rate level: armed in GUIDED_NOGPS, climbed
to the card's take-off altitude, then this project's rate ESO + MPC closes the attitude loop
from the ground, sending SET_ATTITUDE_TARGET body rates (attitude ignored) with a climb-rate
thrust at the controller's period; LAND and the vehicle's own disarm at the end.

Judged on the vehicle's clock (the commands' ``time_boot_ms`` is the sample they answer, the
cycles' ``vehicle_time_s``) and by the session's events, never by wall-clock windows.
"""

from __future__ import annotations

import base64
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from coaxgcs.config import load_controller
from coaxgcs.contract.profiles import ARDUPILOT
from coaxgcs.recorder.repair import read_messages
from coaxgcs.session.autopilot_checks import RATE_LEVEL_MAX_TIMEOUT_S
from coaxgcs.session.flight import fly, load_setup
from coaxgcs.wire.codec import mavlink
from tests.coaxgcs.ardupilot.sitl import ArduPilotSitl, binary, skip_reason, wait_until_armable

pytestmark = [pytest.mark.ardupilot, pytest.mark.e2e, pytest.mark.slow]

CARD = Path("configs/cards/short-roll-step-ardupilot.toml")
PERIOD_S = load_controller().sample_time_s
ATTITUDE_IGNORE = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
#: The guided-mode setpoint timeout a rate-level card needs (preflight refuses ArduPilot's 3 s).
RATE_LEVEL_PARAMS = {"GUID_TIMEOUT": RATE_LEVEL_MAX_TIMEOUT_S}
#: Step bounds from measured runs (2026-12-20, load 8-10): figure9-ardupilot.toml off-board,
#: five steps, rise 0.42-1.12 s, overshoot 0-5.8 % where defined, end error 0.40-0.84 deg;
#: this card (its first step 0.5 s after the take-off) rose in 0.99 s and overshot by 39.5 %
#: with 0.76 deg of end error in another run: the overshoot varies from run to run, so it is
#: bounded at what keeps the 8 deg step inside its tracking limit with room (50 %: 12 deg).
#: ArduPilot's own attitude controller rises in 0.46-0.48 s with 2-5 % overshoot: these
#: bounds say the loop closes and tracks, not that it is as good.
RISE_MAX_S = 1.5
OVERSHOOT_MAX_PCT = 50.0
FINAL_ERROR_MAX_DEG = 1.5


def _sent_setpoints(log: Path) -> list[Any]:
    """The SET_ATTITUDE_TARGET frames the ground station sent, decoded from /mavlink/raw."""
    wire = mavlink.MAVLink(None)
    wire.robust_parsing = True
    out = []
    for _, _, rec in read_messages(log, "/mavlink/raw"):
        if rec["direction"] == "tx" and rec["msg_name"] == "SET_ATTITUDE_TARGET":
            out.append(wire.decode(bytearray(base64.b64decode(rec["frame_b64"]))))
    return out


def test_offboard_card_flies_at_rate_level_on_ardupilot(tmp_path: Path) -> None:
    exe = binary()
    if exe is None:
        pytest.skip(skip_reason())
    log_path = tmp_path / "offboard.mcap"
    setup = load_setup(CARD, mode="offboard", log_path=log_path)
    with ArduPilotSitl(exe, params=RATE_LEVEL_PARAMS) as sitl:
        wait_until_armable(sitl.link)
        result = fly(sitl.link, setup, vehicle_timeout_s=60.0)

    checks = {name: (ok, detail) for name, ok, detail in result.checks}
    assert result.outcome == "completed", (result.reason, result.checks)
    assert checks["loop_timing"][0] and "GUID_TIMEOUT" in checks["loop_timing"][1]
    # The safe state is the profile's, confirmed by the vehicle's own reports.
    assert result.safe_confirmed, result.safe_state
    assert ARDUPILOT.safe_mode_name in result.safe_state and "disarmed" in result.safe_state

    # The steps, judged with the session's step metrics (replay's response_metrics).
    assert [r.label for r in result.steps] == ["roll[0] step", "roll[1] step"]
    for r in result.steps:
        seen = (r.label, dict(r.values), dict(r.reasons), math.degrees(r.final_error_rad))
        rise = r.values.get("rise_time_s")
        assert rise is not None and 0 < rise < RISE_MAX_S, seen
        overshoot = r.values.get("overshoot_pct")  # None where replay defines none (reasons)
        assert overshoot is None or overshoot < OVERSHOOT_MAX_PCT, seen
        assert overshoot is not None or "overshoot_pct" in r.reasons, seen
        assert math.isfinite(r.final_error_rad), seen
        assert abs(r.final_error_rad) < math.radians(FINAL_ERROR_MAX_DEG), seen

    # Every cycle the loop ran is in the log with finite internals; a cycle not sent says why.
    cycles = [rec for _, _, rec in read_messages(log_path, "/offboard/cycle")]
    sent = [c for c in cycles if c["sent"] == 1]
    assert cycles and all(c["command_level"] == "rate" for c in cycles)
    assert all(c["reason"].startswith("stale") for c in cycles if c["sent"] == 0), [
        c["reason"] for c in cycles if c["sent"] == 0
    ]
    assert len(sent) >= 0.95 * len(cycles)
    # A fallback (Problem 10's soft-terminal re-solve: 35-42 % of the plans in the measured
    # runs, the terminal equality on the slow yaw) is logged as such and still a guarded command.
    fallbacks = [c for c in cycles if c["status"] != "not run" and c["ok"] == 0]
    assert len(fallbacks) == result.counters["fallbacks"]
    assert all(c["status"] != "solved" for c in fallbacks)
    for c in sent:
        for key in ("d_hat_roll_rad_s2", "x_s_roll_rad", "y_s_roll_rad", "rate_cmd_p_rad_s",
                    "u_s_p_rad_s", "expected_p_rad_s", "expected_q_rad_s", "expected_r_rad_s",
                    "control_roll_norm", "solve_time_s", "age_s"):  # fmt: skip
            assert c[key] is not None and math.isfinite(c[key]), (key, c)
        assert abs(c["control_roll_norm"]) <= 1.0

    # The commands on the wire: body rates with the attitude ignored, at the loop's period on
    # the vehicle's clock (each answers the sample its time_boot_ms names), within the limits.
    setpoints = _sent_setpoints(log_path)
    rates = [m for m in setpoints if m.type_mask == ATTITUDE_IGNORE]
    assert len(rates) == len(sent)
    assert ARDUPILOT.rate_response is not None
    limit = ARDUPILOT.rate_response.rate_limit_rad_s
    for m in rates:
        body = (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate)
        assert all(
            math.isfinite(v) and abs(v) <= lim + 1e-6 for v, lim in zip(body, limit, strict=True)
        )
        assert m.thrust == 0.5
    boot_s = np.array([m.time_boot_ms for m in rates]) / 1000.0
    spacing = np.diff(boot_s)
    assert np.median(spacing) == pytest.approx(PERIOD_S, abs=0.0051)
    span_s = boot_s[-1] - boot_s[0]
    assert len(rates) >= 0.95 * (span_s / PERIOD_S + 1)
    # The card lasted its whole run on the vehicle's clock: settle + the steps.
    assert span_s >= 3.5
