"""Step detection on flights as autopilots log them (issue 13 item 4).

A step is a reference change of at least 2° completed within 0.3 s and followed by a 1 s
dwell; a shaped (ramped) target is one step; a pilot's continuous stick is no step, and a log
without steps says why in one line. DataFlash logs are written by the tests as ArduPilot
writes them (ATT.DesRoll is the shaped attitude target); the PX4 log is a real one.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from coaxgcs.cli import main
from replay import load
from replay.steps import StepDetection, find_steps, no_steps_reason
from tests.replay.foreign_fixtures import write_dataflash

DATA = Path(__file__).resolve().parents[1] / "data"
RATE_HZ = 400.0  # ArduPilot's ATT at the fast loop rate
CARD_DEG = (10.0, -10.0, 15.0, 0.0, -15.0)  # five commanded steps, 3 s apart


def _flight(target_deg: np.ndarray, t: np.ndarray) -> dict[str, np.ndarray]:
    """A vehicle that tracks ``target`` with a second-order lag; PWM from the error."""
    target = np.radians(target_deg)
    _, roll, _ = signal.lsim(([400.0], [1.0, 28.0, 400.0]), target, t)
    roll = np.asarray(roll)
    rate = np.gradient(roll, t)
    pwm = np.rint(np.clip(1540 + 2000 * (target - roll), 1000, 2000))
    return {"t": t + 20.0, "ref": target, "roll": roll, "rate": rate, "pwm": pwm}


def _card_target(t: np.ndarray) -> np.ndarray:
    """The card's commanded roll in degrees: a step every 3 s after 2 s level."""
    cmd = np.zeros_like(t)
    for k, deg in enumerate(CARD_DEG):
        cmd[t >= 2.0 + 3.0 * k] = deg
    return cmd


def _shaped(cmd_deg: np.ndarray, t: np.ndarray, tau_s: float = 0.08) -> np.ndarray:
    """ArduPilot's input shaping: the attitude target ramps towards the commanded angle
    (a rate-limited first-order approach, here 0.08 s and at most 200°/s)."""
    out = np.zeros_like(cmd_deg)
    dt = float(t[1] - t[0])
    for k in range(1, t.size):
        step = (cmd_deg[k] - out[k - 1]) * dt / tau_s
        out[k] = out[k - 1] + float(np.clip(step, -200.0 * dt, 200.0 * dt))
    return out


@pytest.fixture(scope="module")
def shaped_bin(tmp_path_factory: pytest.TempPathFactory) -> Path:
    t = np.arange(0.0, 18.0, 1.0 / RATE_HZ)
    path = tmp_path_factory.mktemp("steps") / "shaped.bin"
    write_dataflash(path, _flight(_shaped(_card_target(t), t), t))
    return path


