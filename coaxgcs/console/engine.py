"""The console's headless core: the coordinator of its link, logs, simulator and card runs.

:class:`Engine` is handed its configuration (:class:`~coaxgcs.console.options.EngineOptions`)
and gives each of its jobs to a module of its own: the start (:mod:`.start_sequence`: the
built-in SITL, the console log, the link), the simulator's supervision and restart
(:mod:`.simulator`), the link's state and events (:mod:`.link_events`), the event log and
notifications (:mod:`.event_log`), the cards and their runs (:mod:`.cards`), safing outside a
card (:mod:`.safing_run`), parameter traffic and the download at connect (:mod:`.param_jobs`,
one job thread). The engine wires them, judges the commands that need several of them, and
builds the immutable :class:`~coaxgcs.console.state.Snapshot` the UI asks for from a worker
thread. Its commands never block; nothing here imports textual (the benchmark runs it bare).
"""

from __future__ import annotations

import contextlib
from collections.abc import Mapping
from concurrent.futures import Future
from pathlib import Path
from typing import Any

from coaxgcs.console.card_run import CardRun
from coaxgcs.console.cards import CardDesk
from coaxgcs.console.event_log import EventLog
from coaxgcs.console.link_events import LinkWatch
from coaxgcs.console.options import EngineOptions
from coaxgcs.console.param_jobs import ParamJobs
from coaxgcs.console.params_model import ParamModel
from coaxgcs.console.safing_run import ConsoleSafing, SafingDesk, safe_mode_name
from coaxgcs.console.simulator import SimulatorSupervisor
from coaxgcs.console.start_sequence import StartSequence
from coaxgcs.console.startup import engine_steps
from coaxgcs.console.state import RecordingView, SafingView, SimulatorView, Snapshot, StartupView
from coaxgcs.console.telemetry import TelemetryStore
from coaxgcs.console.views import link_view
from coaxgcs.errors import CoaxgcsError, FlightTestError, LinkError
from coaxgcs.link.runner import LinkRunner
from coaxgcs.recorder.writer import Recorder
from coaxgcs.session.autopilot_vehicle import MODE_IDS
from coaxgcs.session.card import StepCard
from coaxgcs.wire.codec import mavlink


