"""Open any supported log by its extension: the one entry point, :func:`load`.

========  =====================================  ==========================
ext       what                                   reader
========  =====================================  ==========================
.mcap     coaxgcs's own log                      :mod:`replay.mcap_log`
.tlog     MAVLink telemetry log (any autopilot)  :func:`replay.foreign.load_tlog`
.bin      ArduPilot DataFlash log                :func:`replay.foreign.load_dataflash`
.ulg      PX4 ULog                               :func:`replay.foreign.load_ulog`
========  =====================================  ==========================
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from replay.errors import LogReadError
from replay.flightlog import FlightLog

Progress = Callable[[float], None]

SUPPORTED = (".mcap", ".tlog", ".bin", ".ulg")


def load(
    path: Path | str,
    *,
    pwm_channels: tuple[int, int, int] = (1, 2, 3),
    progress: Progress | None = None,
) -> FlightLog:
    """Read the log at ``path`` into a :class:`FlightLog`, choosing the reader by extension.

    ``pwm_channels`` are the servo outputs (1-based) of roll, pitch and yaw. ``progress`` is
    called with the share read so far (0..1). Raises :class:`LogReadError` for a missing file,
    an unknown extension or a file its reader cannot make sense of.
    """
    p = Path(path)
    if not p.is_file():
        raise LogReadError(p, "no such file" if not p.exists() else "not a regular file")
    ext = p.suffix.lower()
    if ext == ".mcap":
        from replay.mcap_log import load_mcap

        return load_mcap(p, pwm_channels=pwm_channels, progress=progress)
    if ext in (".tlog", ".bin", ".ulg"):
        from replay import foreign

        reader = {
            ".tlog": foreign.load_tlog,
            ".bin": foreign.load_dataflash,
            ".ulg": foreign.load_ulog,
        }[ext]
        return reader(p, pwm_channels=pwm_channels, progress=progress)
    raise LogReadError(p, f"unknown log type {ext or '(none)'!r}; expected {', '.join(SUPPORTED)}")
