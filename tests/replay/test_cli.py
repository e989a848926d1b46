"""``coaxgcs replay`` run as a user runs it: the JSON contract, the table, comparison, errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.replay.mcap_fixtures import write_flight

STEP_KEYS = [
    "axis",
    "start_s",
    "size_rad",
    "rise_time_s",
    "delay_s",
    "overshoot_pct",
    "settling_2pct_s",
    "settling_5pct_s",
    "steady_state_error_rad",
    "iae_rad_s",
    "rms_error_rad",
    "reason",
]


def _cli(*args: str | Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    env.pop("RERUN", None)
    return subprocess.run(
        [sys.executable, "-m", "coaxgcs.cli", "replay", *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("cli")
    a, b = d / "run_a.mcap", d / "run_b.mcap"
    write_flight(a, (0.1, -0.1), hold_s=2.0, params={"MPC_N": 4.0, "ESO_BW": 20.0})
    # The second run has a link gap in its second step.
    write_flight(b, (0.1, -0.1), hold_s=2.0, params={"MPC_N": 6.0, "ESO_BW": 20.0}, gap=(3.5, 3.8))
    return a, b


@pytest.mark.e2e  # starts a process
def test_json_is_the_only_thing_on_stdout(two_runs: tuple[Path, Path], tmp_path: Path) -> None:
    a, b = two_runs
    rrd = tmp_path / "rec.rrd"
    res = _cli(a, b, "--json", "--compare", "--csv", "--out", tmp_path, "--rerun", rrd)
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)  # the whole of stdout is one JSON document
    assert list(doc) == ["logs"]
    assert [entry["path"] for entry in doc["logs"]] == [str(a), str(b)]
    for entry in doc["logs"]:
        assert list(entry) == ["path", "time_axis", "steps"]
        # write_flight logs a session reference, so start_s counts card time.
        assert entry["time_axis"] == "card time"
        assert len(entry["steps"]) == 2
        for step in entry["steps"]:
            assert list(step) == STEP_KEYS
            assert step["axis"] == "roll"
            for k in STEP_KEYS[1:-1]:
                assert step[k] is None or isinstance(step[k], float), k
            nulls = [k for k in STEP_KEYS[3:-1] if step[k] is None]
            assert (step["reason"] is not None) == bool(nulls)
    first = doc["logs"][0]["steps"][0]
    assert first["start_s"] == pytest.approx(1.0) and first["size_rad"] == pytest.approx(0.1)
    assert first["reason"] is None and 10 < first["overshoot_pct"] < 25
    gap_step = doc["logs"][1]["steps"][1]
    assert gap_step["rise_time_s"] is None and "link gap" in gap_step["reason"]
    # Files, reported on stderr since stdout is reserved for the JSON.
    for name in ("run_a_figure9_roll.png", "run_b_figure9_roll.svg", "run_a_figure9_roll.csv"):
        assert (tmp_path / name).stat().st_size > 0
    assert (tmp_path / "compare_roll.png").stat().st_size > 0
    assert (tmp_path / "rec_run_a.rrd").stat().st_size > 0
    assert "rec_run_b.rrd" in res.stderr


@pytest.mark.e2e  # starts a process
def test_table_and_comparison_on_the_terminal(two_runs: tuple[Path, Path], tmp_path: Path) -> None:
    res = _cli(*two_runs, "--compare", "--format", "png", "--out", tmp_path)
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert "rise s" in out and "mean" in out and "std" in out
    assert "*2: link gap of 0.3" in out
    assert "parameters that differ:" in out
    assert "params.MPC_N: run_a.mcap=4.0, run_b.mcap=6.0" in out
    assert "ESO_BW" not in out  # the same in both runs
    assert not (tmp_path / "run_a_figure9_roll.pdf").exists()


@pytest.mark.e2e  # starts a process
def test_errors_are_one_line(tmp_path: Path) -> None:
    res = _cli(tmp_path / "missing.mcap")
    assert res.returncode == 1
    assert res.stderr.strip() == f"coaxgcs replay: error: {tmp_path / 'missing.mcap'}: no such file"
    res = _cli(tmp_path / "missing.mcap", "--compare")
    assert res.returncode == 1 and "--compare needs two or more logs" in res.stderr


def test_compare_reuses_an_analysis_and_checks_its_length(two_runs: tuple[Path, Path]) -> None:
    from replay import compare, load
    from replay.metrics import analyze

    logs = [load(p) for p in two_runs]
    fresh = compare.compare(logs, "roll")
    given = [analyze(lg, "roll") for lg in logs]
    reused = compare.compare(logs, "roll", given)
    assert [r.metrics for r in reused.runs] == given
    assert [len(r.metrics) for r in reused.runs] == [len(r.metrics) for r in fresh.runs]
    assert len(given[0]) > 0
    with pytest.raises(ValueError, match="expected metrics for 2 logs"):
        compare.compare(logs, "roll", given[:1])
