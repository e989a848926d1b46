"""The console's headless core: owns the link, the recorder, the SITL and the card runs.

:class:`Engine` is handed its configuration (:class:`EngineOptions`: connection, airframe,
controller, card folder, log folder), starts (optionally) the built-in SITL, the
:class:`LinkRunner` (its own thread), the :class:`Recorder` (its own thread) and, for a card, a
:class:`~coaxgcs.console.card_run.CardRun` (its own thread). The UI calls :meth:`Engine.snapshot`
from a worker thread to get an immutable :class:`~coaxgcs.console.state.Snapshot` (views built
in :mod:`coaxgcs.console.views`) and calls the command methods, which never block: parameter
traffic and gain upload are :mod:`coaxgcs.console.param_jobs` on one job thread, reporting
through the event log and :attr:`Engine.notices`. Nothing here imports textual, so the same
engine runs under the benchmark without a UI.
"""

from __future__ import annotations

import contextlib
import logging
import queue
import signal
import threading
import time
from collections import deque
from collections.abc import Mapping
from concurrent.futures import Future
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from coaxgcs.config import CONFIG_DIR, load_airframe, load_controller
from coaxgcs.console.card_run import CardRun
from coaxgcs.console.param_jobs import ParamJobs
from coaxgcs.console.params_model import ParamModel
from coaxgcs.console.safing_run import ConsoleSafing
from coaxgcs.console.startup import engine_steps
from coaxgcs.console.state import (
    CardView,
    ControllerView,
    EventLine,
    LinkState,
    LinkView,
    RecordingView,
    SafingView,
    SimulatorView,
    Snapshot,
    StartupView,
)
from coaxgcs.console.telemetry import TelemetryStore
from coaxgcs.console.views import CardViews, enum_name, link_view
from coaxgcs.contract.profiles import profile_for_autopilot
from coaxgcs.errors import CoaxgcsError, FlightTestError, LinkError
from coaxgcs.link import signing
from coaxgcs.link.protocol import LinkConfig
from coaxgcs.link.runner import LinkRunner
from coaxgcs.recorder.tap import event_record, record_link
from coaxgcs.recorder.writer import Recorder
from coaxgcs.session.card import StepCard, load_card
from coaxgcs.session.events import Mark
from coaxgcs.session.runner import MODE_IDS
from coaxgcs.session.safing import Safing, SafingConfig
from coaxgcs.wire.codec import mavlink
from coaxgcs.wire.events import LinkLost, LinkRegained, ModeChanged, StatusText, VehicleFound
from controller.params import Airframe, ControllerConfig

log = logging.getLogger("coaxgcs.console")

CARD_DIR = CONFIG_DIR / "cards"
MAX_EVENTS = 500
#: Lines of a dead simulator's stderr kept for the banner and the log.
STDERR_TAIL_LINES = 4


@dataclass(frozen=True)
class EngineOptions:
    """How the console connects and records."""

    connect: str | None = None  # None: start the built-in SITL on a free loopback port
    card_path: Path | None = None
    signing_key_path: Path | None = None
    log_dir: Path = Path("logs")
    telemetry_hz: float = 100.0
    link_timeout_s: float = 3.0
    sitl_speedup: float = 1.0
    #: Abort outside a card: "disarm" (hold, then disarm) or "hold". None: disarm on the
    #: built-in SITL, hold on a real vehicle (which may be in the air).
    abort_action: str | None = None
    figures: bool = True
    plot_window_s: float = 10.0
    #: Safing outside a card: how long HOLD/DISARM are re-sent, unconfirmed, before the console
    #: says the vehicle's state is unknown (s).
    safing_give_up_s: float = 30.0
    #: The airframe and controller configuration cards are flown and gains uploaded with
    #: (validated where they were read; the defaults are the repository's configs).
    airframe: Airframe = field(default_factory=load_airframe)
    controller: ControllerConfig = field(default_factory=load_controller)
    #: Where the card screen lists cards from.
    card_dir: Path = CARD_DIR


