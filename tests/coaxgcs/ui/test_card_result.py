"""A card's result inside the console at 80x24 (issue 14 items 3 and 6), drawn by the real app
from fixed data: Figure 9's three panels with time ticks when a card has ended, the per-step
table and the files readable (no number cut, the PNG/SVG/CSV told apart), an abort marked,
every abbreviation explained in the help."""

from __future__ import annotations

import asyncio
from typing import Any

from coaxgcs.ui.app import ConsoleApp
from coaxgcs.ui.screens.card import CardScreen, step_cells
from coaxgcs.ui.screens.dialogs import HelpScreen
from coaxgcs.ui.source import FixedSource
from tests.coaxgcs.ui.fixtures import card_files, redrawn
from tests.coaxgcs.ui.result_fixtures import STEPS, result_snapshot
from tests.coaxgcs.ui.screen_text import missing_whole, screen_text

SIZE = (80, 24)


async def _card_screen(pilot: Any, app: ConsoleApp) -> CardScreen:
    for _ in range(200):  # past the splash, if there is one, to the flight screen
        await pilot.pause(0.05)
        if app.current_mode == "flight":
            break
    await pilot.press("2")
    for _ in range(100):
        if isinstance(app.screen, CardScreen):
            break
        await pilot.pause(0.05)
    await redrawn(pilot, app)
    screen = app.screen
    assert isinstance(screen, CardScreen)
    return screen


def _run(aborted: bool, body: Any) -> None:
    async def go() -> None:
        app = ConsoleApp(FixedSource(result_snapshot(aborted), card_files()))
        async with app.run_test(size=SIZE) as pilot:
            screen = await _card_screen(pilot, app)
            await body(pilot, app, screen)

    asyncio.run(go())


def test_a_finished_card_shows_figure9_three_panels_with_time_ticks() -> None:
    async def body(pilot: Any, app: ConsoleApp, screen: CardScreen) -> None:
        assert screen.figure_view  # switched to by itself when the result came
        text = screen_text(app)
        for title in ("(a) roll °", "(b) °/s", "(c) PWM µs"):
            assert title in text
        assert "COMPLETED" in text
        lines = text.split("\n")
        ticks = [ln for ln in lines if ln.strip().startswith("0 ") and ln.rstrip().endswith("s")]
        assert len(ticks) == 3  # one time axis under each panel
        assert ticks[0].split()[:4] == ["0", "0.5", "1", "1.5"]
        assert "MPC predicted rate" in text  # panel (b)'s expected rate, named as replay does
        assert "ABORTED" not in text

    _run(False, body)


def test_the_table_view_keeps_every_number_and_file_whole_at_80x24() -> None:
    async def body(pilot: Any, app: ConsoleApp, screen: CardScreen) -> None:
        await pilot.press("f")
        await redrawn(pilot, app)
        assert not screen.figure_view
        text = screen_text(app)
        numbers = [c for r in STEPS for c in step_cells(1, r)[1:]]
        assert numbers and not missing_whole(text, numbers), missing_whole(text, numbers)
        for header in ("t0 s", "size°", "rise s", "OS%", "ts5 s", "ess°", "rms°"):
            assert header in text
        # The log whole; the three figure files told apart by their extensions.
        assert "short-roll-step-20261212-120000.mcap" in text
        fig_line = next(ln for ln in text.split("\n") if "fig9" in ln)
        assert ".png .svg .csv" in fig_line
        # Maneuver rows: each segment's size whole (the left column scrolls at 80x24).
        screen.query_one("#card-left").scroll_end(animate=False)
        await redrawn(pilot, app)
        assert not missing_whole(screen_text(app), ["+0.0→+8.0°", "+8.0→+0.0°"])
        await pilot.press("F")  # and back to Figure 9 (either case)
        await redrawn(pilot, app)
        assert screen.figure_view

    _run(False, body)


def test_an_aborted_card_is_marked_aborted_in_its_figure() -> None:
    async def body(pilot: Any, app: ConsoleApp, screen: CardScreen) -> None:
        card = app.snapshot.card
        assert card.figure9 is not None
        text = screen_text(app)
        assert "ABORTED at 69%" in text  # the caption: how far it came
        assert "ABORTED" in text.split("\n")[3]  # the angle panel's legend line says it too
        assert text.count("┃") >= 3  # the abort's mark in each panel
        assert "COMPLETED" not in text

    _run(True, body)


def test_the_help_explains_every_abbreviation() -> None:
    async def body(pilot: Any, app: ConsoleApp, screen: CardScreen) -> None:
        await pilot.press("question_mark")
        await redrawn(pilot, app)
        assert isinstance(app.screen, HelpScreen)
        help_text = str(app.screen.query_one("#help-text").render())
        for word in (
            "guarded",
            "stale",
            "fallbacks",
            "ts5",
            "settle5",
            "ess",
            "OS%",
            "rms",
            "t0",
            "d_hat",
            "x_s",
            "-  ",
            "*",
            "5  flights",
            "F ",
        ):
            assert word in help_text, word

    _run(False, body)
