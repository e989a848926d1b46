"""Every command ends quietly when its standard output is a pipe whose reader has gone.

``main()`` is run in-process with ``sys.stdout`` on the write end of a real ``os.pipe()`` whose
read end is closed, as ``coaxgcs ... | head`` leaves it once ``head`` has read enough.
"""

from __future__ import annotations

import io
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from coaxgcs.cli import main
from coaxgcs.commands.pipes import BROKEN_PIPE_EXIT

ROOT = Path(__file__).resolve().parents[2]
ULOG = ROOT / "tests" / "data" / "px4_sample_log_small.ulg"


@contextmanager
def closed_stdout(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """``sys.stdout`` on a pipe whose reader has gone: the first write that reaches it fails."""
    read_fd, write_fd = os.pipe()
    os.close(read_fd)
    stream = io.TextIOWrapper(io.FileIO(write_fd, "w"), encoding="utf-8")
    # Set in the test body: pytest re-installs capsys's stdout when the call phase starts.
    monkeypatch.setattr("sys.stdout", stream)
    try:
        yield
    finally:
        monkeypatch.undo()
        stream.close()  # the command pointed write_fd at /dev/null, so this flush succeeds


@pytest.mark.parametrize(
    "argv",
    [
        ["card", "show", str(ROOT / "configs" / "cards" / "figure9.toml")],
        ["log", "info", "--params", str(ULOG)],
        ["log", "info", "--json", str(ULOG)],
    ],
    ids=["card-show", "log-info", "log-info-json"],
)
def test_a_closed_pipe_ends_the_command_quietly(
    argv: list[str], monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    with closed_stdout(monkeypatch):
        code = main(argv)  # no BrokenPipeError escapes main()
    assert code == BROKEN_PIPE_EXIT
    assert "Traceback" not in capsys.readouterr().err
