"""The console's start (issue 14 item 1), against the real built-in SITL: the splash is the
first paint, drawn while the SITL and the link are still starting, then the flight screen;
the parameters download at connect without a key; every screen says what to do next; the card
screen has a card highlighted, so the first Enter chooses it.

The first paint's time is a benchmark (``benchmarks/tui_first_paint.py``); here it is judged
by events: what had started when the splash was drawn.
"""

from __future__ import annotations

import argparse
import asyncio
import re
import threading
from pathlib import Path

import pytest
from textual.widgets import OptionList

from coaxgcs.console.engine import Engine, EngineOptions
from coaxgcs.console.remote import RemoteEngine
from coaxgcs.console.starting import StartingEngine
from coaxgcs.console.state import ParamsView, Snapshot
from coaxgcs.errors import ConfigError, FlightTestError
from coaxgcs.ui.app import ConsoleApp
from coaxgcs.ui.launch import build_engine
from coaxgcs.ui.screens.card import CardScreen
from coaxgcs.ui.screens.flight import FlightScreen
from coaxgcs.ui.screens.flights import FlightsScreen
from coaxgcs.ui.screens.log import LogScreen
from coaxgcs.ui.screens.params import ParamsScreen
from coaxgcs.ui.screens.splash import SplashScreen
from coaxgcs.ui.widgets.status import status_text
from tests.coaxgcs.ui.test_pilot import (
    SIZE,
    UI_WAIT_S,
    press_for,
    quick_keys,  # noqa: F401 - the autouse fixture, for this module too
    sync,
    text_of,
    wait_for,
)


def _start_while_downloading(engine: Engine) -> str:
    """Start a download, and a card while it runs; why the card was refused.

    A loopback download is over in tens of ms, so a poll of ``downloading`` can miss it on a
    loaded machine (the CI run of stop 19 did). The download is held at its first progress
    report instead, until the card has been tried: judged by events, not by luck."""
    in_download, tried = threading.Event(), threading.Event()
    progress = engine.params.progress

    def held(received: int, total: int) -> None:
        progress(received, total)
        if not in_download.is_set():
            in_download.set()
            tried.wait(10.0)

    engine.params.progress = held  # type: ignore[method-assign]
    try:
        engine.refresh_params()
        assert in_download.wait(10.0), "no download"
        with pytest.raises(FlightTestError) as refused:
            engine.start_card()
    finally:
        tried.set()
        engine.params.progress = progress  # type: ignore[method-assign]
    return str(refused.value)


def test_the_status_bar_shows_the_download_s_progress() -> None:
    snap = Snapshot(params=ParamsView(received=37, total=142, downloading=True), busy="x")
    assert "params 37/142" in status_text(snap, "flight").plain


@pytest.mark.e2e  # starts the built-in SITL
@sync
async def test_splash_first_then_flight_screen_parameters_at_connect_and_hints(
    tmp_path: Path,
) -> None:
    engine = Engine(EngineOptions(card_path=None, log_dir=tmp_path, figures=False))
    engine.start(wait=False)  # as the engine process does: the SITL starts in a thread
    try:
        app = ConsoleApp(engine)
        async with app.run_test(size=SIZE) as pilot:
            await wait_for(pilot, lambda: app.splash_painted_at is not None, 10.0, "a paint")
            # The first paint came while the SITL and the link were still starting.
            assert app.starting_at_first_paint is True
            await wait_for(pilot, lambda: app.flight_shown_at is not None, 30.0, "the flight")
            painted, flight = app.splash_painted_at, app.flight_shown_at
            assert painted is not None and flight is not None and painted < flight
            assert isinstance(app.screen, FlightScreen)
            splash = app.get_screen_stack("splash")[0]
            assert isinstance(splash, SplashScreen)
            assert "the built-in SITL on a free loopback port" in str(splash.text.render())
            await wait_for(pilot, lambda: app.snapshot.link.state == "up", 15.0, "the link")
            # No R pressed: the table comes at connect.
            await wait_for(pilot, lambda: len(app.snapshot.params.rows) > 100, 20.0, "params")
            texts = [e.text for e in app.snapshot.events if e.kind == "params"]
            assert "downloading the parameter table (at connect)" in texts
            assert any(t.endswith("parameters downloaded") for t in texts), texts

            def hint() -> str:
                return text_of(app, "#hint")

            await wait_for(pilot, lambda: "press 2 to choose a card" in hint(), UI_WAIT_S, hint())
            await press_for(pilot, app, "2", CardScreen)
            cards = app.screen.query_one("#card-list", OptionList)
            await wait_for(pilot, lambda: cards.highlighted == 0, UI_WAIT_S, "a highlighted card")
            assert "Enter chooses it" in hint()
            first = cards.get_option_at_index(0).id
            assert first is not None
            await pilot.press("enter")  # the first Enter chooses the highlighted card
            await wait_for(pilot, lambda: app.snapshot.card.path == first, UI_WAIT_S, "the card")
            name = app.snapshot.card.name
            await wait_for(pilot, lambda: f"S flies {name!r}" in hint(), UI_WAIT_S, hint())
            # While the table downloads a card is refused (its preflight times the loop).
            refused = await asyncio.to_thread(_start_while_downloading, engine)
            assert re.match(r"the parameter table is still downloading \(\d+/", refused)
            assert engine.run is None
            await wait_for(pilot, lambda: not engine.params.view().downloading, 20.0, "done")
            await press_for(pilot, app, "3", ParamsScreen)
            await wait_for(pilot, lambda: "/ searches" in hint(), UI_WAIT_S, hint())
            await press_for(pilot, app, "4", LogScreen)
            await wait_for(pilot, lambda: "K filters by kind" in hint(), UI_WAIT_S, hint())
            await press_for(pilot, app, "1", FlightScreen)
            await wait_for(
                pilot, lambda: f"then S to fly card {name!r}" in hint(), UI_WAIT_S, hint()
            )
    finally:
        engine.close()


