"""The one exception of system identification: a log or request it cannot identify from."""

from __future__ import annotations

from replay.errors import ReplayError


class SysidError(ReplayError):
    """Identification refused; the message says why in one line (what was expected)."""
