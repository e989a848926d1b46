"""Step metrics against python-control's step_info, and the reasons where a metric is refused."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from control import step_info

from controller.metrics import settling_time
from replay.flightlog import build, nan3
from replay.metrics import METRIC_NAMES, StepMetrics, analyze, response_metrics, summarize
from replay.steps import find_steps
from tests.replay.helpers import second_order, synthetic_log

DT = 0.01


def _ours(t: np.ndarray, y: np.ndarray) -> dict[str, float | None]:
    values, reasons = response_metrics(t, y, reference=1.0, y0=0.0, period_s=DT)
    assert set(reasons) == {k for k, v in values.items() if v is None}
    return values


def _theirs(t: np.ndarray, y: np.ndarray) -> tuple[dict[str, float], dict[str, float]]:
    two = step_info(y, t, yfinal=1.0, SettlingTimeThreshold=0.02)
    five = step_info(y, t, yfinal=1.0, SettlingTimeThreshold=0.05)
    return two, five


@pytest.mark.parametrize(("wn", "zeta"), [(8.0, 0.5), (5.0, 0.3), (12.0, 0.7), (4.0, 1.0)])
def test_clean_second_order_matches_step_info(wn: float, zeta: float) -> None:
    t = np.arange(0, 6.0, DT)
    y = second_order(t, wn, zeta)
    ours = _ours(t, y)
    two, five = _theirs(t, y)
    # Rise: step_info takes the first sample past a threshold, we interpolate: within one sample.
    assert ours["rise_time_s"] == pytest.approx(two["RiseTime"], abs=DT)
    # Settling: one definition with controller.metrics and step_info, to the sample.
    assert ours["settling_2pct_s"] == pytest.approx(two["SettlingTime"], abs=1e-12)
    assert ours["settling_5pct_s"] == pytest.approx(five["SettlingTime"], abs=1e-12)
    assert ours["settling_2pct_s"] == settling_time(t, y, 1.0, 0.0, 0.02)
    assert ours["overshoot_pct"] == pytest.approx(two["Overshoot"], abs=1e-9)
    # Delay (to 50 %) is not in step_info: the same response on a 100x finer grid.
    fine = np.arange(0, 1.0, DT / 100)
    t50 = fine[np.argmax(second_order(fine, wn, zeta) >= 0.5)]
    assert ours["delay_s"] == pytest.approx(t50, abs=DT / 10)
    assert ours["steady_state_error_rad"] == pytest.approx(0.0, abs=1e-4)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_noisy_second_order_matches_step_info(seed: int) -> None:
    t = np.arange(0, 6.0, DT)
    rng = np.random.default_rng(seed)
    y = second_order(t, 8.0, 0.5) + 0.002 * rng.standard_normal(t.size)
    ours = _ours(t, y)
    two, five = _theirs(t, y)
    assert ours["rise_time_s"] == pytest.approx(two["RiseTime"], abs=DT)
    assert ours["settling_2pct_s"] == pytest.approx(two["SettlingTime"], abs=1e-12)
    assert ours["settling_5pct_s"] == pytest.approx(five["SettlingTime"], abs=1e-12)
    assert ours["overshoot_pct"] == pytest.approx(two["Overshoot"], abs=1e-9)
    # The steady-state error averages the noise out over the last 20 % of the step.
    assert ours["steady_state_error_rad"] == pytest.approx(0.0, abs=5 * 0.002 / np.sqrt(120))


def test_steps_in_a_log_match_step_info_whatever_their_size_and_sign() -> None:
    log = synthetic_log((0.1, -0.1, 0.25))
    ms = analyze(log, "roll")
    assert [round(m.step.size_rad, 9) for m in ms] == [0.1, -0.2, 0.35]
    t = np.arange(0, 3.0 - 0.05, DT)
    two, _ = _theirs(t, second_order(t))
    for m in ms:
        assert m.values["rise_time_s"] == pytest.approx(two["RiseTime"], abs=DT)
        assert m.values["overshoot_pct"] == pytest.approx(two["Overshoot"], abs=0.01)
        size = abs(m.step.size_rad)
        # IAE and RMS scale with the step: the unit response's, computed independently (the
        # previous step's tail, e^(-zeta wn 3 s) ~ 6e-6, is the only other contribution).
        e = 1 - second_order(log.t_s[m.step.i_start : m.step.i_end] - m.step.start_s)
        iae = size * np.trapezoid(np.abs(e), dx=DT)
        assert m.values["iae_rad_s"] == pytest.approx(iae, rel=1e-4)
        assert m.values["rms_error_rad"] == pytest.approx(size * np.sqrt(np.mean(e**2)), rel=1e-4)


def test_steady_state_error_and_unsettled_reason() -> None:
    log = synthetic_log((0.2,), hold_s=4.0, gain=0.9)
    (m,) = analyze(log, "roll")
    assert m.values["steady_state_error_rad"] == pytest.approx(0.02, abs=1e-4)
    assert m.values["settling_2pct_s"] is None
    assert "not settled within 2 %" in m.reasons["settling_2pct_s"]
    assert m.values["settling_5pct_s"] is None  # 10 % short of the reference


def _invariant(m: StepMetrics) -> None:
    for name in METRIC_NAMES:
        assert (m.values[name] is None) == (name in m.reasons), name


def test_cannot_compute_reasons() -> None:
    # Too few samples: a step that lasts 5 samples.
    t = np.arange(0, 0.05, DT)
    values, reasons = response_metrics(t, np.zeros(t.size), 1.0, 0.0)
    assert all(v is None for v in values.values())
    assert reasons["rise_time_s"] == "too few samples (5 < 10)"

    # Step too short: 0.15 s of a response that needs 0.2 s to rise.
    t = np.arange(0, 0.15, DT)
    values, reasons = response_metrics(t, second_order(t), 1.0, 0.0)
    assert reasons["rise_time_s"] == "never reached 90 % of the step before it ended"
    assert reasons["overshoot_pct"].startswith("step too short")
    assert values["iae_rad_s"] is not None

    # Log rate too low: 5 Hz samples of a loop that rises in about 0.07 s.
    t = np.arange(0, 3.0, 0.2)
    values, reasons = response_metrics(t, second_order(t, 25.0, 0.7), 1.0, 0.0)
    assert reasons["rise_time_s"].startswith("log rate too low")
    assert reasons["delay_s"].startswith("log rate too low")

    # A link gap inside the second step; no PWM at all in this log.
    log = synthetic_log((0.1, -0.1), drop=slice(450, 480))
    log = build(
        path="x",
        source="synthetic",
        vehicle_time_s=log.t_s,
        angle_rad=log.angle_rad,
        reference_rad=log.reference_rad,
        markers=log.markers,
    )
    first, second = analyze(log, "roll")
    _invariant(first)
    _invariant(second)
    assert first.values["rise_time_s"] is not None
    assert first.reasons["pwm_peak_us"] == "no roll PWM in the log"
    assert second.values["overshoot_pct"] is None
    assert second.reasons["overshoot_pct"] == "link gap of 0.31 s at t = 4.490 s"


def test_pwm_metrics_and_summary() -> None:
    ms = analyze(synthetic_log((0.1, -0.1, 0.1, -0.1)), "roll")
    for m in ms:
        _invariant(m)
    # PWM = 1540 + 4000 * error, clipped at 1000..2000: a 0.2 rad step saturates.
    assert ms[0].values["pwm_peak_us"] == pytest.approx(1940.0)
    assert ms[0].values["pwm_saturated_share"] == 0.0
    assert ms[1].values["pwm_peak_us"] == 1000.0
    sat = ms[1].values["pwm_saturated_share"]
    assert sat is not None and 0.02 < sat < 0.1
    summary = summarize(ms)
    rise = summary["rise_time_s"]
    # Repeated identical steps: the spread is only the previous step's tail (far below a sample).
    assert rise.count == 4 and rise.std is not None and rise.std < 1e-6
    assert summary["steady_state_error_rad"].count == 4


def test_a_log_without_references_takes_its_steps_from_the_markers() -> None:
    log = synthetic_log((0.1, -0.1, 0.2))
    no_ref = dataclasses.replace(log, reference_rad=nan3(len(log)), target_rad=nan3(len(log)))
    steps = find_steps(no_ref, "roll")
    assert [s.source for s in steps] == ["marker"] * 3
    assert [s.start_s for s in steps] == pytest.approx([1.0, 4.0, 7.0], abs=1e-9)
    assert [s.final_rad for s in steps] == [0.1, -0.1, 0.2]
    # Each ends at its end marker (0.05 s before the next step), within one 10 ms sample.
    assert [s.end_s for s in steps] == pytest.approx([3.95, 6.95, 9.95], abs=0.011)
    # With references the markers only confirm the steps found in them.
    assert [(s.source, s.marked) for s in find_steps(log, "roll")] == [("reference", True)] * 3
