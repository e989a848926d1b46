"""``params pull`` then ``params push`` of the same file on ArduPilot's SITL (coax frame)."""

from __future__ import annotations

from pathlib import Path

import pytest

from coaxgcs.cli import main
from coaxgcs.params import parmfile
from tests.coaxgcs.ardupilot.sitl import ArduPilotSitl

pytestmark = [pytest.mark.ardupilot, pytest.mark.e2e, pytest.mark.slow]


def test_pull_then_push_of_the_same_file_exits_0_listing_the_skipped(
    ardupilot: ArduPilotSitl, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pulled = tmp_path / "ardupilot.parm"
    link = ["--connect", ardupilot.link, "--timeout", "60"]
    assert main(["params", "pull", "--out", str(pulled), *link]) == 0
    values = parmfile.load(pulled)
    assert len(values) > 1000  # 1354 on ArduCopter 4.7-dev's coax frame
    assert values["FRAME_CLASS"] == 9  # copter-coax.parm was loaded
    capsys.readouterr()

    assert main(["params", "push", str(pulled), *link]) == 0
    out = capsys.readouterr()
    skipped = [
        line.split()[1].rstrip(":") for line in out.out.splitlines() if line.startswith("skip")
    ]
    for name in ("BARO1_GND_PRESS", "STAT_RUNTIME", "MIS_TOTAL", "FORMAT_VERSION"):
        assert name in skipped, out.out
    assert all(line.startswith(("skip ", "ok   ")) for line in out.out.splitlines()), out.out
    assert f"{len(skipped)} skipped, 0 failed" in out.err
