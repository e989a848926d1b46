"""A reader's progress callback is the caller's output, not the reader's chatter: while a
foreign log is read, the readers' prints are captured (issue 13 item 12), but what the
progress callback writes must reach the caller's stderr and never be summarised as "the
reader reported N problems" (seen as "reading X.BIN [####...] 79%" in a warning)."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from coaxgcs.commands.replay import _Progress
from replay import load
from tests.replay.foreign_fixtures import flight, write_tlog

LOG171 = Path(__file__).resolve().parents[1] / "data" / "dronekit-la-testdata_log171.bin"


def _to_fd(share: float) -> None:
    os.write(2, f"\rreading (fd) {share:4.0%}".encode())


def _to_sys_stderr(share: float) -> None:
    sys.stderr.write(f"\rreading (sys.stderr) {share:4.0%}")  # the stderr of the call
    sys.stderr.flush()


def _cli_bar() -> Callable[[float], None]:
    return _Progress("log", delay_s=0.0)  # coaxgcs replay's bar, shown from the start


@pytest.fixture(scope="module")
def tlog(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("progress") / "long.tlog"
    write_tlog(p, flight(rate_hz=500.0))  # 14,000 frames: the callback is called twice
    return p


@pytest.mark.parametrize(
    "make",
    [lambda: _to_fd, lambda: _to_sys_stderr, _cli_bar],
    ids=["fd 2", "sys.stderr", "coaxgcs bar"],
)
@pytest.mark.parametrize("which", ["bin", "tlog"])
def test_progress_reaches_stderr_and_is_no_problem(
    make: Callable[[], Callable[[float], None]],
    which: str,
    tlog: Path,
    capfd: pytest.CaptureFixture[str],
) -> None:
    shares: list[float] = []
    shown = make()

    def progress(share: float) -> None:
        shares.append(share)
        shown(share)

    log = load(LOG171 if which == "bin" else tlog, progress=progress)
    assert len(shares) >= 2 and all(0.0 < s <= 1.0 for s in shares)
    assert not [w for w in log.warnings if "problems" in w], log.warnings
    err = capfd.readouterr().err
    assert err.count("\rreading") == len(shares), err
