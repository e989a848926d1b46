"""The console app: screens, key bindings, and the worker that feeds it snapshots.

The app holds no flight logic. A thread worker asks the source (the engine) for a snapshot at
``redraw_hz`` and posts it (a newer one replaces an unhandled older one); commands go to the
source, which never blocks. Every command error becomes a notification and a line in the log
file, never a traceback on screen.

The first paint is the splash (:mod:`coaxgcs.ui.screens.splash`), within a second of start:
this module imports only Textual at first; the screens, which need numpy and the console's
state, load in a worker thread while the engine starts, and the flight screen follows.
"""

from __future__ import annotations

import asyncio
import gc
import importlib
import logging
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from textual import on, work
from textual.actions import SkipAction
from textual.app import App, SystemCommand
from textual.binding import Binding, BindingType
from textual.screen import ModalScreen, Screen
from textual.widgets import Static
from textual.worker import get_current_worker

from coaxgcs.errors import CoaxgcsError
from coaxgcs.stop_signals import STOP_SIGNALS
from coaxgcs.ui.messages import Notice, SnapshotReady
from coaxgcs.ui.screens.dialogs import ConfirmScreen, HelpScreen
from coaxgcs.ui.screens.splash import SplashScreen
from coaxgcs.ui.source import Source
from coaxgcs.wording import plural

if TYPE_CHECKING:
    from coaxgcs.console.state import Snapshot

log = logging.getLogger("coaxgcs.ui")


#: How long a thread may hold the GIL while another waits (CPython's default is 5 ms).
SWITCH_INTERVAL_S = 0.0005


def tune_interpreter() -> None:
    """Keep the UI thread from holding up the link thread (and the off-board loop on it).

    They share one interpreter. A full garbage collection of a Textual app's objects held the
    GIL for 100-280 ms here, longer than the vehicle's 100 ms off-board failsafe; freezing
    what exists and collecting young objects less often brought that to about 30 ms. And a
    control step that wants the GIL back waits up to the switch interval while the UI draws:
    5 ms by default, which was the loop's p99 latency with the UI running.
    (Running the link in its own process would remove the coupling altogether.)
    """
    gc.collect()
    gc.freeze()
    gc.set_threshold(20_000, 50, 1000)
    sys.setswitchinterval(SWITCH_INTERVAL_S)


#: The four screen keys, one footer entry ("1234 screens") so the footer fits 80 columns.
SCREENS = Binding.Group("screens", compact=True)

#: The screens' modules and classes, imported when first needed (see the module docstring).
SCREEN_CLASSES = {
    "flight": ("coaxgcs.ui.screens.flight", "FlightScreen"),
    "card": ("coaxgcs.ui.screens.card", "CardScreen"),
    "params": ("coaxgcs.ui.screens.params", "ParamsScreen"),
    "log": ("coaxgcs.ui.screens.log", "LogScreen"),
    "flights": ("coaxgcs.ui.screens.flights", "FlightsScreen"),
}

#: The actions on the vehicle, off while the built-in simulator has exited (see check_action).
VEHICLE_ACTIONS = frozenset({"arm", "disarm", "hold"})

#: Keys the help lists next to its own text (the help screen's module is shared).
MORE_HELP = "[b]R[/b] restart the exited simulator   Log: [b]K[/b] kind filter, [b]/[/b] search"


def _screen_factory(mode: str) -> Callable[[], Screen[Any]]:
    module, name = SCREEN_CLASSES[mode]

    def make() -> Screen[Any]:
        cls: type[Screen[Any]] = getattr(importlib.import_module(module), name)
        return cls()

    return make


def _import_screens() -> None:
    """Load every screen's module (numpy, the console's state): done in a worker thread while
    the splash shows, so that switching to a screen later costs no import."""
    for module, _name in SCREEN_CLASSES.values():
        importlib.import_module(module)
    importlib.import_module("coaxgcs.ui.screens.base")


class ConsoleHelpScreen(HelpScreen):
    """The help, with the keys of this module's actions and the log screen's added."""

    def on_mount(self) -> None:
        """Add :data:`MORE_HELP` above the close button."""
        dialog = self.query_one("#dialog")
        more = Static(MORE_HELP, id="help-more")
        closes = self.query("#close")
        if closes:
            dialog.mount(more, before=closes.first())
        else:
            dialog.mount(more)


