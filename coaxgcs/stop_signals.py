"""SIGINT, SIGTERM and SIGHUP as a request to stop, whatever the process inherited.

A program started in the background by a non-interactive shell (``coaxgcs fly ... &`` in a
script, a CI job) inherits SIGINT *ignored*, and Python then installs no KeyboardInterrupt
handler: ``kill -INT`` did nothing and the card flew on to its end; ``kill`` (SIGTERM) ended the
process without safing the vehicle; so did closing the terminal ``fly`` ran in (SIGHUP).
Inside :func:`stop_on_signals` each raises :class:`KeyboardInterrupt` in the main thread, so
the caller's one ``except KeyboardInterrupt`` turns any into its orderly stop (an operator
abort, the SITL's shutdown). The console has its own (:meth:`ConsoleApp.stop_signal
<coaxgcs.ui.app.ConsoleApp.stop_signal>`): the same signals, on its event loop.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class StopRequest:
    """Which stop signal arrived last (``None`` until one does)."""

    def __init__(self) -> None:
        self.signal_name: str | None = None

    def reason(self, what: str) -> str:
        """``what`` with the signal's name, e.g. ``operator abort (SIGTERM)``."""
        return f"{what} ({self.signal_name or 'SIGINT'})"


@contextmanager
def stop_on_signals() -> Iterator[StopRequest]:
    """Have SIGINT, SIGTERM and SIGHUP raise :class:`KeyboardInterrupt` while inside.

    Only the main thread can own signal handlers; elsewhere (a card flown on the console's
    worker thread) this changes nothing and the process's own handlers stay in charge. The
    handlers found on entry are put back on exit.
    """
    request = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield request
        return

    def raise_interrupt(signum: int, _frame: FrameType | None) -> None:
        request.signal_name = signal.Signals(signum).name
        raise KeyboardInterrupt

    previous = {sig: signal.signal(sig, raise_interrupt) for sig in STOP_SIGNALS}
    try:
        yield request
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
