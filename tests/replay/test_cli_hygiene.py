"""The replay command line on damaged foreign logs and in pipes (issue 13 items 6, 9, 10, 12).

Only the JSON document goes to stdout; each reader's complaints become one summary line on
stderr; a closed pipe ends the command quietly; two inputs never write the same figure.
"""

from __future__ import annotations

import json
import random
import subprocess
import sys
from pathlib import Path

import pytest

from coaxgcs.cli import main
from tests.replay.foreign_fixtures import flight, write_dataflash, write_tlog

DATA = Path(__file__).resolve().parents[1] / "data"


def test_json_survives_a_corrupt_ulog(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = bytearray((DATA / "px4_sample_log_small.ulg").read_bytes())
    rng = random.Random(0)
    for k in rng.sample(range(5000, len(data)), 30):
        data[k] ^= 0xFF
    bad = tmp_path / "bad.ulg"
    bad.write_bytes(bytes(data))
    assert main(["replay", str(bad), "--json", "--out", str(tmp_path), "--format", "png"]) == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)  # nothing but the JSON document on stdout
    assert isinstance(doc, dict) and doc
    assert "no subscription found" in captured.err


def test_a_damaged_bin_gives_one_summary_line_not_thousands(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    # capfd: pymavlink's indexer prints from C, onto file descriptor 2 itself.
    good = tmp_path / "good.bin"
    write_dataflash(good, flight())
    data = bytearray(good.read_bytes())
    rng = random.Random(1)
    # Garbage in the middle of the messages: pymavlink prints a "bad header" line per byte.
    at = len(data) // 2
    data[at:at] = bytes(rng.randrange(256) for _ in range(3000))
    bad = tmp_path / "bad.bin"
    bad.write_bytes(bytes(data))
    assert main(["replay", str(bad), "--out", str(tmp_path), "--format", "png"]) == 0
    captured = capfd.readouterr()
    chatter = [ln for ln in (captured.out + captured.err).splitlines() if "bad header" in ln]
    assert len(chatter) == 1, len(chatter)
    assert "problems" in chatter[0] and chatter[0].startswith("warning:")


def test_same_stem_different_formats_write_different_figures(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = flight()
    write_dataflash(tmp_path / "X.BIN", f)
    write_tlog(tmp_path / "X.tlog", f)
    out = tmp_path / "out"
    code = main(["replay", str(tmp_path / "X.BIN"), str(tmp_path / "X.tlog"), "--out", str(out),
                 "--format", "png"])  # fmt: skip
    assert code == 0
    assert sorted(p.name for p in out.glob("*.png")) == [
        "X_bin_figure9_roll.png",
        "X_tlog_figure9_roll.png",
    ]
    capsys.readouterr()


@pytest.mark.e2e
def test_replay_into_a_closed_pipe_exits_quietly(tmp_path: Path) -> None:
    log = tmp_path / "a.tlog"
    write_tlog(log, flight())
    proc = subprocess.run(
        f"{sys.executable} -m coaxgcs.cli replay {log} {log} --compare --out {tmp_path} "
        "--format png | head -c 1",
        shell=True, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr, proc.stderr
