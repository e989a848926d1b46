"""Snapshot tests of the console's screens with fixed data, at 80x24 (the smallest supported)."""

from __future__ import annotations

from typing import Any

import pytest

from coaxgcs.ui.app import ConsoleApp
from coaxgcs.ui.source import FixedSource
from tests.coaxgcs.ui.fixtures import card_files, flying_snapshot

SIZE = (80, 24)


def _app(link_state: str = "up") -> ConsoleApp:
    return ConsoleApp(FixedSource(flying_snapshot(link_state), card_files()))


async def _settle(pilot: Any) -> None:
    await pilot.pause(0.3)  # a few snapshots drawn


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
