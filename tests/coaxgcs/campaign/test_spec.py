"""Campaign files: what they produce, and bad ones refused with the file and key named."""

from __future__ import annotations

from pathlib import Path

import pytest

from coaxgcs.campaign.spec import load_campaign
from coaxgcs.errors import ConfigError
from tests.coaxgcs.campaign.conftest import TINY, write


def test_tiny_campaign_loads(tiny: Path) -> None:
    c = load_campaign(tiny)
    assert c.name == "tiny" and c.n_runs == 4 and c.base.duration_s == 1.0
    assert c.columns == (
        "delay_s",
        "disturbance_sine_amplitude.pitch",
        "disturbance_sine_amplitude.roll",
        "disturbance_sine_amplitude.yaw",
        "inertia_scale.roll",
        "inertia_scale.yaw",
    )


def test_grid_linspace_and_repeats(tmp_path: Path) -> None:
    text = TINY.replace("runs = 4", "runs = 2") + (
        '\n[grid.x0_angle_rad]\naxes = ["roll", "pitch"]\nlinspace = [-1.0, 1.0, 3]\n'
        "\n[grid.dt_s]\nvalues = [0.05, 0.1]\n"
    )
    c = load_campaign(write(tmp_path, text))
    assert c.grid_shape == (3, 3, 2) and c.n_runs == 36
    assert c.grid[0].values == (-1.0, 0.0, 1.0)
    c11 = load_campaign(
        write(tmp_path, text.replace("[-1.0, 1.0, 3]", "[-1.0, 1.0, 11]"), "b.toml")
    )
    assert 0.2 in c11.grid[0].values  # exactly: a zero step from x0 = 0.2 to y_r = 0.2


@pytest.mark.parametrize(
    ("old", "new", "key", "words"),
    [
        ("[vary.delay_s]", "[vary.delay_ms]", "vary.delay_ms", "unknown parameter"),
        (
            "low = 0.8\nhigh = 1.2",
            "low = 1.2\nhigh = 0.8",
            "vary.inertia_scale.high",
            "empty range",
        ),
        ("values = [0.0, 0.01]", "values = []", "vary.delay_s.values", "at least one value"),
        ("low = 0.8", "low = nan", "vary.inertia_scale.low", "finite"),
        ("low = 0.8", "low = -0.5", "vary.inertia_scale.low", "negative range"),
        ("values = [0.0, 0.01]", "values = [-0.01, 0.01]", "vary.delay_s.values", "negative range"),
        ("mean = 2.0", "mean = inf", "vary.disturbance_sine_amplitude.mean", "finite"),
        ("seed = 7", "seed = 7\nrunz = 3", "runz", "unknown key"),
        ('axes = ["roll", "yaw"]', 'axes = ["roll", "heave"]', "vary.inertia_scale.axes", "axes"),
        (
            "settling_5pct_s_max = 0.9",
            "settling_5pct_s_max = -1.0",
            "criteria.settling_5pct_s_max",
            "non-negative",
        ),
        (
            "settling_5pct_s_max = 0.9",
            "settling_5pct_max = 1.0",
            "criteria.settling_5pct_max",
            "unknown key",
        ),
        (
            'controllers = ["proposed", "smc"]',
            'controllers = ["pid"]',
            "controllers",
            "unknown controller",
        ),
        ("duration_s = 1.0", "duration_s = -1.0", "base.duration_s", "duration"),
    ],
)
def test_bad_campaign_refused_with_file_and_key(
    tmp_path: Path, old: str, new: str, key: str, words: str
) -> None:
    assert old in TINY
    path = write(tmp_path, TINY.replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load_campaign(path)
    message = str(info.value)
    assert str(path) in message and f": {key}:" in message and words in message, message


@pytest.mark.parametrize(
    ("grid", "key", "words"),
    [
        ("[grid.x0_angle_rad]\nvalues = []\n", "grid.x0_angle_rad.values", "empty grid"),
        (
            "[grid.x0_angle_rad]\nlinspace = [-1.0, 1.0, 0]\n",
            "grid.x0_angle_rad.linspace",
            "n >= 1",
        ),
        ("[grid.x0_angle_rad]\nvalues = [0.1, nan]\n", "grid.x0_angle_rad.values[1]", "finite"),
        ("[grid.inertia_scale]\nvalues = [1.0]\n", "inertia_scale", "varied twice"),
        ("[grid.wind]\nvalues = [1.0]\n", "grid.wind", "unknown parameter"),
        ("[grid.dt_s]\nvalues = [0.05, -0.01]\n", "grid.dt_s.values", "negative range"),
    ],
)
def test_bad_grid_refused(tmp_path: Path, grid: str, key: str, words: str) -> None:
    path = write(tmp_path, TINY + "\n" + grid)
    with pytest.raises(ConfigError) as info:
        load_campaign(path)
    message = str(info.value)
    assert str(path) in message and f": {key}:" in message and words in message, message


def test_missing_scenario_refused(tmp_path: Path) -> None:
    path = write(tmp_path, TINY.replace("paper-disturbance.toml", "nope.toml"))
    with pytest.raises(ConfigError, match=r"c\.toml: scenario: no such scenario file"):
        load_campaign(path)


@pytest.mark.parametrize(
    "extra",
    [
        ["--backend", "serial", "--workers", "2", "--out", "X"],
        ["--workers", "2", "--scheduler", "tcp://127.0.0.1:1", "--out", "X"],
        ["--scheduler", "127.0.0.1:8786", "--out", "X"],
        [],  # no --out
        ["--only", "4"],  # the tiny campaign has runs 0..3
    ],
)
def test_usage_errors_exit_2(
    tiny: Path, extra: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    from coaxgcs.cli import main

    assert main(["campaign", str(tiny), *extra]) == 2
    assert "coaxgcs campaign: error:" in capsys.readouterr().err
