"""A one-line progress bar on stderr: runs done of total, failures, rate and ETA."""

from __future__ import annotations

import sys
import time
from typing import TextIO


def _duration(seconds: float) -> str:
    s = round(seconds)
    if s >= 3600:
        return f"{s // 3600}h{s % 3600 // 60:02d}m"
    if s >= 60:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s}s"


class ProgressBar:
    """Redrawn in place (``\\r``) at most ``max_hz`` times a second; a final line at ``close``."""

    def __init__(
        self, total: int, *, stream: TextIO | None = None, width: int = 24, max_hz: float = 4.0
    ) -> None:
        self.total = total
        self.done = 0
        self.failed = 0
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self._min_dt = 1.0 / max_hz
        self._t0 = time.monotonic()
        self._last = -1e9

    def update(self, runs: int = 1, failed: int = 0) -> None:
        """Count ``runs`` more done, ``failed`` of them with an error or a failed criterion."""
        self.done += runs
        self.failed += failed
        now = time.monotonic()
        if now - self._last >= self._min_dt or self.done >= self.total:
            self._last = now
            self.stream.write("\r" + self.line(now))
            self.stream.flush()

    def line(self, now: float | None = None) -> str:
        """The bar as text."""
        elapsed = (now if now is not None else time.monotonic()) - self._t0
        frac = self.done / self.total if self.total else 1.0
        filled = round(frac * self.width)
        rate = self.done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        eta_s = _duration(eta) if eta == eta else "?"
        return (
            f"[{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.total} runs, "
            f"{self.failed} not passed, {rate:.1f} runs/s, ETA {eta_s}   "
        )

    def close(self) -> None:
        """End the line."""
        self.stream.write("\r" + self.line() + "\n")
        self.stream.flush()
