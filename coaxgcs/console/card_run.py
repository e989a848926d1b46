"""One card flown from the console: the session's :class:`FlightRunner` on a worker thread.

The flight logic is the session package's (:mod:`coaxgcs.session.runner`), assembled by
:func:`coaxgcs.session.flight.assemble_runner` as for ``fly``; this module only watches it for
the console. :class:`CardWatch`, an observer of the runner, copies out on the link thread what
the console shows (marks, samples for per-step numbers, the last control cycle).
:class:`CardRun` gives the card its own MCAP log (swapped into the link runner for the duration
of the card), runs the flight, then has replay draw Figure 9 from that log: as files
(PNG/SVG/CSV) and as the panels the card screen draws (:mod:`coaxgcs.console.figure9_view`).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from coaxgcs.console.state import CheckLine, ControllerView, Figure9Panels, StepRow
from coaxgcs.link.runner import LinkRunner
from coaxgcs.recorder.tap import LinkRecording
from coaxgcs.recorder.writer import Recorder
from coaxgcs.session.card import StepCard
from coaxgcs.session.events import AttitudeSample, Mark, SessionAction
from coaxgcs.session.flight import assemble_runner, write_card_metadata
from coaxgcs.session.offboard import CycleRecord, OffboardLoop
from coaxgcs.session.results import FlightResult, StepResult, step_results
from coaxgcs.session.runner import RunObserver
from controller.params import Airframe, ControllerConfig

if TYPE_CHECKING:
    from coaxgcs.session.timeline import Maneuver, StepSequence

MarkSink = Callable[[Mark], None]


class CardWatch(RunObserver):
    """What the console shows of a card, copied out on the link thread by the runner's
    observer hook: marks, samples for the per-step numbers, the off-board loop's last cycle."""

    def __init__(
        self, card: StepCard, on_mark: MarkSink, on_reference: Callable[[float, float], None]
    ) -> None:
        self._card = card
        self._on_mark = on_mark
        self._on_reference = on_reference
        #: The session's own reference (set once the runner is assembled).
        self.sequence: StepSequence | None = None
        self.marks: list[str] = []
        self.samples: list[tuple[float, float, float, float]] = []
        self.steps_ended = 0
        self.last_cycle: CycleRecord | None = None

    def on_actions(self, actions: list[SessionAction]) -> None:
        """Marks go to the console's event log; step marks are kept for the card screen."""
        for a in actions:
            if isinstance(a, Mark):
                if a.kind.startswith("step_"):
                    self.marks.append(a.text)
                    if a.kind == "step_end":
                        self.steps_ended += 1
                self._on_mark(a)

    def on_sample(self, sample: AttitudeSample, run_time_s: float) -> None:
        """Kept for the per-step numbers; the reference drawn under an off-board card's plot."""
        a = sample.angles_rad
        self.samples.append((run_time_s, float(a[0]), float(a[1]), float(a[2])))
        if self._card.mode == "offboard" and self.sequence is not None:
            ref = self.sequence.reference_rad(run_time_s)[0]
            self._on_reference(sample.vehicle_time_s, float(ref))

    def on_cycle(self, record: CycleRecord) -> None:
        """The off-board loop's last control cycle."""
        self.last_cycle = record


def controller_view(loop: OffboardLoop, last: CycleRecord | None) -> ControllerView:
    """The off-board loop's counters and its last cycle, for the console."""
    c = loop.counters
    r = last
    if r is None:
        return ControllerView(True, c.cycles, c.sent, c.stale, c.fallbacks, c.guarded)
    return ControllerView(
        active=True,
        cycles=c.cycles,
        sent=c.sent,
        stale=c.stale,
        fallbacks=c.fallbacks,
        guarded=c.guarded,
        solve_time_ms=r.solve_time_s * 1e3,
        latency_ms=r.latency_s * 1e3,
        status=r.status if not r.reason else f"{r.status} ({r.reason})",
        ok=r.ok,
        d_hat_rad_s2=tuple(float(v) for v in r.d_hat_rad_s2),  # type: ignore[arg-type]
        x_s=tuple(float(v) for v in r.x_s),
        u_Nm=tuple(float(v) for v in r.u_Nm),  # type: ignore[arg-type]
    )


