"""The console's start: the built-in SITL (without ``--connect``), the console log, the link.

The steps are those :func:`~coaxgcs.console.startup.engine_steps` lists for the splash, in that
order. :meth:`StartSequence.start` runs them on the caller's thread (errors raised) or on a
thread of its own, whose progress (the step under way) and failure (one line, also in the event
log and a notification) :meth:`StartSequence.view` reports. A start may be abandoned halfway
when the console closes: the SITL is stopped, which ends its wait for READY.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from coaxgcs.console.event_log import EventLog
from coaxgcs.console.options import EngineOptions
from coaxgcs.console.simulator import SimulatorSupervisor
from coaxgcs.console.state import StartupView
from coaxgcs.errors import CoaxgcsError, LinkError
from coaxgcs.link import signing
from coaxgcs.link.protocol import LinkConfig
from coaxgcs.link.runner import LinkRunner
from coaxgcs.recorder.tap import record_link
from coaxgcs.recorder.writer import Recorder

log = logging.getLogger("coaxgcs.console")

#: How long closing waits for a start still under way (a SITL's READY wait ends on its stop).
ABANDON_WAIT_S = 35.0


class StartSequence:
    """The start and what it has brought up so far (:attr:`recorder`, :attr:`link`)."""

    def __init__(
        self,
        options: EngineOptions,
        simulator: SimulatorSupervisor,
        log: EventLog,
        *,
        on_link: Callable[[LinkRunner], None],
    ) -> None:
        self._options = options
        self._simulator = simulator
        self._log = log
        #: Called with the link before it starts (listeners and subscriptions go on here).
        self._on_link = on_link
        self.recorder: Recorder | None = None
        self.link: LinkRunner | None = None
        #: Where the console connects, in words; the SITL's link once it runs.
        self.connection = options.connect or "built-in SITL"
        #: Whether the link signs, in words (the key file's name).
        self.signing = "off"
        self.closed = False
        #: The step under way, why the start failed, whether it is over.
        self._step = 0
        self._error = ""
        self._started = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self, wait: bool) -> None:
        """Bring everything up: with ``wait`` here (errors raised), without on a thread."""
        if not wait:
            self._thread = threading.Thread(
                target=self._run_reporting, name="console-start", daemon=True
            )
            self._thread.start()
            return
        try:
            self._run()
        finally:
            self._started.set()

    def abandon(self) -> None:
        """The console closes: no further step; a start under way is stopped and waited for."""
        self.closed = True
        thread = self._thread
        if thread is not None and thread.is_alive():
            self._simulator.stop()  # a SITL still starting ends its wait for READY
            thread.join(ABANDON_WAIT_S)

    def starting(self) -> bool:
        """True until the start has succeeded (a failed start stays starting)."""
        return not self._started.is_set() or bool(self._error)

    def view(self) -> StartupView:
        """How far the start has come."""
        done = self._started.is_set() and not self._error
        return StartupView(done=done, step=self._step, error=self._error)

    def _run_reporting(self) -> None:
        try:
            self._run()
        except Exception as exc:
            if not isinstance(exc, CoaxgcsError):
                log.exception("console start failed")
            self._error = str(exc) or type(exc).__name__
            self._log.add("console", f"start failed: {self._error}", 2)
            self._log.notify(f"start failed: {self._error}", "error")
        finally:
            self._started.set()

    def _run(self) -> None:
        opts = self._options
        key = None
        if opts.signing_key_path is not None:
            key = signing.load_key(opts.signing_key_path)
            self.signing = f"on ({opts.signing_key_path.name})"
        connect = opts.connect
        if connect is None:
            connect = self._simulator.launch(
                speedup=opts.sitl_speedup,
                signing_key_path=opts.signing_key_path,
                closed=lambda: self.closed,
            )
            self.connection = f"{connect} (built-in SITL)"
            self._step += 1
        if self.closed:
            raise LinkError("the console closed while starting")
        try:
            opts.log_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise LinkError(
                f"{opts.log_dir}: cannot create the log folder: {exc.strerror}"
            ) from None
        stamp = time.strftime("%Y%m%d-%H%M%S")
        self.recorder = Recorder(opts.log_dir / f"console-{stamp}.mcap")
        self._step += 1
        intervals = {
            "ATTITUDE": opts.telemetry_hz,
            "SERVO_OUTPUT_RAW": opts.telemetry_hz,
            "ATTITUDE_TARGET": min(opts.telemetry_hz, 50.0),
        }
        cfg = LinkConfig(link_timeout_s=opts.link_timeout_s, intervals_hz=intervals)
        link = LinkRunner(connect, link_config=cfg, signing_key=key)
        self.link = link
        built_in = self._simulator.sitl is not None
        record_link(link, self.recorder, sitl="true" if built_in else "unknown")
        self._on_link(link)
        link.start()
        self._step += 1
        self._log.add("console", f"connecting to {connect}; recording to {self.recorder.path}")
