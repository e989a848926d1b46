"""Keys that do what their labels say (issue 14 item 2), against the real SITL.

Letters work in both cases (help and footer show capitals), disarm and hold are in the footer,
Esc leaves the parameter search box.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from textual.widgets import DataTable, Input
from textual.widgets._footer import FooterKey

from coaxgcs.sitl.launcher import SitlProcess
from coaxgcs.ui.screens.card import CardScreen
from coaxgcs.ui.screens.dialogs import ConfirmScreen, PromptScreen
from coaxgcs.ui.screens.params import ParamsScreen
from tests.coaxgcs.ui.test_pilot import (
    UI_WAIT_S,
    console,
    quick_keys,  # noqa: F401 - the autouse fixture, for this module too
    sitl,  # noqa: F401 - the module's SITL
    sync,
    wait_for,
)

pytestmark = pytest.mark.e2e


@sync
async def test_both_cases_arm_hold_disarm_and_the_footer_shows_d_and_h(
    sitl: SitlProcess,  # noqa: F811
    tmp_path: Path,
) -> None:
    async with console(sitl, tmp_path) as (_engine, app, pilot):
        footer_keys = {k.key for k in app.screen.query(FooterKey)}
        assert {"A", "D", "H", "ctrl+x"} <= footer_keys, footer_keys
        await pilot.press("a")  # lower case asks too
        assert isinstance(app.screen, ConfirmScreen)
        await pilot.press("n")
        await pilot.press("a", "y")
        await wait_for(pilot, lambda: app.snapshot.vehicle.armed, 5.0, "armed")
        await pilot.press("h")
        await wait_for(pilot, lambda: app.snapshot.vehicle.mode == "HOLD", 5.0, "HOLD")
        await pilot.press("d")
        assert isinstance(app.screen, ConfirmScreen)  # disarm asks
        await pilot.press("y")
        await wait_for(pilot, lambda: not app.snapshot.vehicle.armed, 5.0, "disarmed")


@sync
async def test_shifted_keys_on_the_card_and_parameter_screens_and_esc_leaves_search(
    sitl: SitlProcess,  # noqa: F811
    tmp_path: Path,
) -> None:
    async with console(sitl, tmp_path) as (_engine, app, pilot):
        await pilot.press("2")
        await wait_for(
            pilot, lambda: isinstance(app.screen, CardScreen), UI_WAIT_S, "the card screen"
        )
        await pilot.press("S")  # Shift+S: start the card (asks first)
        assert isinstance(app.screen, ConfirmScreen)
        await pilot.press("n")
        assert not app.snapshot.card.running
        await pilot.press("3", "R")  # Shift+R: download the table
        await wait_for(pilot, lambda: len(app.snapshot.params.rows) > 100, 20.0, "table")
        screen = app.screen
        assert isinstance(screen, ParamsScreen)
        await pilot.press("slash")
        await wait_for(pilot, lambda: isinstance(app.focused, Input), UI_WAIT_S, "the search box")
        await pilot.press(*"ARM_LEVEL", "escape")
        assert isinstance(app.focused, DataTable)  # Esc left the box; the filter stays
        await wait_for(pilot, lambda: screen.table.row_count == 1, UI_WAIT_S, "the filter")
        await pilot.press("E")  # Shift+E: edit the selected parameter
        assert isinstance(app.screen, PromptScreen)
        await pilot.press("escape")
        assert app.screen is screen
