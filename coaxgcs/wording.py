"""Counts in words: "1 parameter", "2 parameters" (the console and `params` said "1 parameters")."""

from __future__ import annotations


def plural(n: int, noun: str, many: str | None = None) -> str:
    """``n`` and ``noun``, in the plural (``many``, else ``noun`` + "s") unless ``n`` is 1."""
    return f"{n} {noun}" if n == 1 else f"{n} {many or noun + 's'}"
