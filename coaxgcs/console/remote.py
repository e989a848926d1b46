"""The engine in its own process: the UI never shares an interpreter (or its GIL) with the link
thread and the off-board loop.

In one process, a Textual redraw or a garbage collection of the UI's objects holds the GIL
while the link thread waits with a fresh ATTITUDE: the loop's p99 latency tripled in
``benchmarks/tui_load.py``. :class:`RemoteEngine` starts :func:`serve` in a child process (spawned,
so it inherits no threads) that owns an :class:`~coaxgcs.console.engine.Engine`, and forwards the
:class:`~coaxgcs.ui.source.Source` calls over a pipe. Snapshots come back pickled, their plot
windows thinned to what a terminal can draw.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import signal
import threading
from collections.abc import Mapping
from concurrent.futures import Future
from dataclasses import replace
from multiprocessing.connection import Connection
from pathlib import Path
from typing import TYPE_CHECKING, Any

from coaxgcs.console.startup import ENGINE_PROCESS_STEP, engine_steps
from coaxgcs.errors import CoaxgcsError, LinkError

if TYPE_CHECKING:
    from coaxgcs.console.engine import Engine
    from coaxgcs.console.state import Snapshot
    from coaxgcs.console.telemetry import PlotWindow

#: Points per plotted series sent to the UI (a wide terminal draws about 300 dot columns).
MAX_PLOT_POINTS = 600
CALL_TIMEOUT_S = 10.0
#: Engine methods whose return value goes back to the UI.
RETURNS_VALUE = frozenset({"diff_params", "recorder_drops", "abort"})
START_TIMEOUT_S = 90.0


class RemoteError(CoaxgcsError):
    """An expected failure raised in the engine process (the message is the original's)."""


def thin(rows: Any, max_points: int = MAX_PLOT_POINTS) -> Any:
    """Every k-th row of an array so that at most about ``max_points`` remain (the newest
    always kept)."""
    n = len(rows)
    if n <= max_points:
        return rows
    step = -(-n // max_points)  # ceil
    return rows[(n - 1) % step :: step]


def thin_window(w: PlotWindow | None) -> PlotWindow | None:
    """The plot window with each series thinned."""
    if w is None:
        return None
    return replace(w, roll=thin(w.roll), reference=thin(w.reference), rate=thin(w.rate),
                   pwm=thin(w.pwm))  # fmt: skip


def serve(options: Any, conn: Connection) -> None:
    """The engine process: answer ``(method, args)`` requests until ``close``.

    It ignores the stop signals: the console owns the stop. A terminal hang-up (SIGHUP) or a
    ``kill`` of the whole process group reaches this process too, and dying of it would leave
    a flying card to the vehicle's own failsafe; the console, told by the same signal, aborts
    the card through this process and closes it once the vehicle is safe. Should the console
    die without closing it, the pipe's end closes the engine, card aborted: also when it dies
    in the middle of an answer (the send then fails; that had ended this process at once,
    vehicle left armed).
    """
    from coaxgcs.console.engine import Engine

    for sig in (signal.SIGINT, signal.SIGHUP, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)

    log_dir = Path(options.log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    logging.basicConfig(
        filename=log_dir / "engine.log",
        level=logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    try:
        engine = Engine(options)
    except CoaxgcsError as exc:  # a bad card file: every request gets the one-line reason
        _refuse_all(conn, str(exc))
        return
    try:
        _answer_until_closed(engine, conn)
    finally:
        # However the loop ended (the UI closed it, went away between two requests or in the
        # middle of an answer, or a bug), the card is aborted and the vehicle safed first.
        engine.close()


def _answer_until_closed(engine: Engine, conn: Connection) -> None:
    while True:
        try:
            name, args = conn.recv()
        except (EOFError, OSError):  # the UI went away: stop flying, close the log
            return
        ok, value = _answer(engine, name, args)
        try:
            conn.send((ok, value))
        except OSError:  # the UI went away while this was answered (a snapshot, at 20 Hz)
            return
        if name == "close":
            conn.close()
            return


def _answer(engine: Engine, name: str, args: tuple[Any, ...]) -> tuple[bool, Any]:
    """``(True, value)`` of one request, or ``(False, the reason in one line)``."""
    try:
        if name == "start":
            # The SITL, recorder and link start on the engine's thread: snapshots answer
            # meanwhile and say how far it is (and why it failed).
            engine.start(wait=False)
            return True, None
        if name == "snapshot":
            snap = engine.snapshot()
            return True, (replace(snap, plots=thin_window(snap.plots)), engine.take_notices())
        value = getattr(engine, name)(*args)
        # Jobs run here (their outcome comes back in snapshots); objects stay here.
        return True, value if name in RETURNS_VALUE else None
    except CoaxgcsError as exc:  # reported to the UI as one line
        return False, str(exc)
    except Exception as exc:  # a bug: one line to the UI, the trace to the log file
        logging.getLogger("coaxgcs.console").exception("%s failed", name)
        return False, f"{type(exc).__name__}: {exc}"


def _refuse_all(conn: Connection, reason: str) -> None:
    """Answer every request with ``reason`` until ``close`` (or the UI goes away)."""
    while True:
        try:
            name, _args = conn.recv()
            conn.send((True, None) if name == "close" else (False, reason))
        except (EOFError, OSError):
            return
        if name == "close":
            conn.close()
            return


def _done() -> Future[Any]:
    f: Future[Any] = Future()
    f.set_result(None)
    return f


class RemoteEngine:
    """A :class:`~coaxgcs.ui.source.Source` whose engine runs in a child process."""

    def __init__(self, options: Any) -> None:
        ctx = multiprocessing.get_context("spawn")
        self.options = options
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(
            target=serve, args=(options, child), name="coaxgcs-engine", daemon=True
        )
        self._lock = threading.Lock()
        self._notices: list[tuple[str, str]] = []
        self._closed = False
        #: Why the engine process did not start ("" : it did, or it is still starting).
        self._start_error = ""
        self._answered_start = threading.Event()
        self._engine_started = False  # a snapshot said the engine's own start was done

    def _call(self, name: str, *args: Any, timeout_s: float = CALL_TIMEOUT_S) -> Any:
        with self._lock:
            if self._closed:
                raise LinkError("the engine process is closed")
            try:
                self._conn.send((name, args))
                if not self._conn.poll(timeout_s):
                    raise LinkError(f"the engine process did not answer {name} in {timeout_s:g} s")
                ok, value = self._conn.recv()
            except (EOFError, OSError, BrokenPipeError):
                raise LinkError(
                    f"the engine process has ended (exit {self._proc.exitcode})"
                ) from None
        if not ok:
            raise RemoteError(value)
        return value

    def start(self, wait: bool = False) -> RemoteEngine:
        """Start the process and, in it, the engine (the SITL, the recorder, the link).

        Returns at once: the process imports its modules and starts them in the background,
        while the console draws its splash; :meth:`snapshot` says how far it is (``startup``)
        or why it failed. ``wait`` waits until the engine process answers (its own start
        still goes on in its thread).
        """
        self._proc.start()
        starter = threading.Thread(target=self._start_engine, name="engine-start", daemon=True)
        starter.start()
        if wait:
            self._answered_start.wait(START_TIMEOUT_S)
            if self._start_error:
                raise LinkError(self._start_error)
        return self

    def _start_engine(self) -> None:
        try:
            self._call("start", timeout_s=START_TIMEOUT_S)
        except CoaxgcsError as exc:
            self._start_error = f"the console engine did not start: {exc}"
        finally:
            self._answered_start.set()

    def starting(self) -> bool:
        """True until the engine's start has succeeded (a failed one stays starting)."""
        return not self._engine_started

    @property
    def log_dir(self) -> Path:
        """Where the engine writes the card and console logs (``--log-dir``)."""
        return Path(self.options.log_dir)

    def startup_steps(self) -> list[str]:
        """The engine process, then what the engine starts."""
        return [ENGINE_PROCESS_STEP, *engine_steps(self.options.connect, self.options.log_dir)]

    @property
    def pid(self) -> int | None:
        """The engine process's id."""
        return self._proc.pid

    def snapshot(self) -> Snapshot:
        """The engine's latest snapshot (while the process starts: one that says so)."""
        from coaxgcs.console.state import Snapshot, StartupView

        if not self._answered_start.is_set() or self._start_error:
            # Step 0 (the process) is under way, or it failed.
            self._answered_start.wait(0.05)
            return Snapshot(startup=StartupView(done=False, step=0, error=self._start_error))
        snap, notices = self._call("snapshot")
        self._notices.extend(notices)
        assert isinstance(snap, Snapshot)
        self._engine_started = self._engine_started or snap.startup.done
        # The process is step 0 here; the engine counts its own steps from 0.
        return replace(snap, startup=replace(snap.startup, step=snap.startup.step + 1))

    def take_notices(self) -> list[tuple[str, str]]:
        """Notifications received with the snapshots since the last call."""
        out, self._notices = self._notices, []
        return out

    def card_files(self) -> list[Path]:
        """The cards in the options' card folder (``configs/cards/`` by default)."""
        return sorted(Path(self.options.card_dir).glob("*.toml"))

    def choose_card(self, path: Path | str) -> None:
        """Load a card in the engine (its errors name file and key)."""
        self._call("choose_card", str(path))

    def start_card(self) -> None:
        """Fly the chosen card."""
        self._call("start_card", timeout_s=30.0)

    def arm(self) -> None:
        """Arm."""
        self._call("arm")

    def disarm(self) -> None:
        """Disarm."""
        self._call("disarm")

    def set_mode(self, mode: str) -> None:
        """Switch mode."""
        self._call("set_mode", mode)

    def abort(self, reason: str = "operator abort (console)") -> str:
        """Abort (the engine process does it even if this process dies right after); what
        was sent and to whom."""
        text: str = self._call("abort", reason, timeout_s=3.0)
        return text

    def refresh_params(self) -> Future[Any]:
        """Download the parameter table (in the engine process)."""
        self._call("refresh_params")
        return _done()

    def upload_params(self, values: Mapping[str, float]) -> Future[Any]:
        """Upload values with read-back (in the engine process)."""
        self._call("upload_params", dict(values))
        return _done()

    def upload_gains(self) -> Future[Any]:
        """Upload the controller gains (in the engine process)."""
        self._call("upload_gains")
        return _done()

    def save_params(self, path: Path | str) -> None:
        """Save the table to a file."""
        self._call("save_params", str(path))

    def diff_params(self, path: Path | str) -> list[str]:
        """Differences against a file."""
        lines: list[str] = self._call("diff_params", str(path))
        return lines

    def load_params(self, path: Path | str) -> Future[Any]:
        """Upload a file's differing values."""
        self._call("load_params", str(path))
        return _done()

    def restart_simulator(self) -> None:
        """Start the built-in SITL again (in the engine process)."""
        self._call("restart_simulator")

    def recorder_drops(self) -> int:
        """Records the recorders dropped so far (console log and card logs)."""
        drops: int = self._call("recorder_drops")
        return drops

    def close(self, timeout_s: float = 30.0) -> None:
        """Abort any card, close the engine, end the process."""
        if self._closed:
            return
        if self._proc.is_alive():
            with contextlib.suppress(CoaxgcsError):
                self._call("close", timeout_s=timeout_s)
        self._closed = True
        self._proc.join(timeout_s)
        if self._proc.is_alive():
            self._proc.kill()  # it ignores SIGTERM (see serve)
            self._proc.join(5.0)