class Engine:
    """The console's core; see the module docstring. Call :meth:`start`, then :meth:`close`."""

    def __init__(self, options: EngineOptions) -> None:
        self.options = options
        self.telemetry = TelemetryStore(options.plot_window_s)
        self.sitl: Any = None
        self.link: LinkRunner | None = None
        self.recorder: Recorder | None = None
        self.card: StepCard | None = None
        self.card_path = ""
        self.card_error = ""
        self.run: CardRun | None = None
        #: Safing outside a card (abort, quit or a lost link while armed); None when idle.
        self.safing: ConsoleSafing | None = None
        self.params = ParamModel()
        self.notices: queue.SimpleQueue[tuple[str, str]] = queue.SimpleQueue()  # (severity, text)
        self._events: deque[EventLine] = deque(maxlen=MAX_EVENTS)
        self._events_lock = threading.Lock()
        self._link_events: queue.SimpleQueue[tuple[int, Any]] | None = None
        self.jobs = ParamJobs(
            self.params,
            require_link=self._require_link,
            event=self.event,
            notify=self.notify,
            airframe=options.airframe,
            controller=options.controller,
            restore_dir=options.log_dir,
            is_sitl=lambda: self.sitl is not None,
            connection=lambda: self._connection,
        )
        self._seq = 0
        self._outages = 0
        self._link_state: LinkState = "starting"
        self._signing = "off"
        self._connection = options.connect or "built-in SITL"
        self._closed = False
        self._last_controller = ControllerView()
        self._last_card_view: CardView | None = None
        self._pending_notices: list[tuple[str, str]] = []
        self._card_drops = 0
        self._card_views = CardViews()
        #: Startup (see :meth:`startup_steps`): the step under way, why it failed, when done.
        self._startup_step = 0
        self._startup_error = ""
        self._started = threading.Event()
        self._starter: threading.Thread | None = None
        #: The built-in SITL: how it ended (when it exited unasked), restarts so far.
        self._sim_lock = threading.Lock()
        self._sim_state = "none" if options.connect else "starting"
        self._sim_exit = ""
        self._sim_stderr: tuple[str, ...] = ()
        self._sim_restarts = 0
        #: Download the parameter table when the vehicle is (next) heard: at connect, and
        #: after the simulator was restarted (its table starts afresh).
        self._download_when_heard = True
        if options.card_path is not None:
            self.choose_card(options.card_path)

    # ------------------------------------------------------------------ lifecycle

    @property
    def log_dir(self) -> Path:
        """Where the card and console logs are written (``--log-dir``)."""
        return Path(self.options.log_dir)

    def startup_steps(self) -> list[str]:
        """What :meth:`start` starts, in order (the splash lists them; no I/O)."""
        return engine_steps(self.options.connect, self.options.log_dir)

    def start(self, wait: bool = True) -> Engine:
        """Start the SITL (without ``connect``), the recorder and the link. With ``wait`` it
        returns once they run (errors raised); without, at once: the start goes on in a
        thread and :meth:`snapshot` says how far it is (``startup``) or why it failed."""
        if not wait:
            self._starter = threading.Thread(
                target=self._start_reporting, name="console-start", daemon=True
            )
            self._starter.start()
            return self
        try:
            self._start()
        finally:
            self._started.set()
        return self

    def _start_reporting(self) -> None:
        try:
            self._start()
        except Exception as exc:
            if not isinstance(exc, CoaxgcsError):
                log.exception("console start failed")
            self._startup_error = str(exc) or type(exc).__name__
            self.event("console", f"start failed: {self._startup_error}", 2)
            self.notify(f"start failed: {self._startup_error}", "error")
        finally:
            self._started.set()

    def _start(self) -> None:
        opts = self.options
        key = None
        if opts.signing_key_path is not None:
            key = signing.load_key(opts.signing_key_path)
            self._signing = f"on ({opts.signing_key_path.name})"
        connect = opts.connect
        if connect is None:
            from coaxgcs.sitl.launcher import SitlProcess

            self.event("console", "starting the built-in SITL on a free loopback port")
            sitl = SitlProcess(
                "udpin:127.0.0.1:0",
                speedup=opts.sitl_speedup,
                signing_key=opts.signing_key_path,
            )
            self.sitl = sitl  # before it runs: close() stops a SITL still starting
            if self._closed:
                raise LinkError("the console closed while starting")
            sitl.start()
            with self._sim_lock:
                self._sim_state = "running"
            connect = sitl.gcs_link
            self._connection = f"{connect} (built-in SITL)"
            self._startup_step += 1
        if self._closed:
            raise LinkError("the console closed while starting")
        try:
            opts.log_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise LinkError(
                f"{opts.log_dir}: cannot create the log folder: {exc.strerror}"
            ) from None
        stamp = time.strftime("%Y%m%d-%H%M%S")
        self.recorder = Recorder(opts.log_dir / f"console-{stamp}.mcap")
        self._startup_step += 1
        intervals = {
            "ATTITUDE": opts.telemetry_hz,
            "SERVO_OUTPUT_RAW": opts.telemetry_hz,
            "ATTITUDE_TARGET": min(opts.telemetry_hz, 50.0),
        }
        cfg = LinkConfig(link_timeout_s=opts.link_timeout_s, intervals_hz=intervals)
        self.link = LinkRunner(connect, link_config=cfg, signing_key=key)
        record_link(self.link, self.recorder, sitl="true" if self.sitl is not None else "unknown")
        self.telemetry.listen_to(self.link)
        self.link.add_listener(self._on_ack)
        self._link_events = self.link.subscribe()
        self.link.start()
        self._link_state = "connecting"
        self._startup_step += 1
        self.event("console", f"connecting to {connect}; recording to {self.recorder.path}")

    def starting(self) -> bool:
        """True until :meth:`start` has succeeded (a failed start stays starting: the splash
        says why)."""
        return not self._started.is_set() or bool(self._startup_error)

    def startup_view(self) -> StartupView:
        """How far the start has come."""
        done = self._started.is_set() and not self._startup_error
        return StartupView(done=done, step=self._startup_step, error=self._startup_error)

    def close(self) -> None:
        """Abort any card, stop the link, finish the log, stop the SITL."""
        if self._closed:
            return
        self._closed = True
        starter = self._starter
        if starter is not None and starter.is_alive():
            if self.sitl is not None:
                self.sitl.stop()  # a SITL still starting ends its wait for READY
            starter.join(35.0)
        if self.run is not None and not self.run.finished.is_set():
            self.run.abort("console closed")
            self.run.join(10.0)
        safing = self.safing
        if safing is not None and not safing.finished.is_set():
            # Quitting waits for it in the UI; here only what is left of a short wait.
            safing.join(5.0)
            safing.cancel()
        self.jobs.shutdown()
        if self.link is not None:
            self.link.close()
        if self.recorder is not None:
            with contextlib.suppress(CoaxgcsError):
                self.recorder.close()
        if self.sitl is not None:
            self.sitl.stop()

    # ------------------------------------------------------------------ the built-in SITL

    def _watch_simulator(self) -> None:
        """Notice the built-in SITL's end (kill -9, a crash): reap it, say how it ended and
        what it last wrote on stderr, in the log and a notification (R restarts it)."""
        sitl = self.sitl
        if sitl is None or self._closed:
            return
        with self._sim_lock:
            if self._sim_state != "running":
                return
            code = sitl.returncode  # poll(): reaps the process once it has ended
            if code is None:
                return
            status = exit_status(code)
            self._sim_exit, self._sim_stderr = status, stderr_tail(sitl)
            self._sim_state = "exited"
        sitl.kill()  # nothing left to kill: joins its stdout reader and closes the pipe
        self.event("sitl", f"the built-in SITL (pid {sitl.pid}) exited: {status}; R restarts it", 2)
        for line in self._sim_stderr:
            self.event("sitl", f"SITL stderr: {line}", 3)
        self.notify(f"SIMULATOR EXITED: {status} (R restarts it)", "error")

    def restart_simulator(self) -> None:
        """Start the built-in SITL again on the same port (returns at once; the link comes
        back by itself). Refused with ``--connect`` and while a card flies."""
        sitl = self.sitl
        if sitl is None:
            raise FlightTestError(
                f"no built-in simulator to restart: the console is connected to {self._connection}"
            )
        if self._card_flying():
            raise FlightTestError("a card is flying: not restarting the simulator (Ctrl+X aborts)")
        with self._sim_lock:
            if self._sim_state in ("starting", "restarting"):
                raise FlightTestError("the simulator is already starting")
            self._sim_state = "restarting"
        self.event("sitl", "restarting the built-in SITL", 5)
        threading.Thread(target=self._restart_simulator, args=(sitl,), daemon=True).start()

    def _restart_simulator(self, sitl: Any) -> None:
        try:
            sitl.restart()  # stops it first if it still runs; the same (resolved) port
        except CoaxgcsError as exc:
            with self._sim_lock:
                self._sim_state = "exited"
                self._sim_exit = f"restart failed: {exc}"
                self._sim_stderr = stderr_tail(sitl)
            self.event("sitl", f"the built-in SITL did not restart: {exc}", 2)
            self.notify(f"simulator restart failed: {exc}", "error")
            return
        with self._sim_lock:
            self._sim_state = "running"
            self._sim_exit, self._sim_stderr = "", ()
            self._sim_restarts += 1
        self._download_when_heard = True  # a new vehicle: its table starts afresh
        self.event("sitl", f"the built-in SITL runs again (pid {sitl.pid}) on {sitl.link}")
        self.notify("simulator restarted; the link comes back by itself")

    def simulator_view(self) -> SimulatorView:
        """The built-in SITL's state (``none`` with ``--connect``)."""
        sitl = self.sitl
        with self._sim_lock:
            return SimulatorView(
                state=self._sim_state,  # type: ignore[arg-type]
                pid=sitl.pid if sitl is not None else None,
                exit_status=self._sim_exit,
                stderr_tail=self._sim_stderr,
                restarts=self._sim_restarts,
            )

    def _download_if_due(self) -> None:
        """The parameter table, downloaded in the background once the vehicle is heard (at
        connect, and after a simulator restart), as QGroundControl does."""
        if not self._download_when_heard or self._link_state != "up":
            return
        if self.link is None or self.link.vehicle is None or self._sim_state == "restarting":
            return
        self._download_when_heard = False
        self.event("params", "downloading the parameter table (at connect)")
        self.jobs.refresh()

    # ------------------------------------------------------------------ events and notices

    def event(self, kind: str, text: str, severity: int = 6) -> None:
        """Add a line to the event log (any thread)."""
        with self._events_lock:
            self._events.append(EventLine(time.time(), kind, text, severity))

    def notify(self, text: str, severity: str = "information") -> None:
        """A notification for the UI (``information``, ``warning`` or ``error``)."""
        self.notices.put((severity, text))
        if severity == "error":
            log.error(text)

    def _on_ack(self, msg: Any, _ground_ns: int) -> None:
        if msg.get_type() != "COMMAND_ACK":
            return
        cmd = enum_name("MAV_CMD", int(msg.command))
        result = enum_name("MAV_RESULT", int(msg.result))
        ok = msg.result == mavlink.MAV_RESULT_ACCEPTED
        self.event("ack", f"{cmd}: {result}", 6 if ok else 4)

    def _on_mark(self, mark: Mark) -> None:
        # A STATUSTEXT is already a line: the link's own event (as on the card's log).
        if mark.kind != "statustext":
            self.event(mark.kind, mark.text, mark.severity)

    def mode_name(self, custom_mode: int) -> str:
        """The vehicle's mode name for ``custom_mode``, from its autopilot's profile."""
        v = self.link.vehicle if self.link is not None else None
        if v is None:
            return profile_for_autopilot(-1).mode_name(custom_mode)
        return profile_for_autopilot(v.autopilot).mode_name(custom_mode, v.mav_type)

    def _drain_link_events(self) -> None:
        q = self._link_events
        if q is None:
            return
        while True:
            try:
                ground_ns, ev = q.get_nowait()
            except queue.Empty:
                return
            if isinstance(ev, VehicleFound):
                self._link_state = "up"
            elif isinstance(ev, LinkLost):
                self._link_state = "lost"
                self._outages += 1
                self.notify(f"LINK LOST: no heartbeat for {ev.silence_s:.1f} s", "error")
                if self.telemetry.vehicle.armed and not self._card_flying():
                    # Armed between cards: safe it as an abort would, re-sent until the
                    # vehicle, heard again, confirms (its own failsafe may act first).
                    self._start_safing("link lost while armed")
            elif isinstance(ev, LinkRegained):
                self._link_state = "up"
                self.notify(f"link back after {ev.outage_s:.1f} s", "information")
            rec = event_record(ev)
            if isinstance(ev, ModeChanged) and rec is not None:
                state = "armed" if ev.armed else "disarmed"
                rec = {**rec, "text": f"{state}, {self.mode_name(ev.custom_mode)}"}
            if rec is not None:
                kind = "statustext" if isinstance(ev, StatusText) else rec["kind"]
                with self._events_lock:
                    self._events.append(
                        EventLine(ground_ns / 1e9, kind, rec["text"], int(rec["severity"]))
                    )

    # ------------------------------------------------------------------ commands (non-blocking)

    def _require_link(self) -> LinkRunner:
        if self.link is None or self.link.vehicle is None:
            raise LinkError("no vehicle yet: the link has not heard a heartbeat")
        return self.link

    def arm(self) -> None:
        """Arm in the current mode (the UI asked the operator first)."""
        if self.run is not None and self.run.session.phase.value not in ("idle", "done"):
            raise FlightTestError("a card is running: it arms by itself")
        if self.safing is not None and not self.safing.finished.is_set():
            raise FlightTestError("the console is still safing the vehicle: not arming")
        self._require_link().command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        self.event("command", "arm requested")

    def disarm(self) -> None:
        """Disarm."""
        self._require_link().command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)
        self.event("command", "disarm requested")

    def set_mode(self, mode: str) -> None:
        """Switch to a contract mode by name (``neutral``, ``onboard``, ``offboard``, ``hold``)."""
        if mode not in MODE_IDS:
            raise FlightTestError(f"unknown mode {mode!r}; expected one of {', '.join(MODE_IDS)}")
        self._require_link().command_long(
            mavlink.MAV_CMD_DO_SET_MODE,
            float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
            float(MODE_IDS[mode]),
        )
        self.event("command", f"mode {mode} requested")

    def _card_flying(self) -> bool:
        run = self.run
        return (
            run is not None
            and not run.finished.is_set()
            and run.session.phase.value in ("arming", "settling", "running", "safing")
        )

    def _abort_disarms(self) -> bool:
        action = self.options.abort_action or ("disarm" if self.sitl is not None else "hold")
        return action == "disarm"

    def _start_safing(self, reason: str) -> ConsoleSafing | None:
        """HOLD (+ DISARM) re-sent until confirmed; the safing already running if there is one."""
        link = self.link
        if link is None or link.vehicle is None:
            return None
        if self.safing is not None and not self.safing.finished.is_set():
            return self.safing
        disarm = self._abort_disarms()
        hold = self._safe_mode_name()
        self.event("safing", f"{reason}: {hold}{' + DISARM' if disarm else ''} until confirmed", 4)
        self.safing = ConsoleSafing(
            link,
            disarm=disarm,
            config=SafingConfig(give_up_s=self.options.safing_give_up_s),
            on_done=self._safing_done,
        ).start()
        return self.safing

    def _safe_mode_name(self) -> str:
        """The vehicle's own name of the safe state: HOLD on this SITL, LAND on ArduPilot."""
        v = self.link.vehicle if self.link is not None else None
        return profile_for_autopilot(-1 if v is None else v.autopilot).safe_mode_name

    def _safing_done(self, safing: Safing) -> None:
        self.event("safing", safing.summary, 6 if safing.confirmed else 2)
        if safing.confirmed:
            self.notify(f"safe state: {safing.summary}")
        else:
            self.notify(f"SAFE STATE NOT CONFIRMED: {safing.summary}", "error")

    def abort(self, reason: str = "operator abort (console)") -> str:
        """Stop the card and off-board commands and put the vehicle in its safe state.

        Never raises: an abort must always do as much as it can. Returns one line saying what
        was actually sent and to whom (the outcome follows as a notification once the vehicle
        confirms it or the safing gives up).
        """
        run = self.run
        flying = self._card_flying()
        if not flying:  # a flying card's session logs its own abort line with the reason
            self.event("abort", reason, 2)
        stopped = ""
        if run is not None and not run.finished.is_set():
            run.abort(reason)
            stopped = f"card {run.card.name!r} stopped; "
        link = self.link
        vehicle = link.vehicle if link is not None else None
        if vehicle is None:
            text = f"ABORT: {stopped}nothing sent: no vehicle heard yet on {self._connection}"
            self.event("abort", text, 2)
            return text
        who = f"vehicle {vehicle.system_id}/{vehicle.component_id} on {self._connection}"
        into = "" if link is not None and link.link_up else " (into a LOST link)"
        give_up = f"{self.options.safing_give_up_s:g} s"
        hold = self._safe_mode_name()
        if flying:
            what = f"{hold} + DISARM" if run is not None and run.card.on_abort == "disarm" else hold
            text = (f"ABORT: {stopped}the card's safing sends {what} to {who}{into}, again until "
                    "the vehicle confirms it")  # fmt: skip
        else:
            safing = self._start_safing(reason)
            if safing is None:
                text = f"ABORT: {stopped}nothing sent: no link"
            else:
                what = f"{hold} + DISARM" if safing.safing.disarm else hold
                text = (f"ABORT: {stopped}{what} sent to {who}{into}, re-sent until the vehicle "
                        f"confirms it (up to {give_up})")  # fmt: skip
        self.event("abort", text, 2)
        return text

    def safing_view(self) -> SafingView:
        """The console's safing outside a card: running, or how the last one ended."""
        safing = self.safing
        if safing is None:
            return SafingView()
        active = not safing.finished.is_set()
        return SafingView(active, safing.safing.summary, safing.safing.confirmed)

    # ------------------------------------------------------------------ cards

    def card_files(self) -> list[Path]:
        """The cards in ``configs/cards/``."""
        return sorted(self.options.card_dir.glob("*.toml"))

    def choose_card(self, path: Path | str) -> StepCard:
        """Load and validate a card (:class:`ConfigError` naming file and key if bad)."""
        try:
            card = load_card(path)
        except CoaxgcsError as exc:
            self.card_error = str(exc)
            raise
        self.card, self.card_path, self.card_error = card, str(path), ""
        self._last_card_view = None
        self.event("card", f"card {card.name!r} chosen ({path})")
        return card

    def start_card(self) -> None:
        """Fly the chosen card (the UI asked the operator first); preflight runs first."""
        if self.card is None:
            raise FlightTestError("choose a card first")
        if self.run is not None and not self.run.finished.is_set():
            raise FlightTestError("a card is already running")
        link = self._require_link()
        # Every refusal that needs no I/O comes before anything changes on the vehicle (a card's
        # preflight uploads gains and sets the disturbance before it judges the vehicle's state).
        if not link.link_up:
            raise FlightTestError("the link is down: not starting")
        if self.safing is not None and not self.safing.finished.is_set():
            raise FlightTestError("the console is still safing the vehicle: not starting")
        if self.telemetry.vehicle.armed:
            raise FlightTestError(
                "vehicle already armed: not starting (nothing was sent; disarm it first, D)"
            )
        table = self.params.view()
        if table.downloading:
            # The preflight times the control loop on the link; a table streaming in at once
            # would make it refuse the card, or time a loop busier than the flight's.
            raise FlightTestError(
                f"the parameter table is still downloading ({table.received}/"
                f"{table.total or '?'}): start the card once it is done"
            )
        card = self.card
        stamp = time.strftime("%Y%m%d-%H%M%S")
        log_path = self.options.log_dir / f"{card.name}-{stamp}.mcap"
        self.telemetry.external_reference = card.mode == "offboard"
        airframe, controller = self.options.airframe, self.options.controller
        self.run = CardRun(
            link,
            card,
            self.card_path,
            log_path=log_path,
            airframe=airframe,
            controller_config=controller,
            on_mark=self._on_mark,
            on_reference=self.telemetry.add_reference,
            on_done=self._card_done,
            figures=self.options.figures,
        )
        self._last_card_view = None
        self.run.start()
        self.event("card", f"card {card.name!r} started; log {log_path}")

    def recorder_drops(self) -> int:
        """Records dropped so far by the console log and every card log."""
        total = self._card_drops
        if self.recorder is not None:
            total += self.recorder.dropped
        run = self.run
        if run is not None and not run.finished.is_set():
            total += run.recorder.dropped
        return total

    def _card_done(self, run: CardRun) -> None:
        self._card_drops += run.recorder.dropped
        self.telemetry.external_reference = False
        if run.error:
            self.notify(f"card: {run.error}", "error")
        res = run.result
        if res is not None:
            sev = "information" if res.outcome == "completed" else "warning"
            safe = ""
            if res.safe_state:
                safe = f"; {res.safe_state}"
                if not res.safe_confirmed:
                    sev = "error"
            self.notify(f"card {run.card.name!r}: {res.outcome}: {res.reason}{safe}", sev)
        if run.figure_error:
            self.notify(run.figure_error, "warning")
        for p in run.figure_paths:
            self.event("figure", f"Figure 9: {p}")

    # ------------------------------------------------------------------ parameters (jobs)

    def refresh_params(self) -> Future[Any]:
        """Download the whole parameter table (job; see :class:`ParamJobs`)."""
        return self.jobs.refresh()

    def upload_params(self, values: Mapping[str, float]) -> Future[Any]:
        """Range-check, then set with read-back (job)."""
        return self.jobs.upload(values)

    def upload_gains(self) -> Future[Any]:
        """Upload the controller config's gains to the vehicle and switch (job)."""
        return self.jobs.upload_gains()

    def save_params(self, path: Path | str) -> None:
        """Write the downloaded table to a ``.parm`` file."""
        self.jobs.save(path)

    def diff_params(self, path: Path | str) -> list[str]:
        """The differences from the vehicle's table to a ``.parm`` file, one per line."""
        return self.jobs.diff(path)

    def load_params(self, path: Path | str) -> Future[Any]:
        """Upload every value of a ``.parm`` file that differs from the vehicle (job)."""
        return self.jobs.load(path)

    # ------------------------------------------------------------------ snapshot (any thread)

    def snapshot(self) -> Snapshot:
        """Everything the console shows now (cheap: copies, no I/O)."""
        self._drain_link_events()
        self._watch_simulator()
        self._download_if_due()
        while True:
            try:
                sev, text = self.notices.get_nowait()
            except queue.Empty:
                break
            self._pending_notices.append((sev, text))
        self._seq += 1
        with self._events_lock:
            # Marks arrive at once, link events when drained: order by time for the log.
            events = tuple(sorted(self._events, key=lambda e: e.unix_s))
        rec = self.recorder
        recording = RecordingView()
        source = (
            self.run.recorder if self.run is not None and not self.run.finished.is_set() else rec
        )
        if source is not None:
            st = source.stats()
            recording = RecordingView(
                str(source.path), st.bytes_written, st.written, st.dropped, st.queued
            )
        return Snapshot(
            seq=self._seq,
            link=self._link_view(),
            vehicle=self.telemetry.vehicle,
            plots=self.telemetry.window(),
            controller=self._controller_view(),
            card=self._card_view(),
            params=self.params.view(),
            recording=recording,
            events=events,
            busy=self.jobs.busy,
            safing=self.safing_view(),
            startup=self.startup_view(),
            simulator=self.simulator_view(),
        )

    def take_notices(self) -> list[tuple[str, str]]:
        """Notifications gathered by :meth:`snapshot` since the last call."""
        out, self._pending_notices = self._pending_notices, []
        return out

    def _link_view(self) -> LinkView:
        return link_view(
            self.link,
            connection=self._connection,
            state=self._link_state,
            signing=self._signing,
            outages=self._outages,
        )

    def _controller_view(self) -> ControllerView:
        run = self.run
        if run is None:
            return self._last_controller
        view = run.controller_view()
        if view is None:  # an on-board card: no off-board loop, no numbers of an earlier one
            self._last_controller = ControllerView()
            return self._last_controller
        if run.finished.is_set():
            view = replace(view, active=False)
        self._last_controller = view
        return view

    def _card_view(self) -> CardView:
        card = self.card
        run = self.run
        if run is not None and (card is None or run.card is card):
            return self._card_views.flying(run)
        if card is None:
            return CardView(reason=self.card_error)
        if self._last_card_view is None:
            self._last_card_view = self._card_views.chosen(card, self.card_path)
        return self._last_card_view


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
