"""System identification on synthetic logs of known response (pure, fast), and its refusals.

The synthetic vehicle reproduces the SITL's signal chain on a 1 ms grid: a torque command held
between control instants (100 Hz, an arbitrary phase), a first-order servo lag, a rigid body
``J dp/dt = torque``, the rate measured with a pure delay at 100 Hz, and the servo PWM reported
at its own instants (250 Hz, another phase). Recovery is then exact up to the estimator's own
resolution, and the bounds below are the issue's targets tightened where the data is clean.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from replay.flightlog import FlightLog, FloatArray, StepMarker, Stream, build
from replay.sysid import SysidError, identify

NEUTRAL_US = 1540.0
US_PER_NM = (100.0, 100.0, 200.0)
AXES = ("roll", "pitch", "yaw")


def chirp(t: FloatArray, f0: float, f1: float, duration_s: float) -> FloatArray:
    """A linear sweep from f0 to f1 over ``duration_s`` (zero outside)."""
    k = (f1 - f0) / duration_s
    x = np.sin(2 * np.pi * (f0 * t + 0.5 * k * t**2))
    return np.where((t >= 0) & (t <= duration_s), x, 0.0)


def synthetic_log(
    inertia: tuple[float, float, float] = (0.08, 0.07, 0.04),
    lag_s: float = 0.02,
    delay_ms: int = 10,
    *,
    amplitude_Nm: float = 0.3,
    chirp_s: float = 12.0,
    band_hz: tuple[float, float] = (0.3, 12.0),
    lead_s: float = 2.0,
    rate_noise: float = 0.0005,
    command_noise_Nm: float = 0.005,
    ctrl_phase_ms: int = 3,
    servo_hz: float = 250.0,
    servo_phase_ms: int = 1,
    excite: bool = True,
    seed: int = 0,
    path: str = "synthetic.mcap",
) -> FlightLog:
    """A log with one chirp segment per axis (index 0) and the SITL's timing, see above."""
    rng = np.random.default_rng(seed)
    dt = 0.001
    total_s = lead_s + chirp_s + 1.0
    fine = np.arange(round(total_s / dt)) * dt
    ctrl = ((np.arange(fine.size) - ctrl_phase_ms) // 10).clip(0) * 10 + ctrl_phase_ms
    ctrl = ctrl.clip(0, fine.size - 1)
    a = np.exp(-dt / lag_s)
    rates = np.zeros((fine.size, 3))
    cmd = np.zeros((fine.size, 3))
    for i in range(3):
        shape = chirp(fine - lead_s, band_hz[0], band_hz[1], chirp_s) if excite else 0 * fine
        # a little broadband command too, as a closed loop's noise would give
        u = amplitude_Nm * shape + command_noise_Nm * rng.standard_normal(fine.size)
        u = np.round(u[ctrl] * US_PER_NM[i]) / US_PER_NM[i]  # held, integer µs
        cmd[:, i] = u
        applied = np.zeros_like(u)
        for k in range(1, u.size):
            applied[k] = a * applied[k - 1] + (1 - a) * u[k - 1]
        rates[:, i] = np.cumsum(applied) * dt / inertia[i]
    att_idx = np.arange(0, fine.size, 10)
    delayed = np.clip(att_idx - delay_ms, 0, None)
    t_att = fine[att_idx]
    rate = rates[delayed] + rate_noise * rng.standard_normal((att_idx.size, 3))
    angle = np.cumsum(rate, axis=0) * 0.01
    step = round(1000 / servo_hz)
    servo_idx = np.arange(servo_phase_ms, fine.size, step)
    pwm = NEUTRAL_US + cmd[servo_idx] * np.array(US_PER_NM)
    servo = Stream(
        "/vehicle/servo_output",
        np.asarray(fine[servo_idx], dtype=np.float64),
        {f"servo{c + 1}_us": pwm[:, c] for c in range(3)},
    )
    markers = []
    for ax in AXES:
        markers.append(StepMarker(lead_s, "start", ax, 0.0, f"start {ax}[0] chirp"))
        markers.append(StepMarker(lead_s + chirp_s, "end", ax, 0.0, f"end {ax}[0] chirp"))
    spec = {"kind": "chirp", "start_frequency_hz": band_hz[0], "end_frequency_hz": band_hz[1]}
    card = {ax: [spec] for ax in AXES}
    params = {f"PWM_NEUTRAL_{i}": str(NEUTRAL_US) for i in (1, 2, 3)}
    params.update({f"PWM_US_NM_{i + 1}": str(US_PER_NM[i]) for i in range(3)})
    hold_pwm = NEUTRAL_US + cmd[att_idx] * np.array(US_PER_NM)
    return build(
        path=Path(path),
        source="synthetic",
        vehicle_time_s=np.asarray(t_att, dtype=np.float64),
        angle_rad=angle,
        rate_rad_s=rate,
        pwm_us=hold_pwm,
        markers=tuple(markers),
        streams={"/vehicle/servo_output": servo},
        metadata={"coaxgcs.card": {"card_json": json.dumps(card)}, "coaxgcs.params": params},
    )


def rate_loop_log(gain: float, lag_s: float, delay_ms: int, *, seed: int = 0) -> FlightLog:
    """A rate-controlled autopilot: target rate (chirp) in, ``K e^(-s tau)/(T s + 1)`` out."""
    rng = np.random.default_rng(seed)
    dt, lead, dur = 0.001, 1.0, 12.0
    fine = np.arange(round((lead + dur + 1.0) / dt)) * dt
    cmd = 0.5 * chirp(fine - lead, 0.3, 10.0, dur) + 0.02 * rng.standard_normal(fine.size)
    cmd = cmd[(np.arange(fine.size) // 4) * 4]  # the target as a 250 Hz staircase
    a = np.exp(-dt / lag_s)
    out = np.zeros_like(cmd)
    for k in range(1, cmd.size):
        out[k] = a * out[k - 1] + (1 - a) * gain * cmd[k - 1]
    idx = np.arange(0, fine.size, 4)
    rate = np.zeros((idx.size, 3))
    target = np.full((idx.size, 3), np.nan)
    rate[:, 0] = out[np.clip(idx - delay_ms, 0, None)] + 0.0005 * rng.standard_normal(idx.size)
    target[:, 0] = cmd[idx]
    markers = (
        StepMarker(lead, "start", "roll", 0.0, "start roll[0] chirp"),
        StepMarker(lead + dur, "end", "roll", 0.0, "end roll[0] chirp"),
    )
    card = {"roll": [{"kind": "chirp", "start_frequency_hz": 0.3, "end_frequency_hz": 10.0}]}
    return build(
        path=Path("rate.tlog"),
        source="synthetic",
        vehicle_time_s=np.asarray(fine[idx], dtype=np.float64),
        angle_rad=np.cumsum(rate, axis=0) * 0.004,
        rate_rad_s=rate,
        target_rate_rad_s=target,
        markers=markers,
        metadata={"coaxgcs.card": {"card_json": json.dumps(card)}},
    )


# --------------------------------------------------------------------------------------------
# Recovery of a known response


@pytest.mark.parametrize(
    ("scale", "lag_s", "delay_ms"),
    [(0.7, 0.02, 0), (1.0, 0.02, 10), (1.4, 0.03, 30), (0.7, 0.015, 30), (1.4, 0.02, 5)],
)
def test_known_plant_is_recovered(scale: float, lag_s: float, delay_ms: int) -> None:
    inertia = (0.0768 * scale, 0.0775 * scale, 0.0361 * scale)
    log = synthetic_log(inertia, lag_s, delay_ms, seed=delay_ms)
    for i, axis in enumerate(AXES):
        res = identify(log, axis)
        j, lag, delay = res.fit.params
        assert res.input_kind == "torque"
        assert abs(j / inertia[i] - 1) < 0.05, (axis, j, inertia[i])
        assert abs(lag / lag_s - 1) < 0.10, (axis, lag)
        assert abs(delay - delay_ms / 1000) < 0.002, (axis, delay)
        assert res.vaf_pct > 95
        assert res.fit.cost < 50
        lo, hi = res.fit.band_hz
        assert lo < 2.0 and 10.0 < hi <= 1.25 * 12.0 + 1e-9  # the chirp's band, no further
        # the uncertainty is an honest size: the truth within 4 sigma, sigma not absurdly small
        assert res.fit.std[0] > 0 and abs(j - inertia[i]) < 4 * res.fit.std[0] + 0.01 * j


def test_rate_loop_model_is_recovered() -> None:
    log = rate_loop_log(gain=0.9, lag_s=0.05, delay_ms=20)
    res = identify(log, "roll")
    assert res.input_kind == "rate"  # no PWM in the log: the commanded rate is the input
    k, lag, delay = res.fit.params
    # the target is sampled with the rate (250 Hz) here, so each change is placed up to half
    # a period (2 ms) early: the delay may read up to 2 ms (+1 ms of the simulation's step) long
    assert abs(k - 0.9) < 0.06
    assert abs(lag - 0.05) < 0.005
    assert -0.001 < delay - 0.020 < 0.0035
    assert res.vaf_pct > 95


def test_servo_timing_at_control_rate_shows_in_the_delay_only() -> None:
    # Servo reports at the control rate (100 Hz) cannot place a PWM change within the 10 ms:
    # inertia and lag stay right, the delay carries that half-period of doubt.
    log = synthetic_log(delay_ms=10, servo_hz=100.0, servo_phase_ms=7)
    res = identify(log, "roll")
    j, _lag, delay = res.fit.params
    assert abs(j / 0.08 - 1) < 0.04
    assert abs(delay - 0.010) <= 0.0055


def test_window_and_segment_selection() -> None:
    log = synthetic_log(delay_ms=10)
    whole = identify(log, "pitch")
    by_index = identify(log, "pitch", segment=0)
    assert by_index.fit.params == whole.fit.params
    win = identify(log, "pitch", window=(2.0, 14.0))
    assert win.segments[0].kind == "window"
    assert abs(win.fit.params[0] / 0.07 - 1) < 0.05
    assert abs(win.fit.params[2] - 0.010) < 0.003


def test_time_check_detects_a_wrong_model() -> None:
    from replay.sysid.identify import time_check
    from replay.sysid.signals import input_samples, pwm_map_of, segment_signals

    log = synthetic_log(delay_ms=10)
    res = identify(log, "roll")
    seg = res.segments[0]
    sig = segment_signals(
        log, seg, input_samples(log, "roll", "torque", pwm_map_of(log, None)), "torque"
    )
    import dataclasses

    wrong = dataclasses.replace(res.fit, params=(res.fit.params[0] * 1.5, *res.fit.params[1:]))
    assert time_check(res.fit, sig).vaf_pct > 95
    assert time_check(wrong, sig).vaf_pct < res.checks[0].vaf_pct - 5


# --------------------------------------------------------------------------------------------
# Refusals


def test_log_without_identification_segment_is_refused() -> None:
    log = synthetic_log()
    bare = build(
        path=Path("steps.mcap"), source="synthetic", vehicle_time_s=log.t_s,
        angle_rad=log.angle_rad, rate_rad_s=log.rate_rad_s, pwm_us=log.pwm_us,
    )  # fmt: skip
    with pytest.raises(SysidError, match=r"steps.mcap: no identification segment .* on roll"):
        identify(bare, "roll")
    with pytest.raises(SysidError, match=r"no identification segment roll\[3\]"):
        identify(log, "roll", segment=3)


def test_segment_too_short_for_its_lowest_frequency_is_refused() -> None:
    log = synthetic_log(chirp_s=5.0, band_hz=(0.3, 12.0))
    with pytest.raises(SysidError, match=r"roll\[0\] chirp: 5.00 s is too short .* 0.3 Hz"):
        identify(log, "roll")


def test_input_without_excitation_is_refused() -> None:
    log = synthetic_log(excite=False, command_noise_Nm=0.0)
    with pytest.raises(SysidError, match="no excitation in the input"):
        identify(log, "yaw")


def test_coherence_too_low_everywhere_is_refused() -> None:
    # a huge inertia: the rate is all sensor noise, unrelated to the torque
    log = synthetic_log(inertia=(500.0, 500.0, 500.0), rate_noise=0.01)
    with pytest.raises(SysidError, match="coherence too low everywhere"):
        identify(log, "roll")


@pytest.mark.parametrize(
    ("window", "message"),
    [((5.0, 5.0), "expected T0 < T1"), ((1.0, 99.0), "outside the log")],
)
def test_bad_window_is_refused(window: tuple[float, float], message: str) -> None:
    with pytest.raises(SysidError, match=message):
        identify(synthetic_log(), "roll", window=window)


def test_torque_input_needs_pwm_and_a_map() -> None:
    log = rate_loop_log(1.0, 0.05, 10)
    with pytest.raises(SysidError, match="no PWM map"):
        identify(log, "roll", input_kind="torque")


def test_segment_with_a_link_gap_is_left_out_and_a_single_one_refused() -> None:
    import dataclasses

    from replay.flightlog import Gap

    log = synthetic_log(delay_ms=10)
    gapped = dataclasses.replace(log, gaps=(Gap(5.0, 5.6, 60),))
    with pytest.raises(SysidError, match=r"roll\[0\] chirp: a link gap lies inside"):
        identify(gapped, "roll")
    # two segments, one with the gap: the other identifies and the note says what was left out
    two = dataclasses.replace(
        gapped,
        markers=(
            StepMarker(2.0, "start", "roll", 0.0, "start roll[0] chirp"),
            StepMarker(8.8, "end", "roll", 0.0, "end roll[0] chirp"),
            StepMarker(8.8, "start", "roll", 0.0, "start roll[1] chirp"),
            StepMarker(14.0, "end", "roll", 0.0, "end roll[1] chirp"),
        ),
    )
    res = identify(two, "roll")
    assert res.response.segments_used == ("roll[1] chirp",)
    assert any("roll[0] chirp: a link gap" in n for n in res.notes)
