"""Pure parts of the preflight checks and of the runner: parameter comparison, disturbance
parameters, per-step results, the step mark's log record."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coaxgcs.config import CONFIG_DIR, load_airframe
from coaxgcs.session.card import load_card
from coaxgcs.session.checks import compare_params, disturbance_params, expected_airframe_params
from coaxgcs.session.events import Mark
from coaxgcs.session.machine import Session
from coaxgcs.session.results import format_steps, step_results
from coaxgcs.session.run_log import mark_record

AIRFRAME = load_airframe()
SHORT = load_card(CONFIG_DIR / "cards" / "short-roll-step.toml")
FIGURE9 = load_card(CONFIG_DIR / "cards" / "figure9.toml")


def _vehicle_params() -> dict[str, float]:
    return {**expected_airframe_params(AIRFRAME), "FS_OFFB_TO_MS": 100.0}


def test_matching_parameters_pass() -> None:
    ok, detail = compare_params(_vehicle_params(), AIRFRAME, SHORT, 0.05)
    assert ok and "11 airframe parameters match" in detail


@pytest.mark.parametrize(
    ("change", "problem"),
    [
        ({"AF_TLIM_P": 5.0}, "AF_TLIM_P is 5, ground station assumes 4"),
        ({"PWM_NEUTRAL_1": 1500.0}, "PWM_NEUTRAL_1 is 1500, ground station assumes 1540"),
        ({"FS_OFFB_TO_MS": 60.0}, "FS_OFFB_TO_MS 60 ms is shorter than 1.5 control periods"),
    ],
)
def test_a_differing_parameter_is_named(change: dict[str, float], problem: str) -> None:
    ok, detail = compare_params({**_vehicle_params(), **change}, AIRFRAME, SHORT, 0.05)
    assert not ok and problem in detail


def test_a_missing_parameter_is_named() -> None:
    values = _vehicle_params()
    del values["PWM_US_NM_2"]
    ok, detail = compare_params(values, AIRFRAME, SHORT, 0.05)
    assert not ok and detail == "PWM_US_NM_2 missing"


def test_disturbance_parameters_of_the_figure9_fan() -> None:
    p = disturbance_params(FIGURE9.disturbance)
    assert p["DIST_MODE"] == 4.0  # fan
    assert (p["DIST_ROLL"], p["DIST_PITCH"], p["DIST_YAW"]) == (3.0, 0.0, 0.0)
    assert p["DIST_GUST"] == 1.0 and p["DIST_GUST_HZ"] == 1.0


def test_step_results_of_a_known_first_order_response() -> None:
    session = Session(SHORT)
    t = np.arange(0.0, 3.5, 0.01)
    seq = session.sequence
    ref = seq.sample(t)[:, 0]
    # roll follows the reference through a first-order lag of 0.2 s (exact discretization)
    roll = np.zeros_like(t)
    a = math.exp(-0.01 / 0.2)
    for k in range(1, t.size):
        roll[k] = a * roll[k - 1] + (1 - a) * ref[k - 1]
    samples = np.column_stack([t, roll, np.zeros_like(t), np.zeros_like(t)])
    steps = step_results(session, samples)
    assert [s.label for s in steps] == ["roll[0] step", "roll[1] step"]
    first = steps[0]
    assert first.size_rad == pytest.approx(math.radians(8.0))
    # first order: 10-90 % rise = tau ln 9, no overshoot, fully settled at the end
    rise = first.values["rise_time_s"]
    assert rise is not None and rise == pytest.approx(0.2 * math.log(9), abs=0.02)
    assert first.values["overshoot_pct"] == pytest.approx(0.0, abs=1e-6)
    assert abs(first.final_error_rad) < math.radians(0.05)
    table = format_steps(steps)
    assert "roll[0] step" in table and "end_err_deg" in table


def test_yaw_steps_are_judged_from_the_heading_at_arming() -> None:
    # A yaw step card flown at a heading of 175°: the measured yaw passes ±180° on the way.
    from coaxgcs.config import from_mapping
    from coaxgcs.session.card import StepCard

    card = from_mapping(StepCard, {"name": "yaw", "settle_s": 0.5, "yaw": [
        {"kind": "step", "angle_deg": 15.0, "duration_s": 2.0}]})  # fmt: skip
    session = Session(card)
    session.heading_rad = math.radians(175.0)
    t = np.arange(0.0, 2.5, 0.01)
    rel = session.sequence.sample(t)[:, 2]
    yaw = np.zeros_like(t)
    a = math.exp(-0.01 / 0.2)
    for k in range(1, t.size):
        yaw[k] = a * yaw[k - 1] + (1 - a) * rel[k - 1]
    measured = np.remainder(yaw + session.heading_rad + np.pi, 2 * np.pi) - np.pi  # as sent
    assert measured.min() < 0 < measured.max()  # it wrapped
    samples = np.column_stack([t, np.zeros_like(t), np.zeros_like(t), measured])
    (step,) = step_results(session, samples)
    assert step.size_rad == pytest.approx(math.radians(15.0))
    rise = step.values["rise_time_s"]
    assert rise is not None and rise == pytest.approx(0.2 * math.log(9), abs=0.02)
    assert abs(step.final_error_rad) < math.radians(0.05)


def test_step_mark_record_carries_axis_and_target() -> None:
    mark = Mark(1.0, "step_start", "start roll[1] step", {"axis": "roll", "to_rad": 0.1})
    rec = mark_record(mark, 42.5)
    assert rec == {"kind": "step_start", "text": "start roll[1] step", "severity": 6,
                   "vehicle_time_s": 42.5, "axis": "roll", "target_rad": 0.1}  # fmt: skip
