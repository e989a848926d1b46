"""What ``coaxgcs fly`` prints at the end: no step table for a card that never flew."""

from __future__ import annotations

import math

import pytest

from coaxgcs.commands.fly import print_result
from coaxgcs.session.results import FlightResult, StepResult


def _steps() -> list[StepResult]:
    # What step_results gives for a card that never ran: one row per step, nothing measured.
    return [StepResult("roll 1", 0.5, math.radians(8.0), {}, {"rise_time_s": "no samples"})]


def test_failed_preflight_prints_no_step_table_and_says_why(
    capsys: pytest.CaptureFixture[str],
) -> None:
    checks = [("link_healthy", True, "ok"), ("parameters_verified", False, "AF_TLIM_R missing")]
    result = FlightResult("preflight_failed", "preflight check parameters_verified failed",
                          checks, _steps())  # fmt: skip
    print_result(result)
    out = capsys.readouterr().out
    assert "rise_s" not in out and "roll 1" not in out
    assert "steps: none flown (preflight failed, nothing was armed)" in out
    assert "safe state" not in out  # nothing was armed, nothing to confirm


def test_flown_card_prints_its_steps_and_the_confirmed_safe_state(
    capsys: pytest.CaptureFixture[str],
) -> None:
    result = FlightResult("completed", "card complete", [], _steps(),
                          safe_state="vehicle confirmed HOLD + disarmed at +0.1 s")  # fmt: skip
    print_result(result)
    out = capsys.readouterr().out
    assert "rise_s" in out and "roll 1" in out
    assert "safe state: vehicle confirmed HOLD + disarmed at +0.1 s" in out


def test_preflight_output_prints_the_card_limits_and_which_are_defaults(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from coaxgcs.config import from_mapping
    from coaxgcs.session.card import AbortLimits

    limits = from_mapping(AbortLimits, {"max_abs_roll_deg": 20.0})
    checks = [("link_healthy", False, "no heartbeat")]
    print_result(FlightResult("preflight_failed", "link", checks, []), limits)
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"preflight limits: {limits.describe()}"
    assert "|roll| < 20 deg" in lines[0] and "(defaults: " in lines[0]
    assert "max_abs_roll_deg" not in lines[0].split("(defaults: ")[1]
    assert lines[1].startswith("preflight link_healthy: FAILED")
