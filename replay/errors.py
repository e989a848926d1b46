"""Exceptions of the replay package (it never imports :mod:`coaxgcs`, so it has its own).

Hierarchy::

    ReplayError              anything replay reports as an expected failure
    ├── LogReadError         a log file cannot be opened or decoded; names the file and what failed
    └── LogWriteError        an output file (figure, CSV, JSON, .rrd) cannot be written

The CLI turns them into :class:`coaxgcs.errors.LogError` (one line on stderr, exit code 1).
"""

from __future__ import annotations

from pathlib import Path


class ReplayError(Exception):
    """Base class of every expected failure in :mod:`replay`."""


class LogReadError(ReplayError):
    """A log could not be read; the message names the file and, where known, the record."""

    def __init__(self, path: Path | str, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class LogWriteError(ReplayError):
    """An output file could not be written."""

    def __init__(self, path: Path | str, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")
