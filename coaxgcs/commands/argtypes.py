"""Checked numeric command-line options: one place for "finite, positive, within bounds".

Each function here is an argparse ``type=``: it turns the text into a number or raises
:class:`argparse.ArgumentTypeError`, so a bad value is a usage error (one line naming the
option and the rule, exit status 2) before anything connects or flies. ``float()`` alone takes
``nan``, ``inf`` and ``-5``; a NaN duration never ends a loop (``elapsed >= nan`` is always
False) and a timeout of 1e300 overflows ``threading.Event.wait``.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

#: Longest wait or timeout an option takes (a day): beyond it ``Event.wait`` overflows and no
#: person waits anyway.
MAX_WAIT_S = 86_400.0
#: Highest message rate asked of a vehicle (the console's and the card's bound).
MAX_RATE_HZ = 1000.0


def number(
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = True,
    unit: str = "",
) -> Callable[[str], float]:
    """A parser of finite numbers with ``low < x`` (``low <= x`` when not ``low_open``) and
    ``x <= high``; either bound may be None."""
    suffix = f" {unit}" if unit else ""
    if low is not None and high is not None:
        rule = f"{'>' if low_open else '>='} {low:g} and <= {high:g}{suffix}"
    elif low is not None:
        rule = f"{'>' if low_open else '>='} {low:g}{suffix}"
    elif high is not None:
        rule = f"<= {high:g}{suffix}"
    else:
        rule = "a finite number"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number ({rule}), got {text!r}") from None
        ok = math.isfinite(value)
        if ok and low is not None:
            ok = value > low if low_open else value >= low
        if ok and high is not None:
            ok = value <= high
        if not ok:
            raise argparse.ArgumentTypeError(f"expected a finite number {rule}, got {text!r}")
        return value

    parse.__name__ = "number"  # argparse names the type in some of its own messages
    return parse


def whole_number(low: int, rule: str) -> Callable[[str], int]:
    """A parser of integers ``>= low``; ``rule`` says what is expected in the error."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = low - 1
        if value < low:
            raise argparse.ArgumentTypeError(f"expected {rule}, got {text!r}")
        return value

    parse.__name__ = "whole_number"
    return parse


#: A duration or timeout in seconds: finite, > 0, at most a day.
seconds = number(0.0, MAX_WAIT_S, unit="s")
#: A message rate in Hz: finite, > 0, at most 1000.
rate_hz = number(0.0, MAX_RATE_HZ, unit="Hz")


def message_rate(text: str) -> str:
    """``MSG=HZ`` with a checked rate (the text is kept; the link's parser reads it)."""
    name, sep, hz = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"expected MESSAGE=HZ, e.g. ATTITUDE=100, got {text!r}")
    try:
        rate_hz(hz)
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"{name.strip()}: {exc}") from None
    return text


def figure_formats(text: str) -> list[str]:
    """``png,pdf,svg`` (any non-empty subset, any order) for the figure-writing commands."""
    formats = [f.strip().lower() for f in text.split(",") if f.strip()]
    if not formats or any(f not in ("png", "pdf", "svg") for f in formats):
        raise argparse.ArgumentTypeError(f"expected a list of png, pdf, svg, got {text!r}")
    return formats


def servo_channels(text: str) -> tuple[int, int, int]:
    """``R,P,Y``: the three servo outputs (1..16) that move roll, pitch and yaw."""
    try:
        vals = tuple(int(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 3 or not all(1 <= v <= 16 for v in vals):
        raise argparse.ArgumentTypeError(
            f"expected three servo outputs 1..16 like 1,2,3, got {text!r}"
        )
    return vals[0], vals[1], vals[2]
