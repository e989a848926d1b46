"""Tiny campaigns for the campaign tests (1 s of simulated time, a handful of runs)."""

from __future__ import annotations

from pathlib import Path

import pytest

from coaxgcs.config import CONFIG_DIR

SCENARIO = CONFIG_DIR / "scenarios" / "paper-disturbance.toml"

TINY = f"""
name = "tiny"
scenario = "{SCENARIO}"
controllers = ["proposed", "smc"]
runs = 4
seed = 7

[base]
duration_s = 1.0

[vary.inertia_scale]
dist = "uniform"
low = 0.8
high = 1.2
axes = ["roll", "yaw"]

[vary.disturbance_sine_amplitude]
dist = "normal"
mean = 2.0
std = 1.0
low = 0.0

[vary.delay_s]
dist = "choice"
values = [0.0, 0.01]

[criteria]
settling_5pct_s_max = 0.9
steady_state_error_rad_max = 0.05
"""


def write(tmp_path: Path, text: str, name: str = "c.toml") -> Path:
    """``text`` as a campaign file in ``tmp_path``."""
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.fixture()
def tiny(tmp_path: Path) -> Path:
    """A 4-run, 2-controller campaign file."""
    return write(tmp_path, TINY, "tiny.toml")
