"""How a card ended, told truthfully (issue 14 item 5), against the real SITL: an abort reads
as an abort with the progress where it stopped, no row for a step that never flew, and an
on-board card shows no numbers of the off-board card before it."""

from __future__ import annotations

import asyncio
import tomllib
from pathlib import Path

import numpy as np
import pytest

from coaxgcs.sitl.launcher import SitlProcess
from tests.coaxgcs.ui.fixtures import CARD, onboard_card
from tests.coaxgcs.ui.test_pilot import (
    UI_WAIT_S,
    _start_card,
    console,
    quick_keys,  # noqa: F401 - the autouse fixture, for this module too
    sitl,  # noqa: F401 - the module's SITL
    sync,
    text_of,
    wait_for,
)

pytestmark = pytest.mark.e2e


def _onboard_copy(tmp: Path) -> Path:
    """The fixture card flown on board (the same file with mode = "onboard")."""
    text = CARD.read_text()
    assert tomllib.loads(text).get("mode") == "offboard"
    path = tmp / "onboard.toml"
    path.write_text(text.replace('mode = "offboard"', 'mode = "onboard"'))
    return path


@pytest.mark.serial  # an off-board card first: its loop-timing preflight needs a quiet machine
@sync
async def test_an_abort_reads_aborted_keeps_its_progress_then_an_onboard_card_clears_the_panel(
    sitl: SitlProcess,  # noqa: F811
    tmp_path: Path,
) -> None:
    async with console(sitl, tmp_path) as (engine, app, pilot):
        await _start_card(pilot, app)
        await wait_for(pilot, lambda: app.snapshot.card.phase == "running", 20.0, "running")
        await wait_for(pilot, lambda: app.snapshot.card.progress > 0.3, 10.0, "a third flown")
        await wait_for(
            pilot, lambda: app.snapshot.controller.cycles > 0, UI_WAIT_S, "control cycles"
        )
        await pilot.press("ctrl+x")
        await wait_for(pilot, lambda: app.snapshot.card.phase == "done", 5.0, "the abort")
        card = app.snapshot.card
        assert card.outcome == "aborted"
        assert 0.3 < card.progress < 1.0  # where it stopped, not 0
        flown = card.progress * card.end_s
        assert card.steps and all(r.start_s < flown for r in card.steps)  # none never flown
        await wait_for(
            pilot, lambda: "aborted at" in text_of(app, "#status-text"), 3.0, "the header"
        )
        assert " done" not in text_of(app, "#status-text")
        assert app.screen.progress.percentage == pytest.approx(card.progress, abs=0.02)  # type: ignore[attr-defined]
        await wait_for(pilot, lambda: not app.snapshot.vehicle.armed, 5.0, "disarmed")
        assert app.snapshot.controller.cycles > 0  # the off-board card's numbers, kept

        engine.choose_card(_onboard_copy(tmp_path))
        # The aborted run still closes its log after its outcome is shown; until then the
        # engine refuses a new card ("a card is already running"), so wait for that, by event.
        run = engine.run
        assert run is not None and await asyncio.to_thread(run.finished.wait, 10.0)
        await asyncio.to_thread(engine.start_card)
        await wait_for(pilot, lambda: app.snapshot.card.phase != "idle", 10.0, "the start")
        await wait_for(
            pilot, lambda: app.snapshot.card.mode == "onboard", UI_WAIT_S, "the new card"
        )
        ctrl = app.snapshot.controller
        assert not ctrl.active and ctrl.cycles == 0 and ctrl.solve_time_ms is None
        await pilot.press("ctrl+x")
        await wait_for(pilot, lambda: app.snapshot.card.phase == "done", 10.0, "the abort")


@sync
async def test_a_failed_preflight_shows_no_step_rows(
    sitl: SitlProcess,  # noqa: F811
    tmp_path: Path,
) -> None:
    async with console(sitl, tmp_path) as (engine, app, pilot):
        await asyncio.to_thread(engine.refresh_params().result, 20.0)
        await asyncio.to_thread(engine.upload_params({"AF_TLIM_R": 3.0}).result, 20.0)
        await asyncio.to_thread(engine.start_card)  # the preflight fails before anything flies
        await pilot.press("2")
        await wait_for(pilot, lambda: app.snapshot.card.phase == "done", 20.0, "the verdict")
        card = app.snapshot.card
        assert card.outcome == "preflight_failed"
        assert card.steps == ()
        assert app.screen.step_rows == ()  # type: ignore[attr-defined]
        assert "(no step results yet)" in str(app.screen.steps.render())  # type: ignore[attr-defined]
        await wait_for(
            pilot, lambda: "preflight failed" in text_of(app, "#status-text"), 3.0, "the header"
        )
        await asyncio.to_thread(engine.upload_params({"AF_TLIM_R": 4.0}).result, 20.0)


