"""Replay of a real pilot-flown ArduPlane ``.bin`` gives zero steps, with its reason in one line
(issue 13's acceptance: "at most a handful of steps or zero with its reason").

The log is ``pilot_0004.BIN`` of PyFlightCoach/FlightData (LGPL-3.0), trimmed to what replay
reads (``tests/data/README.md``). What it honestly is: a real ArduPlane V4.2.3 on an
omnibusf4pro board, 99.5 s in MANUAL only, with no RC output (RCOU) records at all, so most
likely an airframe carried or handled on the ground rather than a flight. In MANUAL ArduPlane
logs its attitude target ``ATT.DesRoll`` as the measured ``Roll`` itself: there is no command
in it, and no step may be found in the vehicle's own motion.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from coaxgcs.cli import main
from replay import load
from replay.mavlink import DFReader
from replay.steps import find_steps, no_steps_reason

PILOT = Path(__file__).resolve().parents[1] / "data" / "PyFlightCoach-FlightData_pilot_0004.BIN"


def test_the_kept_log_is_what_its_docstring_says() -> None:
    assert PILOT.stat().st_size < 1_000_000
    d = DFReader.DFReader_binary(str(PILOT), zero_time_base=False)
    texts, modes, types = [], set(), set()
    while (m := d.recv_match(type=["MSG", "MODE", "ATT", "RCOU"])) is not None:
        types.add(m.get_type())
        if m.get_type() == "MSG":
            texts.append(m.Message)
        elif m.get_type() == "MODE":
            modes.add(m.Mode)
    assert "ArduPlane V4.2.3 (55685c43)" in texts
    assert modes == {0}  # MANUAL, the whole log
    assert "RCOU" not in types and "ATT" in types


def test_zero_steps_and_the_reason_in_one_line() -> None:
    log = load(PILOT)
    assert log.duration_s == pytest.approx(99.4, abs=0.1)
    # The target moves (a 14.6° spread of roll), yet it is only the attitude logged again.
    assert np.degrees(np.ptp(log.target_rad[:, 0])) > 10.0
    assert find_steps(log, "roll") == []
    reason = no_steps_reason(log, "roll")
    assert "\n" not in reason
    assert reason == (
        "the roll attitude target is the measured attitude itself (no controller target was "
        "logged: a manual mode?)"
    )
    panel_c = [w for w in log.warnings if "panel (c)" in w]
    assert len(panel_c) == 1 and "RCOU" in panel_c[0]


def test_the_cli_prints_that_reason_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["replay", str(PILOT), "--out", str(tmp_path), "--format", "png"]) == 0
    captured = capsys.readouterr()
    lines = [ln for ln in captured.err.splitlines() if "no roll steps" in ln]
    assert len(lines) == 1 and lines[0].endswith(
        "is the measured attitude itself (no controller target was logged: a manual mode?)"
    )
    assert "(no steps found)" in captured.out