@pytest.fixture(scope="module")
def pilot_bin(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A pilot-flown roll target: smoothed random stick, ±25°, never held still."""
    t = np.arange(0.0, 60.0, 1.0 / 50.0)
    rng = np.random.default_rng(7)
    b, a = signal.butter(2, 0.8, fs=50.0)
    stick = signal.filtfilt(b, a, rng.standard_normal(t.size))
    target = 25.0 * stick / np.max(np.abs(stick))
    path = tmp_path_factory.mktemp("steps") / "pilot.bin"
    write_dataflash(path, _flight(target, t))
    return path


def test_a_shaped_target_gives_the_cards_five_steps(shaped_bin: Path) -> None:
    log = load(shaped_bin)
    steps = find_steps(log, "roll")
    assert len(steps) == len(CARD_DEG)
    sizes = [math.degrees(s.size_rad) for s in steps]
    expected = np.diff([0.0, *CARD_DEG])
    np.testing.assert_allclose(sizes, expected, atol=0.3)
    # Each starts where the target starts to move (within two samples of the command).
    np.testing.assert_allclose(
        [s.start_s for s in steps], [2.0 + 3.0 * k for k in range(5)], atol=2.5 / RATE_HZ
    )


def test_a_pilot_flown_target_gives_no_steps_and_says_why(pilot_bin: Path) -> None:
    log = load(pilot_bin)
    assert len(find_steps(log, "roll")) <= 2  # "at most a handful"
    reason = no_steps_reason(log, "roll")
    assert "\n" not in reason and "pilot input?" in reason


def test_a_real_px4_log_with_small_setpoint_moves_gives_no_steps() -> None:
    log = load(DATA / "px4_sample_log_small.ulg")
    assert find_steps(log, "roll") == []
    reason = no_steps_reason(log, "roll")
    assert "\n" not in reason and "minimum step" in reason


def test_the_minimum_step_is_configurable(shaped_bin: Path) -> None:
    log = load(shaped_bin)
    # 12° is more than the first step (10°), less than the others.
    big = find_steps(log, "roll", StepDetection(min_step_rad=math.radians(12.0)))
    assert [round(math.degrees(s.size_rad)) for s in big] == [-20, 25, -15, -15]
    with pytest.raises(ValueError, match="dwell_s"):
        StepDetection(dwell_s=math.nan)


def test_the_cli_says_why_there_are_no_steps(
    pilot_bin: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["replay", str(pilot_bin), "--out", str(tmp_path), "--format", "png"]) == 0
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if "no roll steps" in ln]
    assert len(lines) == 1 and "pilot input?" in lines[0]
    with pytest.raises(SystemExit) as exit_info:
        main(["replay", str(pilot_bin), "--min-step-deg", "-1"])
    assert exit_info.value.code == 2


def test_a_target_that_is_the_measured_attitude_gives_no_steps(tmp_path: Path) -> None:
    # ArduPlane in MANUAL logs ATT.DesRoll = Roll: a sharp move of the airframe by hand is
    # the vehicle's own motion, no command (the real case: tests/replay/test_real_plane_log.py).
    t = np.arange(0.0, 17.0, 1.0 / RATE_HZ)
    f = _flight(_card_target(t), t)
    f["ref"] = f["roll"]
    write_dataflash(tmp_path / "manual.bin", f)
    log = load(tmp_path / "manual.bin")
    assert find_steps(log, "roll") == []
    assert "measured attitude itself" in no_steps_reason(log, "roll")
    f["ref"] = f["roll"] + np.radians(0.05)  # a target of its own, however close: steps
    write_dataflash(tmp_path / "tracked.bin", f)
    assert len(find_steps(load(tmp_path / "tracked.bin"), "roll")) == len(CARD_DEG)


def test_manual_stretches_are_left_out_and_the_stabilised_steps_kept(tmp_path: Path) -> None:
    # As a real ArduPlane maiden flight logged it (a Bixler 3, ArduPlane 4.3.1: MANUAL with
    # short FBWA stretches; no licence, so not kept here): in MANUAL ATT.DesRoll is Roll, and
    # each switch out of FBWA makes the target jump to wherever the airframe is (33.7° there),
    # which the whole-log rule counted as a step.
    t = np.arange(0.0, 40.0, 1.0 / 50.0)
    f = _flight(_card_target(t - 12.0), t)  # the card from 14 s, in "FBWA" 12-30 s
    rng = np.random.default_rng(3)
    b, a = signal.butter(2, 0.5, fs=50.0)
    stick = signal.filtfilt(b, a, rng.standard_normal(t.size))
    manual = (t < 12.0) | (t >= 30.0)
    f["roll"] = np.where(manual, np.radians(30.0) * stick / np.max(np.abs(stick)), f["roll"])
    f["roll"] = f["roll"] + np.radians(0.02) * rng.standard_normal(t.size)  # the sensor's
    f["ref"] = np.where(manual, f["roll"], f["ref"])
    write_dataflash(tmp_path / "bixler-like.bin", f)
    log = load(tmp_path / "bixler-like.bin")
    steps = find_steps(log, "roll")
    np.testing.assert_allclose(
        [math.degrees(s.size_rad) for s in steps], np.diff([0.0, *CARD_DEG]), atol=0.3
    )
    # each where the card commanded it, in the stabilised stretch (log time from 0)
    np.testing.assert_allclose(
        [s.start_s for s in steps], [14.0 + 3.0 * k for k in range(5)], atol=2.5 / 50.0
    )
    # Manual only: none, and the reason says the target was the attitude.
    f["ref"] = f["roll"] = np.radians(30.0) * stick / np.max(np.abs(stick))
    write_dataflash(tmp_path / "manual-only.bin", f)
    only = load(tmp_path / "manual-only.bin")
    assert find_steps(only, "roll") == []
    assert "measured attitude itself" in no_steps_reason(only, "roll")
    # A stabilised stretch held level: no steps, and the reason says what was left out.
    f["ref"] = np.where(manual, f["roll"], 0.0)
    f["roll"] = np.where(manual, f["roll"], np.radians(0.02) * rng.standard_normal(t.size))
    f["ref"] = np.where(manual, f["roll"], f["ref"])
    write_dataflash(tmp_path / "level.bin", f)
    level = load(tmp_path / "level.bin")
    assert find_steps(level, "roll") == []
    reason = no_steps_reason(level, "roll")
    assert reason.startswith("the attitude target moves by "), reason
    left_out = float(reason.rsplit("(", 1)[1].split(" s where")[0])
    assert left_out == pytest.approx(22.0, abs=1.0), reason  # 12 s + 10 s of MANUAL