@sync
async def test_a_configuration_error_is_shown_on_the_splash_and_raised_after_it(
    tmp_path: Path,
) -> None:
    """``coaxgcs tui``'s way (:func:`coaxgcs.ui.launch.run_console`): the configuration loads
    after the first paint; refused, nothing starts, the splash says why, Q ends the console
    with exit 1 and the error is raised again for the command line's one-line message."""

    def build() -> RemoteEngine:
        raise ConfigError(tmp_path / "airframe.toml", "inertia.Ixx_kg_m2", "expected > 0")

    source = StartingEngine(build, ["the console engine in its own process"], tmp_path).start()
    app = ConsoleApp(source)
    async with app.run_test(size=SIZE) as pilot:
        splash = app.screen
        assert isinstance(splash, SplashScreen)
        await wait_for(pilot, lambda: "expected > 0" in str(splash.text.render()), 5.0, "why")
        drawn = str(splash.text.render())
        assert "✘ the airframe and controller configuration" in drawn
        assert app.snapshot.startup.error.startswith("the console did not start: ")
        assert "nothing sent" in source.abort("test")  # nothing exists to send to
        await pilot.press("q")
        await wait_for(pilot, lambda: app.return_value is not None, 5.0, "the end")
    assert app.return_value == 1  # what run() returns: the command's exit code
    source.close()
    with pytest.raises(ConfigError, match=r"inertia\.Ixx_kg_m2: expected > 0"):
        source.raise_failure()


@pytest.mark.e2e  # starts the engine's process and the built-in SITL
@sync
async def test_the_command_line_s_way_loads_the_configuration_after_the_splash(
    tmp_path: Path,
) -> None:
    args = argparse.Namespace(
        connect=None, card=None, signing_key=None, log_dir=tmp_path, rate=100.0
    )
    steps = ["engine", "sitl", "rec", "link"]
    source = StartingEngine(lambda: build_engine(args), steps, args.log_dir)
    try:
        app = ConsoleApp(source, on_first_paint=source.start)  # as run_console wires it
        async with app.run_test(size=SIZE) as pilot:
            await wait_for(pilot, lambda: app.splash_painted_at is not None, 10.0, "a paint")
            assert app.starting_at_first_paint is True
            await wait_for(pilot, lambda: isinstance(app.screen, FlightScreen), 60.0, "flight")
            await wait_for(pilot, lambda: app.snapshot.link.state == "up", 20.0, "the link")
            assert "built-in SITL" in app.snapshot.link.connection
            await press_for(pilot, app, "5", FlightsScreen)  # lists --log-dir, not ./logs
            assert app.screen.log_dir == tmp_path  # type: ignore[attr-defined]
    finally:
        source.close()
    source.raise_failure()  # nothing failed