def step_rows(results: list[StepResult]) -> tuple[StepRow, ...]:
    """The session's per-step results in the console's units (degrees)."""
    deg = 180.0 / math.pi

    def val(r: StepResult, name: str, scale: float = 1.0) -> float | None:
        v = r.values.get(name)
        return None if v is None or not math.isfinite(v) else v * scale

    return tuple(
        StepRow(
            label=r.label,
            start_s=r.start_s,
            size_deg=r.size_rad * deg,
            rise_time_s=val(r, "rise_time_s"),
            overshoot_pct=val(r, "overshoot_pct"),
            settling_5pct_s=val(r, "settling_5pct_s"),
            steady_state_error_deg=val(r, "steady_state_error_rad", deg),
            rms_error_deg=val(r, "rms_error_rad", deg),
            note="; ".join(f"{k}: {v}" for k, v in sorted(r.reasons.items())),
        )
        for r in results
    )


class CardRun:
    """One flight of ``card`` over ``link``, on its own thread; see the module docstring."""

    def __init__(
        self,
        link: LinkRunner,
        card: StepCard,
        card_path: str,
        *,
        log_path: Path,
        airframe: Airframe,
        controller_config: ControllerConfig,
        on_mark: MarkSink,
        on_reference: Callable[[float, float], None],
        on_done: Callable[[CardRun], None],
        figures: bool = True,
    ) -> None:
        self.link = link
        self.card = card
        self.card_path = card_path
        self.log_path = log_path
        self.airframe = airframe
        self.controller_config = controller_config
        self.watch = CardWatch(card, on_mark, on_reference)
        self.recorder = Recorder(log_path)
        self._tap = LinkRecording(self.recorder)
        self._write_metadata()
        self.runner = assemble_runner(
            link, card, airframe, controller_config, recorder=self.recorder,
            observers=(self.watch,),
        )  # fmt: skip
        self.session = self.runner.session
        self.watch.sequence = self.session.sequence
        self.loop = self.runner.loop
        self.result: FlightResult | None = None
        self.error: str | None = None
        self.figure_paths: tuple[str, ...] = ()
        self.figure_error: str = ""
        #: Figure 9 of the card's log as the card screen draws it (None until the run ended).
        self.figure9: Figure9Panels | None = None
        self.figure9_error: str = ""
        self._figures = figures
        self._on_done = on_done
        self._steps_cache: tuple[tuple[int, bool], tuple[StepRow, ...]] = ((0, False), ())
        self._paused: list[LinkRecording] = []
        self.finished = threading.Event()
        self._thread = threading.Thread(target=self._run, name="card-run", daemon=True)

    def _write_metadata(self) -> None:
        self._tap.describe(self.link)
        write_card_metadata(
            self.recorder, self.card, self.card_path, self.airframe, self.controller_config
        )

    # ------------------------------------------------------------------ control

    def start(self) -> None:
        """Swap the card's log into the link and fly (returns at once)."""
        swapped = threading.Event()

        def swap(_now: float) -> None:
            # The console's own log pauses while the card has its log (one writer per frame).
            self._paused = [t for t in self.link.taps if isinstance(t, LinkRecording)]
            for tap in self._paused:
                tap.detach()
            self._tap.attach(self.link)
            swapped.set()

        self.link.call_soon(swap)
        swapped.wait(2.0)
        self._thread.start()

    def abort(self, reason: str) -> None:
        """Operator abort (any thread): the session goes to its safe state."""
        self.runner.abort(reason)

    def join(self, timeout_s: float) -> bool:
        """Wait for the run (and its figures) to end."""
        return self.finished.wait(timeout_s)

    # ------------------------------------------------------------------ views (any thread)

    @property
    def phase(self) -> str:
        """The session's phase name."""
        return self.session.phase.value

    def check_lines(self) -> tuple[CheckLine, ...]:
        """Each preflight check with its result (None: not run yet)."""
        done = {name: (ok, detail) for name, ok, detail in list(self.session.check_results)}
        return tuple(
            CheckLine(n, done[n][0], done[n][1]) if n in done else CheckLine(n, None)
            for n in self.session.checks
        )

    def step_rows(self) -> tuple[StepRow, ...]:
        """Results of the steps that have ended (recomputed when another one ends); once the
        session is over, of every step that began (one an abort cut short keeps its row, one
        never reached has none)."""
        flown_s = self.flown_s()
        if self.result is not None:
            if flown_s is None:
                return ()
            return step_rows([r for r in self.result.steps if r.start_s < flown_s])
        # The session can be over (phase "done") a moment before its result is handed back.
        over = self.session.phase.value == "done"
        key = (self.watch.steps_ended, over)
        if key != self._steps_cache[0]:
            samples = np.array(list(self.watch.samples)).reshape(-1, 4)
            rows = step_results(self.session, samples)
            # step_results lists every step maneuver; keep the ones already over (or begun).
            t_now = samples[-1, 0] if len(samples) else -np.inf
            bounds = [(m.start_s, m.end_s) for m in self._step_maneuvers()]
            kept = [
                r
                for r, (start, end) in zip(rows, bounds, strict=False)
                if (start < t_now if over else end <= t_now)
            ]
            self._steps_cache = (key, step_rows(kept))
        return self._steps_cache[1]

    def flown_s(self) -> float | None:
        """Run time of the last sample inside the run (None: nothing was flown)."""
        samples = self.watch.samples
        return samples[-1][0] if samples else None

    @property
    def marks(self) -> list[str]:
        """The step marks so far (link thread appends; read a copy)."""
        return self.watch.marks

    def controller_view(self) -> ControllerView | None:
        """The off-board loop's view (None for an on-board card)."""
        return None if self.loop is None else controller_view(self.loop, self.watch.last_cycle)

    def _step_maneuvers(self) -> list[Maneuver]:
        return [m for m in self.session.sequence.maneuvers if m.kind == "step"]

    # ------------------------------------------------------------------ worker thread

    def _run(self) -> None:
        try:
            self.result = self.runner.run()
        except Exception as exc:  # shown as a notification; the traceback goes to the log
            self.error = f"{type(exc).__name__}: {exc}"
            self.runner.abort("console error")
        finally:
            time.sleep(0.2)  # the last commands and acks reach the card's log
            restored = threading.Event()

            def restore(_now: float) -> None:
                self._tap.detach()
                for tap in self._paused:
                    tap.attach(self.link)
                restored.set()

            self.link.call_soon(restore)
            restored.wait(2.0)
            try:
                self.recorder.close()
            except Exception as exc:
                self.error = self.error or f"log: {exc}"
        flown = self.result is not None and self.session.armed_at_s is not None
        if self.result is not None and not flown:
            self.figure9_error = "no Figure 9: the vehicle never armed (nothing was flown)"
        if flown and self._figures:  # the files are part of the run (the engine reports them)
            self._analyse_log()
        self.finished.set()
        self._on_done(self)
        if flown and not self._figures:
            # Only the screen's panels: the next card need not wait for them.
            self._analyse_log()

    def _analyse_log(self) -> None:
        """Read the card's log once with replay: Figure 9's panels for the card screen and,
        with ``figures``, its PNG/SVG/CSV files."""
        from replay.mcap_log import load_mcap

        try:
            log = load_mcap(self.log_path)
        except Exception as exc:  # replay's own errors name the file; keep the card's result
            self.figure9_error = f"Figure 9 not drawn: {type(exc).__name__}: {exc}"
            self.figure_error = self.figure9_error if self._figures else ""
            return
        try:
            from coaxgcs.console.figure9_view import figure9_panels

            self.figure9 = figure9_panels(log)
        except Exception as exc:
            self.figure9_error = f"Figure 9 not computed: {type(exc).__name__}: {exc}"
        if not self._figures:
            return
        try:
            from replay.figures import write_figure9

            paths = write_figure9(log, self.log_path.parent, formats=("png", "svg"))
            self.figure_paths = tuple(str(p) for p in paths)
        except Exception as exc:
            self.figure_error = f"Figure 9 not drawn: {type(exc).__name__}: {exc}"
