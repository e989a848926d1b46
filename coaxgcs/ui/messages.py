"""Every message the console's workers post to the UI, as dataclasses in one module.

Workers only ``post_message`` (never touch widgets). A :class:`SnapshotReady` still waiting in
the queue is replaced by a newer one (``can_replace``), so a slow terminal lowers the redraw
rate instead of building a backlog.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from textual.message import Message

if TYPE_CHECKING:
    from coaxgcs.console.state import Snapshot


@dataclass
class SnapshotReady(Message):
    """A new snapshot of the engine's state."""

    snapshot: Snapshot

    def can_replace(self, message: Message) -> bool:
        """A newer snapshot makes an unhandled older one pointless."""
        return isinstance(message, SnapshotReady)


@dataclass
class Notice(Message):
    """A notification from the engine: ``severity`` is information, warning or error."""

    severity: str
    text: str
