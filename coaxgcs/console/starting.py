"""A source for the console whose engine is still being built: the first paint need not wait.

``coaxgcs tui`` draws its splash within a second; loading the configuration (numpy, the
controller) and spawning the engine's process take longer. :class:`StartingEngine` runs
``build`` (load and validate the configuration, start a
:class:`~coaxgcs.console.remote.RemoteEngine`) on a thread and stands in for the engine
meanwhile: its snapshots say the start is under way (step 0, the configuration) or why it
failed, and its commands are refused with that reason. Once built, every call goes to the
engine.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from concurrent.futures import Future
from dataclasses import replace
from multiprocessing import resource_tracker
from pathlib import Path
from typing import TYPE_CHECKING, Any

from coaxgcs.errors import LinkError

if TYPE_CHECKING:
    from coaxgcs.console.remote import RemoteEngine
    from coaxgcs.console.state import Snapshot

CONFIG_STEP = "the airframe and controller configuration"


class StartingEngine:
    """The engine ``build`` returns, once it has; see the module docstring."""

    def __init__(
        self, build: Callable[[], RemoteEngine], steps: list[str], log_dir: Path | str
    ) -> None:
        self._build = build
        #: Where the engine will write its logs (known before it is built: ``--log-dir``).
        self.log_dir = Path(log_dir)
        self._steps = [CONFIG_STEP, *steps]
        self._engine: RemoteEngine | None = None
        #: Why the build failed (it is raised again by :meth:`raise_failure`).
        self.failure: BaseException | None = None
        self._built = threading.Event()
        self._thread = threading.Thread(target=self._run, name="console-build", daemon=True)
        # The engine's process is spawned from the build thread, perhaps while Textual has
        # replaced sys.stderr by an object without a file descriptor; multiprocessing's resource
        # tracker, started with the first spawned process, passes that descriptor on ("bad
        # value(s) in fds_to_keep"). Started here, while stderr is still the terminal's.
        resource_tracker.ensure_running()

    def start(self) -> StartingEngine:
        """Begin building (returns at once; a second call does nothing)."""
        if self._thread.ident is None:  # not started yet
            self._thread.start()
        return self

    def _run(self) -> None:
        try:
            self._engine = self._build()
        except Exception as exc:  # said on the splash, raised again once the console ends
            self.failure = exc
        finally:
            self._built.set()

    def raise_failure(self) -> None:
        """Raise what ended the build, if anything did (after the console closed)."""
        if self.failure is not None:
            raise self.failure

    def _ready(self) -> RemoteEngine:
        engine = self._engine
        if engine is None:
            raise LinkError(self._why_not())
        return engine

    def _why_not(self) -> str:
        if self.failure is not None:
            return f"the console did not start: {self.failure}"
        return "the console is still starting"

    # ------------------------------------------------------------------ the Source protocol

    def starting(self) -> bool:
        """True until the engine's own start has succeeded (a failed one stays starting)."""
        engine = self._engine
        return engine is None or engine.starting()

    def startup_steps(self) -> list[str]:
        """The configuration, then the engine's steps."""
        return list(self._steps)

    def snapshot(self) -> Snapshot:
        """The engine's snapshot, its steps counted after the configuration's."""
        from coaxgcs.console.state import Snapshot, StartupView

        engine = self._engine
        if engine is None:
            self._built.wait(0.05)
            error = "" if self.failure is None else self._why_not()
            return Snapshot(startup=StartupView(done=False, step=0, error=error))
        snap = engine.snapshot()
        return replace(snap, startup=replace(snap.startup, step=snap.startup.step + 1))

    def take_notices(self) -> list[tuple[str, str]]:
        """The engine's notifications (none before it exists)."""
        return self._engine.take_notices() if self._engine is not None else []

    def card_files(self) -> list[Path]:
        """The engine's card folder (``configs/cards/`` until it exists)."""
        if self._engine is not None:
            return self._engine.card_files()
        from coaxgcs.config import CONFIG_DIR

        return sorted((CONFIG_DIR / "cards").glob("*.toml"))

    def abort(self, reason: str = "operator abort (console)") -> str:
        """The engine's abort; before it exists nothing can have been sent, and it says so."""
        if self._engine is None:
            return f"ABORT: nothing sent: {self._why_not()} (no link yet)"
        return self._engine.abort(reason)

    def choose_card(self, path: Path | str) -> None:
        """Forwarded (refused while starting)."""
        self._ready().choose_card(path)

    def start_card(self) -> None:
        """Forwarded (refused while starting)."""
        self._ready().start_card()

    def arm(self) -> None:
        """Forwarded (refused while starting)."""
        self._ready().arm()

    def disarm(self) -> None:
        """Forwarded (refused while starting)."""
        self._ready().disarm()

    def set_mode(self, mode: str) -> None:
        """Forwarded (refused while starting)."""
        self._ready().set_mode(mode)

    def refresh_params(self) -> Future[Any]:
        """Forwarded (refused while starting)."""
        return self._ready().refresh_params()

    def upload_params(self, values: Mapping[str, float]) -> Future[Any]:
        """Forwarded (refused while starting)."""
        return self._ready().upload_params(values)

    def upload_gains(self) -> Future[Any]:
        """Forwarded (refused while starting)."""
        return self._ready().upload_gains()

    def save_params(self, path: Path | str) -> None:
        """Forwarded (refused while starting)."""
        self._ready().save_params(path)

    def diff_params(self, path: Path | str) -> list[str]:
        """Forwarded (refused while starting)."""
        return self._ready().diff_params(path)

    def load_params(self, path: Path | str) -> Future[Any]:
        """Forwarded (refused while starting)."""
        return self._ready().load_params(path)

    def restart_simulator(self) -> None:
        """Forwarded (refused while starting)."""
        self._ready().restart_simulator()

    def recorder_drops(self) -> int:
        """Forwarded (none before the engine exists)."""
        return self._engine.recorder_drops() if self._engine is not None else 0

    def close(self) -> None:
        """Wait for the build (it cannot be interrupted), then close the engine."""
        if self._thread.ident is None:  # never begun (the console ended before its paint)
            return
        self._built.wait(120.0)
        if self._engine is not None:
            self._engine.close()  # it keeps its own errors to itself
