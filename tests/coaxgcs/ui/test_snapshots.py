"""Snapshot tests of the console's screens with fixed data, at 80x24 (the smallest supported)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from coaxgcs.ui.app import ConsoleApp
from coaxgcs.ui.source import FixedSource
from tests.coaxgcs.ui.fixtures import card_files, flying_snapshot, redrawn

SIZE = (80, 24)


def _app(link_state: str = "up") -> ConsoleApp:
    return ConsoleApp(FixedSource(flying_snapshot(link_state), card_files()))


async def _settle(pilot: Any) -> None:
    await redrawn(pilot, pilot.app)  # a few snapshots drawn


@pytest.mark.parametrize(
    ("name", "keys"),
    [
        ("flight", []),
        ("card", ["2"]),
        ("params", ["3"]),
        ("log", ["4"]),
        ("help", ["question_mark"]),
    ],
)
def test_screen(snap_compare: Any, name: str, keys: list[str]) -> None:
    assert snap_compare(_app(), terminal_size=SIZE, press=keys, run_before=_settle)


def test_flight_link_lost_banner(snap_compare: Any) -> None:
    assert snap_compare(_app("lost"), terminal_size=SIZE, run_before=_settle)


def test_flight_light_theme(snap_compare: Any) -> None:
    async def light(pilot: Any) -> None:
        await pilot.press("ctrl+t")
        await _settle(pilot)

    assert snap_compare(_app(), terminal_size=SIZE, run_before=light)


def test_arm_asks_first(snap_compare: Any) -> None:
    assert snap_compare(_app(), terminal_size=SIZE, press=["A"], run_before=_settle)


# ---------------------------------------------------------------- issue 14: results, flights


def _result_app(aborted: bool = False) -> ConsoleApp:
    from tests.coaxgcs.ui.result_fixtures import result_snapshot

    return ConsoleApp(FixedSource(result_snapshot(aborted), card_files()))


@pytest.mark.parametrize(
    ("aborted", "keys"),
    [(False, ["2"]), (False, ["2", "f"]), (True, ["2"])],
    ids=["figure9", "table", "aborted"],
)
def test_card_result(snap_compare: Any, aborted: bool, keys: list[str]) -> None:
    """A card that has ended: Figure 9's three panels (by itself), its table view, an abort."""
    assert snap_compare(_result_app(aborted), terminal_size=SIZE, press=keys, run_before=_settle)


def test_flights_screen(snap_compare: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Two flights of the log folder, read by replay (fixed file times, a relative folder)."""
    from tests.coaxgcs.ui.test_flights import flights_app, write_logs

    monkeypatch.chdir(tmp_path)
    write_logs(Path("logs"))
    app = flights_app(Path("logs"))

    async def read_all(pilot: Any) -> None:
        await _settle(pilot)
        await pilot.press("5")
        for _ in range(200):
            screen = app.screen
            if getattr(screen, "order", None) and len(screen.flights) == len(screen.order):  # type: ignore[attr-defined]
                break
            await pilot.pause(0.05)
        await _settle(pilot)

    assert snap_compare(app, terminal_size=SIZE, run_before=read_all)


# ---------------------------------------------------------------- issue 14: 120x40 as well

LARGE = (120, 40)


@pytest.mark.parametrize(
    ("name", "keys"),
    [("flight", []), ("card", ["2"]), ("params", ["3"]), ("log", ["4"])],
)
def test_screen_120x40(snap_compare: Any, name: str, keys: list[str]) -> None:
    assert snap_compare(_app(), terminal_size=LARGE, press=keys, run_before=_settle)


@pytest.mark.parametrize(("keys"), [["2"], ["2", "f"]], ids=["figure9", "table"])
def test_card_result_120x40(snap_compare: Any, keys: list[str]) -> None:
    assert snap_compare(_result_app(), terminal_size=LARGE, press=keys, run_before=_settle)
