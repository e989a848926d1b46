"""The log screen (issue 14 item 4), against the real SITL: it scrolls, each event appears once,
modes are named as the vehicle's autopilot profile names them, it filters by kind and searches,
and a .parm diff (values outside their range flagged) and a gain upload are written to it."""

from __future__ import annotations

import asyncio
from collections import Counter
from pathlib import Path

import pytest
from textual.widgets import Input

from coaxgcs.sitl.launcher import SitlProcess
from coaxgcs.ui.screens.dialogs import ConfirmScreen, PromptScreen
from coaxgcs.ui.screens.log import LogScreen
from coaxgcs.ui.screens.params import ParamsScreen
from tests.coaxgcs.ui.fixtures import onboard_card
from tests.coaxgcs.ui.test_pilot import (
    UI_WAIT_S,
    _start_card,
    console,
    press_for,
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
        await wait_for(
            pilot, lambda: isinstance(app.screen, LogScreen), UI_WAIT_S, "the log screen"
        )
        screen = app.screen
        assert isinstance(screen, LogScreen)
        log = screen.events
        await wait_for(pilot, lambda: log.max_scroll_y > 40, 5.0, "a log taller than the screen")
        await wait_for(
            pilot, lambda: log.scroll_y == log.max_scroll_y, UI_WAIT_S, "the newest lines"
        )
        assert app.focused is log
        bottom = log.scroll_y
        await pilot.press("up")
        await wait_for(pilot, lambda: log.scroll_y == bottom - 1, UI_WAIT_S, "one line back")
        await pilot.press("pageup")
        await wait_for(pilot, lambda: log.scroll_y < bottom - 5, UI_WAIT_S, "a page back")
        await pilot.press("home")
        await wait_for(pilot, lambda: log.scroll_y == 0, UI_WAIT_S, "the oldest lines")
        # Scrolled back, new events do not pull the view away; End follows again.
        engine.event("console", "newest")
        await pilot.pause(0.3)
        assert log.scroll_y == 0
        await pilot.press("end")
        await wait_for(pilot, lambda: log.scroll_y == log.max_scroll_y, UI_WAIT_S, "the end")
        assert "newest" in str(log.lines.render())


@sync
async def test_a_card_s_statustext_and_abort_appear_once_and_modes_have_names(
    sitl: SitlProcess,  # noqa: F811
    tmp_path: Path,
) -> None:
    card_path = onboard_card(tmp_path, "log-once")  # the log is the subject, not the loop
    async with console(sitl, tmp_path, card_path=card_path) as (_engine, app, pilot):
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


def _lines(screen: LogScreen) -> list[str]:
    """The log's lines as drawn (time, kind, text)."""
    return [line for line in str(screen.events.lines.render()).splitlines() if line.strip()]


def _kind(line: str) -> str:
    return line.split()[1]


@sync
async def test_the_log_filters_by_kind_and_searches(
    sitl: SitlProcess,  # noqa: F811
    tmp_path: Path,
) -> None:
    async with console(sitl, tmp_path) as (_engine, app, pilot):
        # Real events of every kind: acks and STATUSTEXT (arm, disarm), an abort, the link.
        await press_for(pilot, app, "A", ConfirmScreen)
        await pilot.press("y")
        await wait_for(pilot, lambda: app.snapshot.vehicle.armed, 5.0, "armed")
        await pilot.press("ctrl+x")  # --connect: held level, not disarmed
        await wait_for(pilot, lambda: app.snapshot.vehicle.mode == "HOLD", 5.0, "HOLD")
        await wait_for(pilot, lambda: not app.snapshot.safing.active, 10.0, "safing done")
        await press_for(pilot, app, "D", ConfirmScreen)
        await pilot.press("y")
        await wait_for(pilot, lambda: not app.snapshot.vehicle.armed, 5.0, "disarmed")
        await press_for(pilot, app, "4", LogScreen)
        screen = app.screen
        assert isinstance(screen, LogScreen)
        events = app.snapshot.events
        await wait_for(pilot, lambda: len(_lines(screen)) >= len(events), UI_WAIT_S, "every line")
        every = {_kind(line) for line in _lines(screen)}
        assert {"ack", "abort", "vehicle_found"} <= every, every
        expected = {
            "STATUSTEXT": {"statustext"},
            "acks": {"ack", "interval_request"},
            "steps": {"step_start", "step_end"},
            "aborts": {"abort", "safing", "safe_state_unconfirmed", "disarmed", "hold_confirmed"},
            "link": {"vehicle_found", "link_lost", "link_regained", "rate_shortfall", "sitl"},
        }
        for name, kinds in expected.items():
            await pilot.press("k")
            assert screen.kind_name == name

            def of_kinds(kinds: set[str] = kinds) -> int:
                return sum(e.kind in kinds for e in app.snapshot.events)

            await wait_for(pilot, lambda: len(_lines(screen)) == of_kinds(), UI_WAIT_S, name)
            shown = _lines(screen)
            assert {_kind(line) for line in shown} <= kinds, (name, shown)
            assert f"{len(shown)} of" in str(screen.filter_line.render())
            if name == "acks":
                assert any("COMPONENT_ARM_DISARM: ACCEPTED" in line for line in shown), shown
            if name in ("aborts", "link"):
                assert shown, name  # the abort and the vehicle found, at least
        await pilot.press("k", "k")  # params, then every kind again
        assert screen.kind_name == "all"
        await pilot.press("slash")
        await wait_for(pilot, lambda: app.focused is screen.search, UI_WAIT_S, "the search box")
        await pilot.press(*"arm_disarm", "escape")
        assert app.focused is screen.events
        shown = _lines(screen)
        assert shown and all("arm_disarm" in line.lower() for line in shown), shown
        assert "search 'arm_disarm'" in str(screen.filter_line.render())


@sync
async def test_a_parm_diff_and_a_gain_upload_are_written_to_the_log(
    sitl: SitlProcess,  # noqa: F811
    tmp_path: Path,
) -> None:
    async with console(sitl, tmp_path) as (engine, app, pilot):
        # Downloaded at connect: no R pressed.
        await wait_for(pilot, lambda: len(app.snapshot.params.rows) > 100, 20.0, "the table")
        arm = engine.params.row("ARM_LEVEL_DEG")
        same, dist = engine.params.row("MPC_N"), engine.params.row("DIST_MODE")
        assert arm is not None and same is not None and dist is not None
        other = 2 if dist.value != 2 else 1  # in range [0, 4], not the vehicle's
        parm = tmp_path / "check.parm"
        parm.write_text(f"ARM_LEVEL_DEG 500\nDIST_MODE {other}\nMPC_N {same.value:g}\n")
        await press_for(pilot, app, "3", ParamsScreen)
        await press_for(pilot, app, "f", PromptScreen)
        app.screen.query_one("#answer", Input).value = str(parm)
        await pilot.press("enter")

        def diff_lines() -> list[tuple[str, int]]:
            return [(e.text, e.severity) for e in app.snapshot.events if e.kind == "param_diff"]

        await wait_for(pilot, lambda: len(diff_lines()) >= 2, 5.0, "the diff in the log")
        lines = dict(diff_lines())
        assert lines == {
            f"~ ARM_LEVEL_DEG {arm.value:g} -> 500 (OUT OF RANGE [0.5, 90])": 4,
            f"~ DIST_MODE {dist.value:g} -> {other}": 6,
        }, lines
        summary = [e.text for e in app.snapshot.events if e.text.startswith(f"diff {parm}")]
        assert len(summary) == 1 and "2 changed" in summary[0], summary
        assert "1 outside their range" in summary[0]
        # Nothing was sent: a diff only compares.
        assert engine.link is not None
        value = await asyncio.to_thread(engine.link.read_param, "ARM_LEVEL_DEG", 5.0)
        assert value.value == arm.value
        await press_for(pilot, app, "g", ConfirmScreen)
        await pilot.press("y")
        await wait_for(
            pilot, lambda: any(e.kind == "gains" for e in app.snapshot.events), 30.0, "gains"
        )
        gains = [e for e in app.snapshot.events if e.kind == "gains"]
        assert gains[0].text.startswith("uploaded and verified"), gains
        each = [e.text for e in app.snapshot.events if e.text.startswith("gain ")]
        assert each and all(t.endswith(": verified") for t in each), each
        # Both on the log screen, under the params kind.
        await press_for(pilot, app, "4", LogScreen)
        screen = app.screen
        assert isinstance(screen, LogScreen)
        while screen.kind_name != "params":
            await pilot.press("k")
        drawn = "\n".join(_lines(screen))
        assert "OUT OF RANGE [0.5, 90]" in drawn and "uploaded and verified" in drawn
        assert all(_kind(line) in {"params", "param_set", "param_diff", "gains",
                                   "param_download"} for line in _lines(screen))  # fmt: skip
