"""What a foreign log holds, for ``coaxgcs log info``: format, duration, message counts and
rates, parameters present. Read with the same readers as :mod:`replay.foreign` (pymavlink's
``.tlog`` and DataFlash readers, pyulog), their printed complaints summarised in one warning.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from replay.dataflash_fields import time_field
from replay.errors import LogReadError
from replay.foreign import quiet_reader

FORMATS = {".tlog": "MAVLink telemetry log", ".bin": "ArduPilot DataFlash log", ".ulg": "PX4 ULog"}


@dataclass
class MessageCount:
    """One message type (or ULog topic instance): how many, first and last time (s)."""

    name: str
    count: int = 0
    first_s: float = math.nan
    last_s: float = math.nan

    def add(self, t_s: float) -> None:
        """Count one message at ``t_s`` (NaN when it has no time)."""
        self.count += 1
        if math.isfinite(t_s):
            if not math.isfinite(self.first_s):
                self.first_s = t_s
            self.last_s = t_s

    @property
    def rate_hz(self) -> float:
        """Mean rate between the first and the last (0 for fewer than 2 or no times)."""
        span = self.last_s - self.first_s
        return (self.count - 1) / span if self.count > 1 and span > 0 else 0.0


@dataclass
class ForeignSummary:
    """What :func:`describe` found."""

    path: Path
    format: str
    messages: dict[str, MessageCount] = field(default_factory=dict)
    parameters: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    span_s: tuple[float, float] | None = None  # the log's own start and end, where it says

    @property
    def start_s(self) -> float:
        """Earliest message time (s, the log's own clock)."""
        if self.span_s is not None:
            return self.span_s[0]
        # Types without times (PARM and FMT in older layouts) have NaN: leave them out.
        firsts = [m.first_s for m in self.messages.values() if math.isfinite(m.first_s)]
        return min(firsts, default=math.nan)

    @property
    def end_s(self) -> float:
        """Latest message time (s)."""
        if self.span_s is not None:
            return self.span_s[1]
        lasts = [m.last_s for m in self.messages.values() if math.isfinite(m.last_s)]
        return max(lasts, default=math.nan)

    @property
    def duration_s(self) -> float:
        """From the first to the last message (0 when unknown)."""
        d = self.end_s - self.start_s
        return d if math.isfinite(d) else 0.0

    @property
    def message_count(self) -> int:
        """Messages of every type."""
        return sum(m.count for m in self.messages.values())


def _count(s: ForeignSummary, name: str, t_s: float) -> None:
    s.messages.setdefault(name, MessageCount(name)).add(t_s)


def describe(path: Path | str) -> ForeignSummary:
    """Describe a ``.tlog``, ``.bin`` or ``.ulg`` log; raises :class:`LogReadError`."""
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in FORMATS:
        raise LogReadError(p, f"not a foreign log type {ext!r}; expected {', '.join(FORMATS)}")
    if not p.is_file():
        raise LogReadError(p, "no such file")
    s = ForeignSummary(p, FORMATS[ext])
    if ext == ".ulg":
        _describe_ulog(p, s)
    elif ext == ".bin":
        _describe_dataflash(p, s)
    else:
        _describe_tlog(p, s)
    return s


def _describe_tlog(p: Path, s: ForeignSummary) -> None:
    from replay.mavlink import mavutil

    with quiet_reader(p, s.warnings):
        mlog = mavutil.mavlogfile(str(p), robust_parsing=True)
        try:
            while True:
                m = mlog.recv_msg()
                if m is None:
                    break
                name = m.get_type()
                if name == "BAD_DATA":
                    _count(s, name, math.nan)
                    continue
                _count(s, name, float(getattr(m, "_timestamp", math.nan)))
                if name == "PARAM_VALUE":
                    s.parameters[str(m.param_id)] = float(m.param_value)
        finally:
            mlog.close()


def _describe_dataflash(p: Path, s: ForeignSummary) -> None:
    from replay.mavlink import DFReader

    with quiet_reader(p, s.warnings, fds=True):
        try:
            dlog = DFReader.DFReader_binary(str(p), zero_time_base=False)
        except Exception as exc:  # DFReader raises bare exceptions on malformed headers
            raise LogReadError(p, f"not a DataFlash log: {exc}") from None
        clocks: dict[str, tuple[str, float] | None] = {}
        while True:
            m = dlog.recv_msg()
            if m is None:
                break
            name = m.get_type()
            if name == "FMT":
                continue
            # TimeUS, or TimeMS in older layouts: resolved once per message type.
            if name not in clocks:
                clocks[name] = time_field(m.get_fieldnames())
            clock = clocks[name]
            _count(s, name, float(getattr(m, clock[0])) * clock[1] if clock else math.nan)
            if name == "PARM":
                s.parameters[str(m.Name)] = float(m.Value)


def _describe_ulog(p: Path, s: ForeignSummary) -> None:
    from pyulog import ULog

    with quiet_reader(p, s.warnings):
        try:
            ulog: Any = ULog(str(p))
        except Exception as exc:  # pyulog raises ULogException and struct errors
            raise LogReadError(p, f"not a ULog file: {exc}") from None
    for d in ulog.data_list:
        name = d.name if d.multi_id == 0 else f"{d.name}[{d.multi_id}]"
        ts = d.data["timestamp"]
        mc = MessageCount(name, int(ts.size))
        if ts.size:
            mc.first_s, mc.last_s = float(ts[0]) / 1e6, float(ts[-1]) / 1e6
        s.messages[name] = mc
    s.parameters = {str(k): float(v) for k, v in ulog.initial_parameters.items()}
    # Some topics carry timestamp 0: the file's own span is the truth.
    s.span_s = (ulog.start_timestamp / 1e6, ulog.last_timestamp / 1e6)
    if ulog.dropouts:
        s.warnings.append(f"{p}: the log reports {len(ulog.dropouts)} dropouts")
