"""Step cards: every shipped card loads, each bad file is refused naming file and key, and the
reference timeline is what the segments say."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from coaxgcs.config import CONFIG_DIR, from_mapping
from coaxgcs.errors import ConfigError
from coaxgcs.session.card import StepCard, load_card
from coaxgcs.session.timeline import StepSequence

DATA = Path(__file__).parent / "data"
CARDS = sorted((CONFIG_DIR / "cards").glob("*.toml"))


@pytest.mark.parametrize("path", CARDS, ids=[p.stem for p in CARDS])
def test_every_shipped_card_loads(path: Path) -> None:
    card = load_card(path)
    seq = StepSequence(card)
    assert card.name == path.stem
    assert seq.end_s > seq.settle_end_s
    assert seq.maneuvers


def test_figure9_card_reproduces_the_paper_timeline() -> None:
    card = load_card(CONFIG_DIR / "cards" / "figure9.toml")
    seq = StepSequence(card)
    assert card.mode == "offboard"
    assert card.disturbance.kind == "fan"
    assert card.disturbance.constant_rad_s2[0] > 0 and card.disturbance.gust_std_rad_s2 > 0
    assert seq.settle_end_s == pytest.approx(2.0)  # hover at about 2 s
    assert seq.end_s == pytest.approx(12.0)  # landing at about 12 s
    assert all(m.axis == "roll" and m.kind == "step" for m in seq.maneuvers)
    assert len(seq.maneuvers) >= 4
    # The level changes at every step, and each step holds long enough to settle (~1 s).
    assert all(m.to_rad != m.from_rad for m in seq.maneuvers)
    assert all(m.end_s - m.start_s >= 1.5 for m in seq.maneuvers)


BAD = {
    "unknown-key.toml": ("limits.max_roll_deg", "unknown key"),
    "both-units.toml": ("roll[0].angle_deg", "either angle_deg or angle_rad"),
    "step-without-angle.toml": ("roll[0].angle_deg", "needs angle_deg or angle_rad"),
    "bad-kind.toml": ("roll[0].kind", "sawtooth"),
    "negative-duration.toml": ("roll[1].duration_s", "positive duration"),
    "bad-mode.toml": ("mode", "'offboard'"),
    "reference-beyond-limit.toml": ("roll", "max_abs_roll_deg"),
    "tracking-limit-below-step.toml": ("limits.max_tracking_error_deg", "largest reference jump"),
    "chirp-above-nyquist.toml": ("roll[0].end_frequency_hz", "half the reference rate"),
    "no-segments.toml": ("roll", "at least one segment"),
    "angle-as-string.toml": ("roll[0].angle_deg", "'ten'"),
    "missing-name.toml": ("name", "non-empty name"),
    "bad-disturbance-kind.toml": ("disturbance.kind", "sideways"),
    "gust-without-fan.toml": ("disturbance.gust_std_rad_s2", "only a fan"),
    "not-toml.toml": (None, "not valid TOML"),
    "zero-silence.toml": ("limits.max_link_silence_s", "expected > 0"),
}


def test_every_bad_file_has_a_case() -> None:
    assert sorted(p.name for p in DATA.glob("*.toml")) == sorted(BAD)


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_card_is_refused_with_file_and_key(name: str) -> None:
    key, problem = BAD[name]
    with pytest.raises(ConfigError) as info:
        load_card(DATA / name)
    err = info.value
    assert err.path == DATA / name
    assert err.key == key
    assert problem in err.problem
    assert str(DATA / name) in str(err)


def _card(**kw: object) -> StepCard:
    return from_mapping(StepCard, {"name": "t", "settle_s": 1.0, **kw})


def test_reference_timeline_of_every_segment_kind() -> None:
    card = _card(
        roll=[
            {"kind": "step", "angle_deg": 10.0, "duration_s": 1.0},
            {"kind": "ramp", "angle_rad": 0.0, "duration_s": 2.0},
            {"kind": "doublet", "amplitude_deg": 4.0, "duration_s": 1.0},
            {"kind": "3-2-1-1", "amplitude_deg": 2.0, "duration_s": 7.0},
            {
                "kind": "chirp",
                "amplitude_deg": 3.0,
                "start_frequency_hz": 0.5,
                "end_frequency_hz": 1.5,
                "duration_s": 2.0,
            },
        ],
        pitch=[
            {"kind": "hold", "duration_s": 0.5},
            {"kind": "step", "angle_deg": -3.0, "duration_s": 1.0},
        ],
    )
    seq = StepSequence(card)
    r = lambda t: np.degrees(seq.reference_rad(t))  # noqa: E731
    assert r(0.99)[0] == 0.0  # level while settling
    assert r(1.0)[0] == pytest.approx(10.0)  # the step starts at settle_s
    assert r(2.0 + 0.5)[0] == pytest.approx(7.5)  # a quarter down the ramp from 10 to 0
    assert r(4.0 + 0.25)[0] == pytest.approx(4.0)  # doublet: +a then -a
    assert r(4.0 + 0.75)[0] == pytest.approx(-4.0)
    # 3-2-1-1 with a 1 s unit: + for 3 s, - for 2, + for 1, - for 1
    assert [r(5.0 + t)[0] for t in (1.5, 4.0, 5.5, 6.5)] == pytest.approx([2, -2, 2, -2])
    # chirp: phase 2π(f0 τ + (f1-f0) τ²/(2T)); at τ = 0.5 s: 2π·0.3125
    assert r(12.5)[0] == pytest.approx(3.0 * math.sin(2 * math.pi * 0.3125))
    assert r(20.0)[0] == 0.0  # after the last segment: the last level
    assert (
        r(1.4)[1] == 0.0 and r(1.5)[1] == pytest.approx(-3.0) and r(9.0)[1] == pytest.approx(-3.0)
    )
    assert seq.end_s == pytest.approx(14.0)
    assert seq.largest_jump_rad() == pytest.approx(math.radians(10.0))
    assert [m.label for m in seq.maneuvers] == [
        "roll[0] step",
        "pitch[1] step",
        "roll[1] ramp",
        "roll[2] doublet",
        "roll[3] 3-2-1-1",
        "roll[4] chirp",
    ]
    assert seq.moving_axes() == (0, 1)


def test_step_marks_are_ordered_end_before_next_start() -> None:
    card = _card(
        roll=[
            {"kind": "step", "angle_deg": 5.0, "duration_s": 1.0},
            {"kind": "step", "angle_deg": 0.0, "duration_s": 1.0},
        ]
    )
    seq = StepSequence(card)
    marks = seq.marks_between(-math.inf, math.inf)
    assert [(t, what, m.index) for t, what, m in marks] == [
        (1.0, "start", 0),
        (2.0, "end", 0),
        (2.0, "start", 1),
        (3.0, "end", 1),
    ]
    assert seq.marks_between(1.0, 2.0) == marks[1:3]  # (t0, t1]


@pytest.mark.e2e  # starts a process
def test_card_show_prints_timeline_and_draws(tmp_path: Path) -> None:
    png = tmp_path / "card.png"
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "coaxgcs.cli",
            "card",
            "show",
            str(CONFIG_DIR / "cards" / "figure9.toml"),
            "--plot",
            str(png),
        ],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "roll[1] step" in out and "3.00" in out and "12.00" in out
    assert png.stat().st_size > 10_000
    bad = subprocess.run(
        [sys.executable, "-m", "coaxgcs.cli", "card", "show", str(DATA / "bad-mode.toml")],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 1
    assert "bad-mode.toml: mode" in bad.stderr


def test_card_show_says_which_limits_are_the_defaults(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A card without [limits] flies the defaults: card show says so instead of keeping quiet."""
    from coaxgcs.cli import main

    bare = tmp_path / "bare.toml"
    bare.write_text('name = "bare"\n[[roll]]\nkind = "step"\nangle_deg = 5.0\nduration_s = 1.0\n')
    assert main(["card", "show", str(bare)]) == 0
    out = capsys.readouterr().out
    assert (
        "limits: |roll| < 30 deg, |pitch| < 30 deg, |rate| < 300 deg/s, tracking error < 25 deg, "
        "link silence < 0.5 s (all defaults: the card sets no [limits])"
    ) in out
    partly = tmp_path / "partly.toml"
    partly.write_text(bare.read_text() + "[limits]\nmax_abs_roll_deg = 20.0\n")
    assert main(["card", "show", str(partly)]) == 0
    out = capsys.readouterr().out
    assert "|roll| < 20 deg" in out
    assert (
        "(defaults: max_abs_pitch_deg, max_abs_rate_deg_s, max_tracking_error_deg, "
        "max_link_silence_s)"
    ) in out