# ---------------------------------------------------------------- results inside the console


@sync
async def test_a_card_flown_shows_its_response_then_replays_figure9_and_is_in_the_flights(
    sitl: SitlProcess,  # noqa: F811
    tmp_path: Path,
) -> None:
    """Issue 14 item 6 and the flights screen, against the real SITL: the measured roll drawn
    over the reference while the card runs, Figure 9's three panels as replay computes them
    from the card's log when it ends, and the log listed on the flights screen.
    (Flown on board: an off-board card's loop-timing preflight rightly refuses a loaded machine,
    and the console's results are the same either way.)"""
    from coaxgcs.ui.screens.card import CardScreen
    from coaxgcs.ui.screens.flights import FlightsScreen
    from replay.figures import figure9_columns
    from replay.mcap_log import load_mcap
    from tests.coaxgcs.ui.screen_text import screen_text

    card_path = onboard_card(tmp_path, CARD.stem)
    async with console(sitl, tmp_path, card_path=card_path) as (_engine, app, pilot):
        await _start_card(pilot, app)
        await wait_for(pilot, lambda: app.snapshot.card.phase == "running", 20.0, "running")
        await wait_for(pilot, lambda: app.snapshot.card.progress > 0.3, 10.0, "a third flown")
        card = app.snapshot.card
        assert len(card.response_deg) > 10
        # The response is in card time, beside the reference (not the last 10 s of the vehicle).
        assert 0.0 <= card.response_deg[0, 0] < card.response_deg[-1, 0] <= card.end_s
        screen = app.screen
        assert isinstance(screen, CardScreen)
        names = [s.name for s in screen.timeline._series]
        assert names == ["roll", "ref"]
        await wait_for(pilot, lambda: app.snapshot.card.phase == "done", 15.0, "the end")
        await wait_for(
            pilot,
            lambda: app.snapshot.card.figure9 is not None,
            30.0,
            "Figure 9 from the log",
        )
        card = app.snapshot.card
        assert card.figure9 is not None
        assert card.outcome == "completed" and not card.figure9.aborted
        cols = figure9_columns(load_mcap(card.log_path))  # what replay draws, in degrees
        row = card.figure9.angle_deg[len(card.figure9.angle_deg) // 2]  # a thinned row ...
        k = int(np.flatnonzero(cols["t_s"] == row[0])[0])  # ... is one of replay's samples
        assert row[1] == pytest.approx(np.degrees(cols["roll_rad"][k]))
        await wait_for(pilot, lambda: screen.figure_view, UI_WAIT_S, "the figure view")
        await pilot.pause(0.3)
        text = screen_text(app)
        for title in ("(a) roll °", "(b) °/s", "(c) PWM µs", "COMPLETED"):
            assert title in text

        await pilot.press("5")
        await wait_for(pilot, lambda: isinstance(app.screen, FlightsScreen), UI_WAIT_S, "flights")
        flights = app.screen
        assert isinstance(flights, FlightsScreen)
        log = Path(card.log_path)
        await wait_for(pilot, lambda: log in flights.flights, 20.0, "the card's log read")
        flight = flights.flights[log][1]
        assert flight.card == CARD.stem and flight.outcome == "completed"
        assert [round(r.size_deg) for r in flight.steps] == [8, -8]


@sync
async def test_an_aborted_card_is_marked_in_its_figure_and_in_the_flights(
    sitl: SitlProcess,  # noqa: F811
    tmp_path: Path,
) -> None:
    from coaxgcs.console.flights import read_flight
    from tests.coaxgcs.ui.screen_text import screen_text

    card_path = onboard_card(tmp_path, CARD.stem)  # the console's marks, whoever flies
    async with console(sitl, tmp_path, card_path=card_path) as (_engine, app, pilot):
        await _start_card(pilot, app)
        await wait_for(pilot, lambda: app.snapshot.card.progress > 0.4, 20.0, "part flown")
        await pilot.press("ctrl+x")
        await wait_for(
            pilot,
            lambda: app.snapshot.card.figure9 is not None,
            30.0,
            "Figure 9 of the aborted card",
        )
        card = app.snapshot.card
        assert card.figure9 is not None
        assert card.outcome == "aborted" and card.figure9.aborted
        await pilot.pause(0.3)
        text = screen_text(app)
        assert "ABORTED at" in text and "┃" in text
        assert "COMPLETED" not in text
        flight = read_flight(Path(card.log_path))
        assert flight.outcome == "aborted" and "operator abort" in flight.reason
