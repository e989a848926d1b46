"""A hand-driven monotonic clock for the off-board loop's tests (its ``clock`` argument)."""

from __future__ import annotations


class FakeClock:
    """Reads ``t``; each read first moves it by ``per_call_s`` (the loop's own work)."""

    def __init__(self) -> None:
        self.t = 0.0
        self.per_call_s = 0.0  # how far time moves each time the loop reads it

    def __call__(self) -> float:
        self.t += self.per_call_s
        return self.t
