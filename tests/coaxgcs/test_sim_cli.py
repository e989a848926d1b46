"""``coaxgcs sim`` runs for real: JSON shape, table, figures, errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from coaxgcs.cli import main
from coaxgcs.config import CONFIG_DIR

AXIS_KEYS = {
    "settling_2pct_s",
    "settling_5pct_s",
    "overshoot_pct",
    "steady_state_error_rad",
    "oscillation_amplitude_rad",
    "peak_input_Nm",
}
ALL = ["proposed", "model_based_mpc", "eso_ltv_mpc", "smc"]


@pytest.fixture()
def short_scenario(tmp_path: Path) -> Path:
    """The paper's disturbance study, 3 s long."""
    text = (CONFIG_DIR / "scenarios" / "paper-disturbance.toml").read_text()
    text = text.replace("duration_s = 20.0", "duration_s = 3.0")
    assert "duration_s = 3.0" in text
    path = tmp_path / "short.toml"
    path.write_text(text)
    return path


def test_json_has_exactly_the_documented_shape(
    short_scenario: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["sim", str(short_scenario), "--json"]) == 0
    out = capsys.readouterr().out
    doc = json.loads(out)  # the whole of stdout is one JSON object
    assert set(doc) == {"scenario", "dt_s", "controllers"}
    assert doc["scenario"] == "short" and doc["dt_s"] == 0.05
    assert list(doc["controllers"]) == ALL
    for entry in doc["controllers"].values():
        assert set(entry) == {"axes", "solver_failures", "step_time_us_p50"}
        assert list(entry["axes"]) == ["roll", "pitch", "yaw"]
        assert isinstance(entry["solver_failures"], int)
        assert isinstance(entry["step_time_us_p50"], float) and entry["step_time_us_p50"] > 0
        for axis in entry["axes"].values():
            assert set(axis) == AXIS_KEYS
            for key, value in axis.items():
                if key.startswith("settling"):
                    assert value is None or isinstance(value, float)
                else:
                    assert isinstance(value, float)
    roll = doc["controllers"]["proposed"]["axes"]["roll"]
    assert roll["settling_5pct_s"] is not None and roll["settling_5pct_s"] < 1.5
    assert 0 < roll["peak_input_Nm"] <= 8.0


def test_table_and_figures(
    short_scenario: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    figs = tmp_path / "figs"
    assert main(["sim", str(short_scenario), "--plot", str(figs)]) == 0
    out = capsys.readouterr().out
    for name in ALL:
        assert sum(line.startswith(name) for line in out.splitlines()) == 3
    assert "never" in out  # the model-based MPC's offset keeps it outside the 2 % band
    pngs = sorted(figs.glob("*.png"))
    assert [p.name for p in pngs] == ["short-pitch.png", "short-roll.png", "short-yaw.png"]
    for p in pngs:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 20_000


def test_bad_scenario_is_one_line_on_stderr(capsys: pytest.CaptureFixture[str]) -> None:
    bad = Path(__file__).parent / "data" / "bad_configs" / "scenario-bad-units.toml"
    assert main(["sim", str(bad), "--json"]) == 1
    cap = capsys.readouterr()
    assert cap.out == ""
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and "disturbance.units" in lines[0] and str(bad) in lines[0]


@pytest.mark.e2e  # starts a process
def test_console_script_json_stdout_only(tmp_path: Path) -> None:
    text = (CONFIG_DIR / "scenarios" / "paper-initial-state.toml").read_text()
    path = tmp_path / "init.toml"
    path.write_text(text.replace("duration_s = 10.0", "duration_s = 2.0"))
    proc = subprocess.run(
        [sys.executable, "-m", "coaxgcs.cli", "sim", str(path), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert list(doc["controllers"]) == ["proposed", "eso_ltv_mpc"]
    assert doc["controllers"]["eso_ltv_mpc"]["solver_failures"] == 0
