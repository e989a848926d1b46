"""The console's screen as plain text, for tests that read what a person would see."""

from __future__ import annotations

from typing import Any


def screen_text(app: Any) -> str:
    """Every line of the current screen as it is drawn (no styles)."""
    strips = app.screen._compositor.render_strips()
    return "\n".join("".join(seg.text for seg in strip) for strip in strips)


def missing_whole(text: str, numbers: list[str]) -> list[str]:
    """The ``numbers`` that do not appear whole in ``text`` (not next to another digit or a
    decimal point, so "0.4" inside "10.42" does not count)."""
    import re

    out = []
    for n in numbers:
        if not re.search(rf"(?<![\d.]){re.escape(n)}(?![\d])", text):
            out.append(n)
    return out
