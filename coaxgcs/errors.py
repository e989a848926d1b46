"""Exceptions of the application, caught at the edge (the CLI prints one line, the TUI notifies).

Hierarchy::

    CoaxgcsError                 anything the program reports as an expected failure
    ├── ConfigError              a TOML/parameter file is malformed or a value is out of range
    ├── LinkError                the MAVLink link could not be opened, was lost or timed out
    ├── ParameterError           a parameter could not be read, set or verified
    ├── LogError                 a log file cannot be read or written
    └── FlightTestError          a card or session could not run, or was aborted

Anything else reaching the edge is a bug and keeps its traceback.
"""

from __future__ import annotations

from pathlib import Path


class CoaxgcsError(Exception):
    """Base class of every expected failure."""


class ConfigError(CoaxgcsError):
    """A configuration file or value was refused.

    The message names the file, the key (dotted path) and what was expected.
    """

    def __init__(self, path: Path | str | None, key: str | None, problem: str) -> None:
        self.path = Path(path) if path is not None else None
        self.key = key
        self.problem = problem
        where = str(self.path) if self.path is not None else "<config>"
        if key:
            where += f": {key}"
        super().__init__(f"{where}: {problem}")


class LinkError(CoaxgcsError):
    """The MAVLink link failed (refused connection, silence, timeout)."""


class ParameterError(CoaxgcsError):
    """A parameter read, set or verification failed; the message names the parameter."""


class LogError(CoaxgcsError):
    """A log file could not be read, repaired or written."""


class FlightTestError(CoaxgcsError):
    """A flight-test card or session could not run or was aborted; the message says why."""
