"""The console's built-in SITL: started, watched for an end nobody asked for, restarted.

Without ``--connect`` the console starts this project's SITL on a free loopback port. A SITL
that dies under the console (kill -9, a crash) is noticed at the next snapshot: it is reaped,
how it ended and the last lines it wrote on stderr go to the event log and a notification, and
the status bar's banner says ``R`` restarts it. A restart runs on its own thread on the same
port; the link comes back by itself.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from coaxgcs.console.event_log import EventSink, NoticeSink
from coaxgcs.console.state import SimulatorView
from coaxgcs.errors import CoaxgcsError, FlightTestError, LinkError

#: Lines of a dead simulator's stderr kept for the banner and the log.
STDERR_TAIL_LINES = 4


class SimulatorSupervisor:
    """The built-in SITL's process and what became of it (``none`` with ``--connect``)."""

    def __init__(
        self,
        *,
        built_in: bool,
        event: EventSink,
        notify: NoticeSink,
        on_restarted: Callable[[], None],
    ) -> None:
        #: The SITL process (:class:`~coaxgcs.sitl.launcher.SitlProcess`), once launched.
        self.sitl: Any = None
        self._event = event
        self._notify = notify
        self._on_restarted = on_restarted
        #: How it ended (when it exited unasked), restarts so far.
        self._lock = threading.Lock()
        self._state = "starting" if built_in else "none"
        self._exit = ""
        self._stderr: tuple[str, ...] = ()
        self._restarts = 0

    @property
    def restarting(self) -> bool:
        """True while a restart is under way."""
        return self._state == "restarting"

    def launch(
        self, *, speedup: float, signing_key_path: Path | None, closed: Callable[[], bool]
    ) -> str:
        """Start the SITL on a free loopback port and return the link to it; ``closed`` says
        the console was closed meanwhile (the SITL is held before it runs, so that closing
        stops one still starting)."""
        from coaxgcs.sitl.launcher import SitlProcess

        self._event("console", "starting the built-in SITL on a free loopback port", 6)
        sitl = SitlProcess(
            "udpin:127.0.0.1:0",
            speedup=speedup,
            signing_key=signing_key_path,
        )
        self.sitl = sitl  # before it runs: close() stops a SITL still starting
        if closed():
            raise LinkError("the console closed while starting")
        sitl.start()
        with self._lock:
            self._state = "running"
        return str(sitl.gcs_link)

    def stop(self) -> None:
        """Stop the SITL (one still starting ends its wait for READY)."""
        if self.sitl is not None:
            self.sitl.stop()

    def watch(self) -> None:
        """Notice the built-in SITL's end (kill -9, a crash): reap it, say how it ended and
        what it last wrote on stderr, in the log and a notification (R restarts it)."""
        sitl = self.sitl
        if sitl is None:
            return
        with self._lock:
            if self._state != "running":
                return
            code = sitl.returncode  # poll(): reaps the process once it has ended
            if code is None:
                return
            status = exit_status(code)
            self._exit, self._stderr = status, stderr_tail(sitl)
            self._state = "exited"
        sitl.kill()  # nothing left to kill: joins its stdout reader and closes the pipe
        self._event(
            "sitl", f"the built-in SITL (pid {sitl.pid}) exited: {status}; R restarts it", 2
        )
        for line in self._stderr:
            self._event("sitl", f"SITL stderr: {line}", 3)
        self._notify(f"SIMULATOR EXITED: {status} (R restarts it)", "error")

    def restart(self, *, connection: str, card_flying: bool) -> None:
        """Start the built-in SITL again on the same port (returns at once; the link comes
        back by itself). Refused with ``--connect`` and while a card flies."""
        sitl = self.sitl
        if sitl is None:
            raise FlightTestError(
                f"no built-in simulator to restart: the console is connected to {connection}"
            )
        if card_flying:
            raise FlightTestError("a card is flying: not restarting the simulator (Ctrl+X aborts)")
        with self._lock:
            if self._state in ("starting", "restarting"):
                raise FlightTestError("the simulator is already starting")
            self._state = "restarting"
        self._event("sitl", "restarting the built-in SITL", 5)
        threading.Thread(target=self._restart, args=(sitl,), daemon=True).start()

    def _restart(self, sitl: Any) -> None:
        try:
            sitl.restart()  # stops it first if it still runs; the same (resolved) port
        except CoaxgcsError as exc:
            with self._lock:
                self._state = "exited"
                self._exit = f"restart failed: {exc}"
                self._stderr = stderr_tail(sitl)
            self._event("sitl", f"the built-in SITL did not restart: {exc}", 2)
            self._notify(f"simulator restart failed: {exc}", "error")
            return
        with self._lock:
            self._state = "running"
            self._exit, self._stderr = "", ()
            self._restarts += 1
        self._on_restarted()
        self._event("sitl", f"the built-in SITL runs again (pid {sitl.pid}) on {sitl.link}", 6)
        self._notify("simulator restarted; the link comes back by itself", "information")

    def view(self) -> SimulatorView:
        """The built-in SITL's state (``none`` with ``--connect``)."""
        sitl = self.sitl
        with self._lock:
            return SimulatorView(
                state=self._state,  # type: ignore[arg-type]
                pid=sitl.pid if sitl is not None else None,
                exit_status=self._exit,
                stderr_tail=self._stderr,
                restarts=self._restarts,
            )


def exit_status(code: int) -> str:
    """A process's return code in words: ``killed by signal 9 (SIGKILL)``, ``exit status 1``."""
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = "unknown signal"
        return f"killed by signal {-code} ({name})"
    return f"exit status {code}"


def stderr_tail(sitl: Any) -> tuple[str, ...]:
    """The last lines a SITL process wrote on stderr."""
    return tuple(sitl.stderr_text().strip().splitlines()[-STDERR_TAIL_LINES:])
