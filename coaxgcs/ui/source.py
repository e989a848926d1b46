"""What the console needs from its core, and a fixed source for screenshots and snapshot tests.

:class:`~coaxgcs.console.engine.Engine` is the real source. :class:`FixedSource` serves one
hand-made :class:`Snapshot` and records the commands it is given: it stands for the data a
screen shows, not for the vehicle (the pilot tests use the real SITL).
"""

from __future__ import annotations

from collections.abc import Mapping
from concurrent.futures import Future
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from coaxgcs.console.state import Snapshot


class Source(Protocol):
    """The engine's interface as the UI uses it (every method returns at once)."""

    @property
    def log_dir(self) -> Path: ...  # where the card logs are written (the flights screen)
    def starting(self) -> bool: ...  # until the start has succeeded
    def startup_steps(self) -> list[str]: ...
    def snapshot(self) -> Snapshot: ...
    def take_notices(self) -> list[tuple[str, str]]: ...
    def card_files(self) -> list[Path]: ...
    def choose_card(self, path: Path | str) -> Any: ...
    def start_card(self) -> None: ...
    def arm(self) -> None: ...
    def disarm(self) -> None: ...
    def set_mode(self, mode: str) -> None: ...
    def abort(self, reason: str = ...) -> str: ...
    def refresh_params(self) -> Future[Any]: ...
    def upload_params(self, values: Mapping[str, float]) -> Future[Any]: ...
    def upload_gains(self) -> Future[Any]: ...
    def save_params(self, path: Path | str) -> None: ...
    def diff_params(self, path: Path | str) -> list[str]: ...
    def load_params(self, path: Path | str) -> Future[Any]: ...
    def restart_simulator(self) -> None: ...
    def close(self) -> None: ...


def _done() -> Future[Any]:
    f: Future[Any] = Future()
    f.set_result(None)
    return f


class FixedSource:
    """Always the same snapshot; commands are appended to :attr:`commands`."""

    def __init__(
        self, snapshot: Snapshot, cards: list[Path] | None = None, log_dir: Path | str = "logs"
    ) -> None:
        self.fixed = snapshot
        self.cards = cards if cards is not None else []
        self.log_dir = Path(log_dir)
        self.commands: list[tuple[str, Any]] = []

    def starting(self) -> bool:
        """Never: there is nothing to start."""
        return False

    def startup_steps(self) -> list[str]:
        """None."""
        return []

    def snapshot(self) -> Snapshot:
        """The fixed snapshot."""
        return self.fixed

    def take_notices(self) -> list[tuple[str, str]]:
        """None."""
        return []

    def card_files(self) -> list[Path]:
        """The cards given."""
        return list(self.cards)

    def _record(self, name: str, arg: Any = None) -> Future[Any]:
        self.commands.append((name, arg))
        return _done()

    def choose_card(self, path: Path | str) -> None:
        """Recorded."""
        self._record("choose_card", str(path))

    def start_card(self) -> None:
        """Recorded."""
        self._record("start_card")

    def arm(self) -> None:
        """Recorded."""
        self._record("arm")

    def disarm(self) -> None:
        """Recorded."""
        self._record("disarm")

    def set_mode(self, mode: str) -> None:
        """Recorded."""
        self._record("set_mode", mode)

    def abort(self, reason: str = "operator abort") -> str:
        """Recorded; nothing is sent anywhere, and the answer says so."""
        self._record("abort", reason)
        return "ABORT: nothing sent (a fixed source for screenshots has no vehicle)"

    def refresh_params(self) -> Future[Any]:
        """Recorded."""
        return self._record("refresh_params")

    def upload_params(self, values: Mapping[str, float]) -> Future[Any]:
        """Recorded."""
        return self._record("upload_params", dict(values))

    def upload_gains(self) -> Future[Any]:
        """Recorded."""
        return self._record("upload_gains")

    def save_params(self, path: Path | str) -> None:
        """Recorded."""
        self._record("save_params", str(path))

    def diff_params(self, path: Path | str) -> list[str]:
        """Recorded; no differences."""
        self._record("diff_params", str(path))
        return []

    def load_params(self, path: Path | str) -> Future[Any]:
        """Recorded."""
        return self._record("load_params", str(path))

    def restart_simulator(self) -> None:
        """Recorded."""
        self._record("restart_simulator")

    def close(self) -> None:
        """Recorded."""
        self._record("close")