class Engine:
    """The console's core; see the module docstring. Call :meth:`start`, then :meth:`close`."""

    def __init__(self, options: EngineOptions) -> None:
        self.options = options
        self.telemetry = TelemetryStore(options.plot_window_s)
        self.params = ParamModel()
        self.log = EventLog()
        self.jobs = ParamJobs(
            self.params,
            require_link=self._require_link,
            event=self.event,
            notify=self.notify,
            airframe=options.airframe,
            controller=options.controller,
            restore_dir=options.log_dir,
            is_sitl=lambda: self.sitl is not None,
            connection=lambda: self._start_sequence.connection,
        )
        self.simulator = SimulatorSupervisor(
            built_in=options.connect is None,
            event=self.event,
            notify=self.notify,
            on_restarted=self.jobs.download_when_heard_again,
        )
        self.link_watch = LinkWatch(self.log, on_lost=self._on_link_lost)
        self._start_sequence = StartSequence(
            options, self.simulator, self.log, on_link=self._wire_link
        )
        self.cards = CardDesk(
            self.log,
            self.telemetry,
            card_dir=options.card_dir,
            log_dir=options.log_dir,
            airframe=options.airframe,
            controller=options.controller,
            figures=options.figures,
        )
        #: Safing outside a card (abort, quit or a lost link while armed).
        self.safings = SafingDesk(
            give_up_s=options.safing_give_up_s,
            disarms=self._abort_disarms,
            event=self.event,
            notify=self.notify,
        )
        self._seq = 0
        self._closed = False
        if options.card_path is not None:
            self.choose_card(options.card_path)

    # ------------------------------------------------------------------ what it holds

    @property
    def sitl(self) -> Any:
        """The built-in SITL's process (None with ``--connect``, or before it is launched)."""
        return self.simulator.sitl

    @property
    def link(self) -> LinkRunner | None:
        """The link, once the start has made it."""
        return self._start_sequence.link

    @property
    def recorder(self) -> Recorder | None:
        """The console's own log, once the start has opened it."""
        return self._start_sequence.recorder

    @property
    def run(self) -> CardRun | None:
        """The last card run (flying or finished); None before the first."""
        return self.cards.run

    @property
    def safing(self) -> ConsoleSafing | None:
        """Safing outside a card (abort, quit or a lost link while armed); None when idle."""
        return self.safings.current

    @property
    def log_dir(self) -> Path:
        """Where the card and console logs are written (``--log-dir``)."""
        return Path(self.options.log_dir)

    # ------------------------------------------------------------------ lifecycle

    def startup_steps(self) -> list[str]:
        """What :meth:`start` starts, in order (the splash lists them; no I/O)."""
        return engine_steps(self.options.connect, self.options.log_dir)

    def start(self, wait: bool = True) -> Engine:
        """Start the SITL (without ``connect``), the recorder and the link. With ``wait`` it
        returns once they run (errors raised); without, at once: the start goes on in a
        thread and :meth:`snapshot` says how far it is (``startup``) or why it failed."""
        self._start_sequence.start(wait)
        return self

    def _wire_link(self, link: LinkRunner) -> None:
        self.telemetry.listen_to(link)
        self.link_watch.attach(link)

    def starting(self) -> bool:
        """True until :meth:`start` has succeeded (a failed start stays starting: the splash
        says why)."""
        return self._start_sequence.starting()

    def startup_view(self) -> StartupView:
        """How far the start has come."""
        return self._start_sequence.view()

    def close(self) -> None:
        """Abort any card, stop the link, finish the log, stop the SITL."""
        if self._closed:
            return
        self._closed = True
        self._start_sequence.abandon()
        run = self.run
        if run is not None and not run.finished.is_set():
            run.abort("console closed")
            run.join(10.0)
        self.safings.close()
        self.jobs.shutdown()
        if self.link is not None:
            self.link.close()
        if self.recorder is not None:
            with contextlib.suppress(CoaxgcsError):
                self.recorder.close()
        self.simulator.stop()

    # ------------------------------------------------------------------ the built-in SITL

    def restart_simulator(self) -> None:
        """Start the built-in SITL again on the same port (returns at once; the link comes
        back by itself). Refused with ``--connect`` and while a card flies."""
        self.simulator.restart(
            connection=self._start_sequence.connection, card_flying=self.cards.flying()
        )

    def simulator_view(self) -> SimulatorView:
        """The built-in SITL's state (``none`` with ``--connect``)."""
        return self.simulator.view()

    # ------------------------------------------------------------------ events and notices

    def event(self, kind: str, text: str, severity: int = 6) -> None:
        """Add a line to the event log (any thread)."""
        self.log.add(kind, text, severity)

    def notify(self, text: str, severity: str = "information") -> None:
        """A notification for the UI (``information``, ``warning`` or ``error``)."""
        self.log.notify(text, severity)

    def take_notices(self) -> list[tuple[str, str]]:
        """Notifications gathered by :meth:`snapshot` since the last call."""
        return self.log.take_notices()

    def mode_name(self, custom_mode: int) -> str:
        """The vehicle's mode name for ``custom_mode``, from its autopilot's profile."""
        return self.link_watch.mode_name(custom_mode)

    def _on_link_lost(self) -> None:
        if self.telemetry.vehicle.armed and not self.cards.flying():
            # Armed between cards: safe it as an abort would, re-sent until the vehicle,
            # heard again, confirms (its own failsafe may act first).
            self.safings.start(self.link, "link lost while armed")

    # ------------------------------------------------------------------ commands (non-blocking)

    def _require_link(self) -> LinkRunner:
        link = self.link
        if link is None or link.vehicle is None:
            raise LinkError("no vehicle yet: the link has not heard a heartbeat")
        return link

    def arm(self) -> None:
        """Arm in the current mode (the UI asked the operator first)."""
        if self.run is not None and self.run.session.phase.value not in ("idle", "done"):
            raise FlightTestError("a card is running: it arms by itself")
        if self.safings.active():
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

    def _abort_disarms(self) -> bool:
        action = self.options.abort_action or ("disarm" if self.sitl is not None else "hold")
        return action == "disarm"

    def abort(self, reason: str = "operator abort (console)") -> str:
        """Stop the card and off-board commands and put the vehicle in its safe state.

        Never raises: an abort must always do as much as it can. Returns one line saying what
        was actually sent and to whom (the outcome follows as a notification once the vehicle
        confirms it or the safing gives up).
        """
        run = self.run
        flying = self.cards.flying()
        if not flying:  # a flying card's session logs its own abort line with the reason
            self.event("abort", reason, 2)
        stopped = ""
        if run is not None and not run.finished.is_set():
            run.abort(reason)
            stopped = f"card {run.card.name!r} stopped; "
        link = self.link
        vehicle = link.vehicle if link is not None else None
        connection = self._start_sequence.connection
        if vehicle is None:
            text = f"ABORT: {stopped}nothing sent: no vehicle heard yet on {connection}"
            self.event("abort", text, 2)
            return text
        who = f"vehicle {vehicle.system_id}/{vehicle.component_id} on {connection}"
        into = "" if link is not None and link.link_up else " (into a LOST link)"
        give_up = f"{self.options.safing_give_up_s:g} s"
        hold = safe_mode_name(link)
        if flying:
            what = f"{hold} + DISARM" if run is not None and run.card.on_abort == "disarm" else hold
            text = (f"ABORT: {stopped}the card's safing sends {what} to {who}{into}, again until "
                    "the vehicle confirms it")  # fmt: skip
        else:
            safing = self.safings.start(link, reason)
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
        return self.safings.view()

    # ------------------------------------------------------------------ cards

    def card_files(self) -> list[Path]:
        """The cards in ``configs/cards/``."""
        return self.cards.card_files()

    def choose_card(self, path: Path | str) -> StepCard:
        """Load and validate a card (:class:`ConfigError` naming file and key if bad)."""
        return self.cards.choose(path)

    def start_card(self) -> None:
        """Fly the chosen card (the UI asked the operator first); preflight runs first."""
        card = self.cards.card
        if card is None:
            raise FlightTestError("choose a card first")
        if self.cards.running():
            raise FlightTestError("a card is already running")
        link = self._require_link()
        # Every refusal that needs no I/O comes before anything changes on the vehicle (a card's
        # preflight uploads gains and sets the disturbance before it judges the vehicle's state).
        if not link.link_up:
            raise FlightTestError("the link is down: not starting")
        if self.safings.active():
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
        self.cards.fly(link, card)

    def recorder_drops(self) -> int:
        """Records dropped so far by the console log and every card log."""
        return self.cards.drops(self.recorder)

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
        self.link_watch.drain()
        if not self._closed:
            self.simulator.watch()
        self.jobs.download_if_due(heard=self.link_watch.heard() and not self.simulator.restarting)
        self.log.gather_notices()
        self._seq += 1
        return Snapshot(
            seq=self._seq,
            link=link_view(
                self.link,
                connection=self._start_sequence.connection,
                state=self.link_watch.state,
                signing=self._start_sequence.signing,
                outages=self.link_watch.outages,
            ),
            vehicle=self.telemetry.vehicle,
            plots=self.telemetry.window(),
            controller=self.cards.controller_view(),
            card=self.cards.card_view(),
            params=self.params.view(),
            recording=self._recording_view(),
            events=self.log.lines(),
            busy=self.jobs.busy,
            safing=self.safing_view(),
            startup=self.startup_view(),
            simulator=self.simulator_view(),
        )

    def _recording_view(self) -> RecordingView:
        """The log being written now: the flying card's, else the console's."""
        run = self.run
        source = run.recorder if run is not None and not run.finished.is_set() else self.recorder
        if source is None:
            return RecordingView()
        st = source.stats()
        return RecordingView(str(source.path), st.bytes_written, st.written, st.dropped, st.queued)
