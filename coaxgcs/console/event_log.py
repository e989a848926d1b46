"""The console's event log and its notifications for the operator, written from any thread.

The log keeps the newest :data:`MAX_EVENTS` lines; marks arrive at once and link events when
drained, so :meth:`EventLog.lines` orders them by time. Notifications are queued by whoever
raises them (a job thread, the link, the simulator's watch), gathered at each snapshot and taken
by the UI.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections import deque
from collections.abc import Callable

from coaxgcs.console.state import EventLine

log = logging.getLogger("coaxgcs.console")

MAX_EVENTS = 500

#: Adds a line to the event log: ``(kind, text, severity)``.
EventSink = Callable[[str, str, int], None]
#: A notification for the operator: ``(text, severity)``.
NoticeSink = Callable[[str, str], None]


class EventLog:
    """Event lines and notifications; see the module docstring."""

    def __init__(self) -> None:
        #: Raised notifications not yet gathered: ``(severity, text)``.
        self.notices: queue.SimpleQueue[tuple[str, str]] = queue.SimpleQueue()
        self._lines: deque[EventLine] = deque(maxlen=MAX_EVENTS)
        self._lock = threading.Lock()
        self._pending: list[tuple[str, str]] = []

    def add(self, kind: str, text: str, severity: int = 6) -> None:
        """A line stamped now."""
        self.add_at(time.time(), kind, text, severity)

    def add_at(self, unix_s: float, kind: str, text: str, severity: int) -> None:
        """A line stamped ``unix_s`` (a link event's receive time)."""
        with self._lock:
            self._lines.append(EventLine(unix_s, kind, text, severity))

    def lines(self) -> tuple[EventLine, ...]:
        """The kept lines, oldest first."""
        with self._lock:
            return tuple(sorted(self._lines, key=lambda e: e.unix_s))

    def notify(self, text: str, severity: str = "information") -> None:
        """A notification for the UI (``information``, ``warning`` or ``error``)."""
        self.notices.put((severity, text))
        if severity == "error":
            log.error(text)

    def gather_notices(self) -> None:
        """Move the raised notifications to those :meth:`take_notices` hands out."""
        while True:
            try:
                self._pending.append(self.notices.get_nowait())
            except queue.Empty:
                return

    def take_notices(self) -> list[tuple[str, str]]:
        """The notifications gathered since the last call."""
        out, self._pending = self._pending, []
        return out