class ConsoleApp(App[int]):
    """The flight-test console; see the module docstring."""

    CSS_PATH = "app.tcss"
    TITLE = "coaxgcs"
    MODES: ClassVar[dict[str, str | Callable[[], Screen[Any]]]] = {
        "splash": SplashScreen,
        **{mode: _screen_factory(mode) for mode in SCREEN_CLASSES},
    }
    #: The splash first (it imports nothing heavy); the flight screen once the engine runs.
    DEFAULT_MODE = "splash"
    #: Letter keys work in both cases (the footer and the help show them as capitals).
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("ctrl+x", "abort", "ABORT", priority=True, show=True),
        Binding("1", "switch_mode('flight')", "Flight", group=SCREENS),
        Binding("2", "switch_mode('card')", "Card", group=SCREENS),
        Binding("3", "switch_mode('params')", "Params", group=SCREENS),
        Binding("4", "switch_mode('log')", "Log", group=SCREENS),
        Binding("5", "switch_mode('flights')", "Flights", group=SCREENS),
        Binding("A,a", "arm", "Arm"),
        Binding("D,d", "disarm", "Disarm"),
        Binding("H,h", "hold", "Hold"),
        # Shown (and live) only once the built-in SITL has exited: then it is the next step.
        Binding("R,r", "restart_simulator", "Restart sim"),
        Binding("question_mark,f1", "help", "Help"),
        Binding("ctrl+t", "toggle_dark", "Light/dark", show=False),
        Binding("Q,q", "quit_console", "Quit"),
    ]

    def __init__(
        self,
        source: Source,
        *,
        redraw_hz: float = 20.0,
        on_first_paint: Callable[[], object] | None = None,
        stop_signals: bool = False,
    ) -> None:
        """``on_first_paint`` runs once the splash is on the terminal (``coaxgcs tui`` starts
        loading the engine then: its imports would compete with the first paint for the
        interpreter). With ``stop_signals`` (the real console, not a test's pilot) SIGTERM,
        SIGHUP and SIGINT are a quit: see :meth:`stop_signal`."""
        super().__init__()
        self.source = source
        self.redraw_hz = redraw_hz
        self._on_first_paint = on_first_paint
        self._stop_signals = stop_signals
        #: The stop signal that arrived first ("SIGTERM"; None: none).
        self.stopped_by: str | None = None
        self._snapshot: Snapshot | None = None
        self.redraws = 0
        #: The screens' modules are loaded (a worker does it while the splash shows).
        self._screens_ready = threading.Event()
        #: When the splash was first drawn, and when it gave way to the flight screen
        #: (monotonic s; None: not (yet)); the first-paint test reads them.
        self.splash_painted_at: float | None = None
        self.flight_shown_at: float | None = None
        #: What the source's start had reached when the splash was first drawn.
        self.starting_at_first_paint: bool | None = None
        #: Bumped by every abort: a confirmation asked before it is void (its "y" does nothing).
        self.abort_generation = 0
        #: Quitting once the vehicle is safe (confirmed, or the safing gave up).
        self.quitting = False

    @property
    def snapshot(self) -> Snapshot:
        """The latest snapshot drawn (an empty one before the first)."""
        if self._snapshot is None:
            from coaxgcs.console.state import Snapshot

            self._snapshot = Snapshot()
        return self._snapshot

    async def on_mount(self) -> None:
        """A started source: straight to the flight screen. One still starting: the splash
        (already the screen) until it runs, while the screens load in a worker thread."""
        if self._stop_signals:
            loop = asyncio.get_running_loop()
            for sig in STOP_SIGNALS:
                loop.add_signal_handler(sig, self.stop_signal, sig)
        if not self.source.starting():
            _import_screens()
            self._screens_ready.set()
            await self._show_flight()
        else:
            splash = self.screen
            if isinstance(splash, SplashScreen):
                splash.steps = list(self.source.startup_steps())
                splash.show_steps()
            # Everything else once the splash is drawn: the workers' imports (numpy, the
            # console's state) would hold the interpreter the first paint needs.
            self.call_after_refresh(self._splash_painted)
            return
        self.pump()

    def _splash_painted(self) -> None:
        self.splash_painted_at = time.monotonic()
        self.starting_at_first_paint = self.source.starting()
        if self._on_first_paint is not None:
            self._on_first_paint()
        self.load_screens()
        self.pump()

    @work(thread=True, exclusive=True, group="load")
    def load_screens(self) -> None:
        """Thread worker: import the screens' modules (see :func:`_import_screens`)."""
        _import_screens()
        self._screens_ready.set()

    async def _show_flight(self) -> None:
        await self.switch_mode("flight")
        self.flight_shown_at = time.monotonic()
        # Freeze what exists now (the screens, the engine's modules) for the collector.
        tune_interpreter()

    @work(thread=True, exclusive=True, group="pump")
    def pump(self) -> None:
        """Thread worker: snapshot, post, sleep; it only posts messages."""
        worker = get_current_worker()
        period = 1.0 / self.redraw_hz
        while not worker.is_cancelled:
            started = time.monotonic()
            try:
                snap = self.source.snapshot()
                notices = self.source.take_notices()
            except Exception:  # a bug in the core must not kill the console's feed
                log.exception("snapshot failed")
                time.sleep(period)
                continue
            self.post_message(SnapshotReady(snap))
            for severity, text in notices:
                self.post_message(Notice(severity, text))
            time.sleep(max(0.0, period - (time.monotonic() - started)))

    @on(SnapshotReady)
    async def _draw(self, message: SnapshotReady) -> None:
        from coaxgcs.ui.screens.base import ConsoleScreen

        if (
            self.current_mode == "splash"
            and message.snapshot.startup.done
            and self._screens_ready.is_set()
        ):
            await self._show_flight()  # before the snapshot is kept: it is drawn there
        exited = self._snapshot is not None and self._snapshot.simulator.exited
        self._snapshot = message.snapshot
        self.redraws += 1
        if message.snapshot.simulator.exited != exited:
            self.refresh_bindings()  # R (restart the simulator) comes or goes in the footer
        if self.quitting and not (self.snapshot.safing.active or self.snapshot.card.running):
            safing = self.snapshot.safing
            self.exit(0 if safing.confirmed or not safing.summary else 3)
            return
        for screen in reversed(self.screen_stack):
            if isinstance(screen, ConsoleScreen | SplashScreen):
                try:
                    screen.show(message.snapshot)
                except Exception as exc:
                    self._report(exc, "drawing")
                break

    @on(Notice)
    def _notice(self, message: Notice) -> None:
        sev = (
            message.severity
            if message.severity in ("information", "warning", "error")
            else "information"
        )
        self.notify(message.text, severity=sev, timeout=8 if sev == "error" else 5)  # type: ignore[arg-type]

    def _report(self, exc: BaseException, what: str) -> None:
        if isinstance(exc, CoaxgcsError):
            self.notify(str(exc), severity="error", timeout=8)
            log.warning("%s: %s", what, exc)
        else:
            self.notify(
                f"{what}: internal error {type(exc).__name__}: {exc} (see the log file)",
                severity="error",
                timeout=10,
            )
            log.exception("%s failed", what)

    def _safely(self, what: str, fn: Callable[[], Any]) -> Any:
        try:
            return fn()
        except Exception as exc:
            self._report(exc, what)
            return None

    def _confirm(self, question: str, detail: str, then: Callable[[], object]) -> None:
        asked_in = self.abort_generation

        def answered(yes: bool | None) -> None:
            if yes and asked_in == self.abort_generation:
                self._safely(question, then)

        self.push_screen(ConfirmScreen(question, detail), answered)

    def _close_dialogs(self) -> None:
        """Pop every dialog of the current screen stack (their answers are never delivered)."""
        while len(self.screen_stack) > 1 and isinstance(self.screen, ModalScreen):
            self.pop_screen()

    # ------------------------------------------------------------------ actions

    def action_abort(self) -> None:
        """Abort: from every screen, in every state, no question asked. Every dialog closes and
        every pending confirmation is void (a "y" after Ctrl+X starts nothing)."""
        self.abort_generation += 1
        self._close_dialogs()
        text = self._safely("abort", lambda: self.source.abort("operator abort (Ctrl+X)"))
        # Say what was sent and to whom; the vehicle's confirmation follows as its own notice.
        self.notify(text or "ABORT: failed (see the log file)", severity="warning", timeout=10)

    def action_arm(self) -> None:
        """Arm, after confirmation."""
        self._confirm(
            "Arm the vehicle?", "Props spin up. Ctrl+X aborts at any time.", self.source.arm
        )

    def action_disarm(self) -> None:
        """Disarm, after confirmation: a flying vehicle falls."""
        self._confirm(
            "Disarm the vehicle?",
            "The motors stop at once: a flying vehicle falls. Ctrl+X holds level instead.",
            self.source.disarm,
        )

    def action_hold(self) -> None:
        """Level hold mode."""
        self._safely("hold", lambda: self.source.set_mode("hold"))

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        """``R`` (restart the simulator) is live, and in the footer, once the built-in SITL
        has exited (the palette's Restart simulator asks first otherwise); arm, disarm and
        hold are not then (there is no vehicle)."""
        exited = self._snapshot is not None and self._snapshot.simulator.exited
        if action == "restart_simulator":
            return exited
        # No vehicle to arm, disarm or hold: their place in the footer goes to R (with all
        # three the footer overflowed 80 columns); Ctrl+X stays.
        return not (action in VEHICLE_ACTIONS and exited)

    def action_restart_simulator(self) -> None:
        """Start the built-in SITL again (it has exited: nothing to ask)."""
        if not self.snapshot.simulator.exited:
            raise SkipAction()
        self._safely("restart", self.source.restart_simulator)

    def restart_simulator_asking(self) -> None:
        """The palette's Restart simulator: asks first while it still runs."""
        sim = self.snapshot.simulator
        if sim.state == "none":
            self.notify("no built-in simulator: the console was started with --connect",
                        severity="warning")  # fmt: skip
        elif sim.exited:
            self._safely("restart", self.source.restart_simulator)
        else:
            self._confirm(
                "Restart the built-in simulator?",
                "It stops and starts afresh on the same port: the vehicle disappears for a "
                "moment and comes back disarmed, with its default parameters.",
                self.source.restart_simulator,
            )

    def action_start_card(self) -> None:
        """Start the chosen card, after confirmation; preflight runs before anything arms."""
        card = self.snapshot.card
        if not card.name:
            self.notify("choose a card first (2: card screen, Enter)", severity="warning")
            return
        if card.running:
            self.notify("a card is already running", severity="warning")
            return
        detail = (
            f"{card.mode}, {card.end_s:.1f} s, {plural(len(card.maneuvers), 'maneuver')}. "
            "Preflight runs first; the vehicle arms only if every check passes."
        )
        self._confirm(f"Start card {card.name!r}?", detail, self.source.start_card)

    def choose_card(self, path: Path) -> None:
        """Load a card (errors name the file and key)."""
        self._safely("card", lambda: self.source.choose_card(path))

    def action_refresh_params(self) -> None:
        """Download the parameter table."""
        self._safely("parameters", self.source.refresh_params)

    def upload_params(self, values: Mapping[str, float]) -> None:
        """Upload staged values with read-back."""
        self._safely("upload", lambda: self.source.upload_params(values))

    def action_upload_gains(self) -> None:
        """Upload the controller config's gains, after confirmation."""
        self._confirm(
            "Upload the controller gains?",
            "From configs/controller.toml, verified, then switched with CTRL_REV.",
            lambda: self.source.upload_gains(),
        )

    def save_params(self, path: str) -> None:
        """Save the table to a file."""
        if self._safely("save", lambda: self.source.save_params(path)) is None:
            self.notify(f"saved {path}")

    def load_params(self, path: str) -> None:
        """Upload a file's differing values."""
        self._safely("load", lambda: self.source.load_params(path))

    def diff_params(self, path: str) -> None:
        """The differences against a file: in the log (4, kind params), flagged values outside
        their range, and a notification with the first lines."""
        lines = self._safely("diff", lambda: self.source.diff_params(path))
        if lines is not None:
            text = "\n".join(lines[:15]) + (
                f"\n… {len(lines) - 15} more" if len(lines) > 15 else ""
            )
            flagged = sum("OUT OF RANGE" in line or "INVALID" in line for line in lines)
            warn = f"; {flagged} OUTSIDE THEIR RANGE" if flagged else ""
            self.notify(
                text or "no differences",
                title=f"diff {path}: {plural(len(lines), 'line')}{warn} (all in the log, 4)",
                severity="warning" if flagged else "information",
                timeout=15,
            )

    def action_help(self) -> None:
        """The help screen."""
        if not isinstance(self.screen, HelpScreen):
            self.push_screen(ConsoleHelpScreen())

    def action_toggle_dark(self) -> None:
        """Light or dark."""
        self.theme = "textual-light" if self.current_theme.dark else "textual-dark"

    def action_quit_console(self) -> None:
        """Quit; asks first while armed or flying. Yes aborts: the card stops, the safe state is
        sent until the vehicle confirms it (or the safing gives up), and then the console ends."""
        s = self.snapshot
        if s.vehicle.armed or s.card.running or s.safing.active:
            self._confirm(
                "Quit? This aborts the card and leaves the vehicle in its safe state.",
                "HOLD (and DISARM on the SITL or per the card) are sent until the vehicle "
                "confirms them; the console closes then.",
                self._quit_safely,
            )
        else:
            self.exit(1 if s.startup.error else 0)

    def _quit_safely(self) -> None:
        text = self._safely("quit", lambda: self.source.abort("operator quit while armed"))
        self.notify(f"{text or 'ABORT failed'}; quitting once the vehicle confirms",
                    severity="warning", timeout=30)  # fmt: skip
        self.quitting = True  # _draw exits once nothing is safing any more

    def stop_signal(self, sig: int) -> None:
        """``kill`` (SIGTERM), a closed terminal (SIGHUP), ``kill -INT``: a quit that does not
        ask. While armed, flying or safing it aborts with the signal's name as the reason, the
        screen showing the safing until the vehicle confirms (or the safing gives up), as a
        confirmed quit does; otherwise the console ends at once. A second signal ends it at
        once whatever the state (the engine process still aborts and safes as it closes)."""
        name = signal.Signals(sig).name
        log.warning("%s received", name)
        if self.stopped_by is not None:
            self.exit(3)
            return
        self.stopped_by = name
        s = self.snapshot
        if not (s.vehicle.armed or s.card.running or s.safing.active):
            self.exit(1 if s.startup.error else 0)
            return
        text = self._safely("stop", lambda: self.source.abort(f"operator abort ({name})"))
        self.notify(f"{name}: {text or 'ABORT failed'}; quitting once the vehicle confirms",
                    severity="warning", timeout=30)  # fmt: skip
        self.quitting = True

    async def action_quit(self) -> None:
        """Textual's quit (the command palette's Quit, Ctrl+Q) goes through the same question."""
        self.action_quit_console()

    def get_system_commands(self, screen: Screen[Any]) -> Iterable[SystemCommand]:
        """The command palette: the console's actions next to Textual's own (whose Quit is
        replaced by the console's, which asks while armed)."""
        for command in super().get_system_commands(screen):
            if command.title != "Quit":
                yield command
        yield SystemCommand("Quit", "Quit the console (asks while armed)", self.action_quit_console)
        yield SystemCommand("ABORT", "Stop the card, vehicle to its safe state", self.action_abort)
        yield SystemCommand("Arm", "Arm the vehicle (asks first)", self.action_arm)
        yield SystemCommand("Disarm", "Disarm the vehicle", self.action_disarm)
        yield SystemCommand("Hold", "Level hold mode", self.action_hold)
        yield SystemCommand(
            "Start card", "Fly the chosen card (asks first)", self.action_start_card
        )
        yield SystemCommand("Refresh parameters", "Download the table", self.action_refresh_params)
        yield SystemCommand(
            "Restart simulator", "Start the built-in SITL again (asks while it runs)",
            self.restart_simulator_asking,
        )  # fmt: skip
        yield SystemCommand(
            "Upload gains", "Controller gains to the vehicle", self.action_upload_gains
        )
        yield SystemCommand("Help", "Keys and what abort does", self.action_help)
