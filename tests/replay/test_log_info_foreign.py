"""``coaxgcs log info`` describes foreign logs too (issue 13 item 11): format, duration,
message counts and rates, parameters present; ``--json`` keeps stdout pure JSON."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from coaxgcs.cli import main
from tests.replay.foreign_fixtures import flight, write_dataflash, write_tlog, write_ulog

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.mark.parametrize(
    ("ext", "writer", "fmt", "attitude"),
    [
        (".tlog", write_tlog, "MAVLink telemetry log", "ATTITUDE"),
        (".bin", write_dataflash, "ArduPilot DataFlash log", "ATT"),
        (".ulg", write_ulog, "PX4 ULog", "vehicle_attitude"),
    ],
)
def test_each_foreign_format_is_described(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    ext: str,
    writer: Callable[[Path, dict[str, np.ndarray]], None],
    fmt: str,
    attitude: str,
) -> None:
    f = flight()
    log = tmp_path / f"x{ext}"
    writer(log, f)
    assert main(["log", "info", str(log)]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0] == f"{log}: {fmt}"
    assert main(["log", "info", str(log), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["format"] == fmt
    assert doc["types"][attitude]["count"] == f["t"].size
    assert doc["types"][attitude]["rate_hz"] == pytest.approx(50.0, rel=1e-3)
    assert doc["duration_s"] == pytest.approx(f["t"][-1] - f["t"][0], abs=0.05)


def test_a_real_ulog_lists_its_topics_and_parameters(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["log", "info", str(DATA / "px4_sample_log_small.ulg"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["types"]["vehicle_attitude"]["count"] > 1000
    assert doc["parameters"] > 100
