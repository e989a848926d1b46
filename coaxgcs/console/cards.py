"""The console's cards: the one chosen, its run, what they look like now.

A card is chosen from a TOML file (validated where it is read; a bad one keeps its one-line
reason for the card screen) and flown as a :class:`~coaxgcs.console.card_run.CardRun` on its own
thread, once the engine has judged that nothing stands in its way. A finished run's outcome,
safe state and figures are reported as notifications and log lines; its recorder's drops are
kept in the console's count.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

from coaxgcs.console.card_run import CardRun
from coaxgcs.console.event_log import EventLog
from coaxgcs.console.state import CardView, ControllerView
from coaxgcs.console.telemetry import TelemetryStore
from coaxgcs.console.views import CardViews
from coaxgcs.errors import CoaxgcsError
from coaxgcs.link.runner import LinkRunner
from coaxgcs.recorder.writer import Recorder
from coaxgcs.session.card import StepCard, load_card
from coaxgcs.session.events import Mark
from controller.params import Airframe, ControllerConfig

#: A flying card's session phases (the vehicle may be armed and commanded).
FLYING_PHASES = ("arming", "settling", "running", "safing")


class CardDesk:
    """The chosen card and its run (:attr:`card`, :attr:`run`); see the module docstring."""

    def __init__(
        self,
        log: EventLog,
        telemetry: TelemetryStore,
        *,
        card_dir: Path,
        log_dir: Path,
        airframe: Airframe,
        controller: ControllerConfig,
        figures: bool,
    ) -> None:
        self._log = log
        self._telemetry = telemetry
        self._card_dir = card_dir
        self._log_dir = log_dir
        self._airframe = airframe
        self._controller = controller
        self._figures = figures
        self.card: StepCard | None = None
        self.card_path = ""
        self.card_error = ""
        self.run: CardRun | None = None
        self._drops = 0
        self._views = CardViews()
        self._last_card_view: CardView | None = None
        self._last_controller = ControllerView()

    def card_files(self) -> list[Path]:
        """The cards in the card folder."""
        return sorted(self._card_dir.glob("*.toml"))

    def choose(self, path: Path | str) -> StepCard:
        """Load and validate a card (:class:`ConfigError` naming file and key if bad)."""
        try:
            card = load_card(path)
        except CoaxgcsError as exc:
            self.card_error = str(exc)
            raise
        self.card, self.card_path, self.card_error = card, str(path), ""
        self._last_card_view = None
        self._log.add("card", f"card {card.name!r} chosen ({path})")
        return card

    def running(self) -> bool:
        """A run that has not finished."""
        return self.run is not None and not self.run.finished.is_set()

    def flying(self) -> bool:
        """A run whose vehicle may be armed and commanded (arming up to its safing)."""
        run = self.run
        return (
            run is not None
            and not run.finished.is_set()
            and run.session.phase.value in FLYING_PHASES
        )

    def fly(self, link: LinkRunner, card: StepCard) -> None:
        """Fly ``card`` over ``link`` (every refusal was judged before; returns at once)."""
        stamp = time.strftime("%Y%m%d-%H%M%S")
        log_path = self._log_dir / f"{card.name}-{stamp}.mcap"
        self._telemetry.external_reference = card.mode == "offboard"
        self.run = CardRun(
            link,
            card,
            self.card_path,
            log_path=log_path,
            airframe=self._airframe,
            controller_config=self._controller,
            on_mark=self._on_mark,
            on_reference=self._telemetry.add_reference,
            on_done=self._done,
            figures=self._figures,
        )
        self._last_card_view = None
        self.run.start()
        self._log.add("card", f"card {card.name!r} started; log {log_path}")

    def drops(self, console_log: Recorder | None) -> int:
        """Records dropped so far by the console log and every card log."""
        total = self._drops
        if console_log is not None:
            total += console_log.dropped
        run = self.run
        if run is not None and not run.finished.is_set():
            total += run.recorder.dropped
        return total

    def _on_mark(self, mark: Mark) -> None:
        # A STATUSTEXT is already a line: the link's own event (as on the card's log).
        if mark.kind != "statustext":
            self._log.add(mark.kind, mark.text, mark.severity)

    def _done(self, run: CardRun) -> None:
        self._drops += run.recorder.dropped
        self._telemetry.external_reference = False
        if run.error:
            self._log.notify(f"card: {run.error}", "error")
        res = run.result
        if res is not None:
            sev = "information" if res.outcome == "completed" else "warning"
            safe = ""
            if res.safe_state:
                safe = f"; {res.safe_state}"
                if not res.safe_confirmed:
                    sev = "error"
            self._log.notify(f"card {run.card.name!r}: {res.outcome}: {res.reason}{safe}", sev)
        if run.figure_error:
            self._log.notify(run.figure_error, "warning")
        for p in run.figure_paths:
            self._log.add("figure", f"Figure 9: {p}")

    def controller_view(self) -> ControllerView:
        """The off-board loop's numbers: the run's, or the last ones it had."""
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

    def card_view(self) -> CardView:
        """The card screen's view: the run of the chosen card, or the card as chosen."""
        card = self.card
        run = self.run
        if run is not None and (card is None or run.card is card):
            return self._views.flying(run)
        if card is None:
            return CardView(reason=self.card_error)
        if self._last_card_view is None:
            self._last_card_view = self._views.chosen(card, self.card_path)
        return self._last_card_view
