"""Metrics on signals whose answers are known: python-control's step_info and closed forms."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from controller import metrics

ZETA, WN = 0.4, 5.0


def second_order_step(t: np.ndarray) -> np.ndarray:
    """Unit step response of wn^2 / (s^2 + 2 zeta wn s + wn^2), closed form."""
    wd = WN * math.sqrt(1 - ZETA**2)
    phase = math.acos(ZETA)
    return 1 - np.exp(-ZETA * WN * t) * np.sin(wd * t + phase) / math.sqrt(1 - ZETA**2)


@pytest.mark.parametrize("band", [0.02, 0.05])
def test_settling_and_overshoot_match_step_info(band: float) -> None:
    t = np.linspace(0.0, 6.0, 6001)
    y = second_order_step(t)
    ref = control.step_info(y, T=t, yfinal=1.0, SettlingTimeThreshold=band)
    assert metrics.settling_time(t, y, 1.0, 0.0, band) == pytest.approx(ref["SettlingTime"])
    assert metrics.overshoot_pct(y, 1.0, 0.0) == pytest.approx(ref["Overshoot"])
    analytic_os = 100 * math.exp(-math.pi * ZETA / math.sqrt(1 - ZETA**2))
    assert metrics.overshoot_pct(y, 1.0, 0.0) == pytest.approx(analytic_os, rel=1e-4)


def test_step_from_an_offset_in_the_negative_direction() -> None:
    """A step from 0.3 down to -0.2: same shape, so the same settling time and overshoot."""
    t = np.linspace(0.0, 6.0, 6001)
    unit = second_order_step(t)
    y = 0.3 + (-0.5) * unit
    ref = control.step_info(unit, T=t, yfinal=1.0, SettlingTimeThreshold=0.02)
    assert metrics.settling_time(t, y, -0.2, 0.3, 0.02) == pytest.approx(ref["SettlingTime"])
    assert metrics.overshoot_pct(y, -0.2, 0.3) == pytest.approx(ref["Overshoot"])


def test_never_settles_and_zero_step() -> None:
    t = np.linspace(0.0, 10.0, 1001)
    y = 1.0 + 0.1 * np.sin(t)  # keeps leaving the 2 % band
    assert metrics.settling_time(t, y, 1.0, 0.0, 0.02) is None
    assert metrics.settling_time(t, np.zeros_like(t), 0.0, 0.0) is None
    assert metrics.overshoot_pct(np.zeros_like(t), 0.0, 0.0) == 0.0
    # an overdamped response has no overshoot and settles at the first sample inside the band
    y = 1 - np.exp(-t)
    assert metrics.overshoot_pct(y, 1.0, 0.0) == 0.0
    assert metrics.settling_time(t, y, 1.0, 0.0, 0.02) == pytest.approx(-math.log(0.02), abs=0.01)


def test_steady_state_error_is_mean_abs_error_over_the_window() -> None:
    t = np.linspace(0.0, 10.0, 10001)
    e = np.where(t < 7.0, 1.0, 0.0) + np.where(t >= 7.0, -0.05, 0.0)
    assert metrics.steady_state_error(t, e, 3.0) == pytest.approx(0.05)
    e2 = 0.1 * np.sin(2 * math.pi * t)  # whole periods in the window: mean |sin| = 2/pi
    assert metrics.steady_state_error(t, e2, 3.0) == pytest.approx(0.2 / math.pi, rel=1e-3)


def test_oscillation_fit_recovers_offset_and_amplitude() -> None:
    t = np.linspace(0.0, 20.0, 4001)
    e = 0.02 + 0.05 * np.sin(t + 0.3) + 0.01 * np.sin(7.0 * t)
    e[t < 10] += np.exp(-t[t < 10])  # a transient in the first half is ignored
    a, b, c = metrics.oscillation_fit(t, e, 1.0)
    assert a == pytest.approx(0.02, abs=2e-3)
    assert math.hypot(b, c) == pytest.approx(0.05, rel=0.03)
    assert metrics.oscillation_amplitude(t, e, 1.0) == pytest.approx(0.05, rel=0.03)
    # without a disturbance frequency: half the peak-to-peak over the second half
    assert metrics.oscillation_amplitude(t, e, 0.0) == pytest.approx(
        0.5 * (e[t >= 10].max() - e[t >= 10].min())
    )


def test_peak_abs_ignores_non_finite_samples() -> None:
    assert metrics.peak_abs(np.array([0.5, -2.0, np.nan])) == 2.0
    assert metrics.peak_abs(np.array([])) == 0.0


def test_run_metrics_per_axis() -> None:
    t = np.linspace(0.0, 6.0, 6001)
    unit = second_order_step(t)
    x = np.zeros((t.size, 6))
    x[:, 0] = 0.5 * unit
    x[:, 1] = 0.2 * unit
    x[:, 2] = 0.4 * unit
    u = np.ones((t.size - 1, 3)) * np.array([1.0, -3.0, 2.0])
    ok = np.ones(t.size - 1, dtype=bool)
    ok[:4] = False
    m = metrics.run_metrics(
        "x", t, x, np.array([0.5, 0.2, 0.4]), u, ok, np.full(t.size - 1, 2e-4), 0.0
    )
    ref = control.step_info(unit, T=t, yfinal=1.0)
    for axis in metrics.AXES:
        assert m.axes[axis].settling_2pct_s == pytest.approx(ref["SettlingTime"])
        assert m.axes[axis].overshoot_pct == pytest.approx(ref["Overshoot"])
    assert m.axes["pitch"].peak_input_Nm == 3.0
    assert m.solver_failures == 4
    assert m.step_time_us_p50 == pytest.approx(200.0)


def test_oscillation_amplitude_at_several_frequencies_finds_each_axis_own_sine() -> None:
    # A campaign axis oscillating at its own 2.7 rad/s while the strongest sine (another axis)
    # is at 3.6: a fit at 3.6 alone sees almost nothing of it.
    t = np.linspace(0.0, 20.0, 401)
    e = 0.003 + 0.02 * np.sin(2.7 * t + 1.0) + 0.002 * np.sin(3.6 * t)
    assert metrics.oscillation_amplitude(t, e, 3.6) < 0.01
    both = metrics.oscillation_amplitude(t, e, (3.6, 2.7))
    assert both == pytest.approx(0.022, rel=0.05)  # the peak of the fitted periodic part
    # close frequencies: the fitted curve stays right even if its coefficients do not
    e2 = 0.02 * np.sin(1.0 * t) + 0.01 * np.sin(1.02 * t)
    half = e2[t >= 10]
    assert metrics.oscillation_amplitude(t, e2, (1.0, 1.02)) == pytest.approx(
        np.abs(half).max(), rel=0.1
    )
    # one frequency in a sequence is the single-frequency fit
    assert metrics.oscillation_amplitude(t, e, (2.7,)) == metrics.oscillation_amplitude(t, e, 2.7)
