"""The log screen (issue 14 item 4), against the real SITL: it scrolls, each event appears once,
modes are named as the vehicle's autopilot profile names them."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest

from coaxgcs.sitl.launcher import SitlProcess
from coaxgcs.ui.screens.log import LogScreen
from tests.coaxgcs.ui.test_pilot import (
    _start_card,
    console,
    quick_keys,  # noqa: F401 - the autouse fixture, for this module too
    sitl,  # noqa: F401 - the module's SITL
    sync,
    wait_for,
)

pytestmark = pytest.mark.e2e


@sync
async def test_the_log_scrolls_back_with_the_keys_and_follows_the_end(
    sitl: SitlProcess,  # noqa: F811
    tmp_path: Path,
) -> None:
    async with console(sitl, tmp_path) as (engine, app, pilot):
        for i in range(80):  # far more lines than fit on the screen
            engine.event("console", f"line {i:02d}")
        await pilot.press("4")
        await wait_for(pilot, lambda: isinstance(app.screen, LogScreen), 3.0, "the log screen")
        screen = app.screen
        assert isinstance(screen, LogScreen)
        log = screen.events
        await wait_for(pilot, lambda: log.max_scroll_y > 40, 5.0, "a log taller than the screen")
        await wait_for(pilot, lambda: log.scroll_y == log.max_scroll_y, 3.0, "the newest lines")
        assert app.focused is log
        bottom = log.scroll_y
        await pilot.press("up")
        await wait_for(pilot, lambda: log.scroll_y == bottom - 1, 3.0, "one line back")
        await pilot.press("pageup")
        await wait_for(pilot, lambda: log.scroll_y < bottom - 5, 3.0, "a page back")
        await pilot.press("home")
        await wait_for(pilot, lambda: log.scroll_y == 0, 3.0, "the oldest lines")
        # Scrolled back, new events do not pull the view away; End follows again.
        engine.event("console", "newest")
        await pilot.pause(0.3)
        assert log.scroll_y == 0
        await pilot.press("end")
        await wait_for(pilot, lambda: log.scroll_y == log.max_scroll_y, 3.0, "the end")
        assert "newest" in str(log.lines.render())


@sync
async def test_a_card_s_statustext_and_abort_appear_once_and_modes_have_names(
    sitl: SitlProcess,  # noqa: F811
    tmp_path: Path,
) -> None:
    async with console(sitl, tmp_path) as (_engine, app, pilot):
        await _start_card(pilot, app)
        await pilot.press("ctrl+x")
        await wait_for(pilot, lambda: app.snapshot.card.phase == "done", 5.0, "the abort")
        await wait_for(pilot, lambda: not app.snapshot.vehicle.armed, 5.0, "disarm")
        await pilot.pause(0.5)  # the link's last events drained
        events = app.snapshot.events
        lines = [f"{e.kind} {e.text}" for e in events]
        texts = Counter((e.kind, e.text) for e in events if e.kind == "statustext")
        assert texts, lines  # the SITL says something while a card flies
        assert all(n == 1 for n in texts.values()), texts
        aborts = Counter(e.text for e in events if e.kind == "abort")
        assert aborts and all(n == 1 for n in aborts.values()), aborts
        modes = [e.text for e in events if e.kind == "mode"]
        assert modes and not any("custom_mode" in m for m in modes), modes
        assert any(m.endswith("HOLD") for m in modes), modes
