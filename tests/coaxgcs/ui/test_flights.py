"""The flights screen (issue 14): the card logs of a log folder listed with card, date, outcome
and per-step results, one opened with its Figure 9 and table as replay computes them, two
compared with their parameter differences, as ``replay --compare`` does. The real app, real
MCAP files written by the project's recorder, read by replay."""

from __future__ import annotations

import asyncio
import math
import os
from pathlib import Path
from typing import Any

from coaxgcs.console.flights import _outcome, read_flight
from coaxgcs.ui.app import ConsoleApp
from coaxgcs.ui.screens.flights import FlightsScreen, steps_summary
from coaxgcs.ui.source import FixedSource
from replay.compare import compare
from replay.mcap_log import load_mcap
from replay.metrics import analyze
from tests.coaxgcs.ui.fixtures import card_files, flying_snapshot
from tests.coaxgcs.ui.screen_text import missing_whole, screen_text
from tests.replay.mcap_fixtures import write_flight

SIZE = (80, 24)
#: A fixed file time (2026-12-20 10:00 UTC): the fixture records no start time.
MTIME = 1_797_760_800


def write_logs(log_dir: Path) -> tuple[Path, Path]:
    """Two flights of different gains, and the console's own log (not a flight)."""
    log_dir.mkdir(parents=True, exist_ok=True)
    a = log_dir / "short-roll-step-20261220-100000.mcap"
    b = log_dir / "short-roll-step-20261220-110000.mcap"
    write_flight(a, params={"MPC_N": 20.0, "ARM_LEVEL_DEG": 5.0})
    write_flight(b, (0.15, -0.1), params={"MPC_N": 25.0, "ARM_LEVEL_DEG": 5.0})
    write_flight(log_dir / "console-20261220-095900.mcap", (0.1,))
    for k, p in enumerate((a, b)):
        os.utime(p, (MTIME + 3600 * k, MTIME + 3600 * k))
    return a, b


def flights_app(log_dir: Path) -> ConsoleApp:
    source = FixedSource(flying_snapshot(), card_files(), log_dir)
    return ConsoleApp(source)


async def open_flights(pilot: Any, app: ConsoleApp) -> FlightsScreen:
    """Key 5 (past the splash, if any), then wait until every log is read."""
    for _ in range(200):
        await pilot.pause(0.05)
        if app.current_mode == "flight":
            break
    await pilot.press("5")
    for _ in range(200):
        screen = app.screen
        if (
            isinstance(screen, FlightsScreen)
            and screen.order
            and len(screen.flights) == len(screen.order)
        ):
            await pilot.pause(0.2)
            return screen
        await pilot.pause(0.05)
    raise AssertionError("the flights were not read in 10 s")


def _run(tmp_path: Path, body: Any) -> None:
    a, b = write_logs(tmp_path / "logs")

    async def go() -> None:
        app = flights_app(tmp_path / "logs")
        async with app.run_test(size=SIZE) as pilot:
            screen = await open_flights(pilot, app)
            await body(pilot, app, screen, a, b)

    asyncio.run(go())


def test_the_list_gives_card_date_outcome_and_steps_whole_at_80x24(tmp_path: Path) -> None:
    async def body(pilot: Any, app: ConsoleApp, screen: FlightsScreen, a: Path, b: Path) -> None:
        assert screen.order == [b, a]  # newest first; the console's own log is no flight
        text = screen_text(app)
        assert "2 flights in " in text
        assert "12-20 10:00" in text and "12-20 11:00" in text  # UTC
        assert "cut short" in text  # no end of session in these logs
        for p in (a, b):
            steps = screen.flights[p][1].steps
            assert steps
            shown = steps_summary(steps).split()
            tokens = [t for t in shown if not t.startswith("+") or "/" in t]
            assert not missing_whole(text, tokens), missing_whole(text, tokens)
            # as replay measures them: size and 5 % settling of the first step
            want = analyze(load_mcap(p))[0]
            first = f"{math.degrees(want.step.size_rad):+.0f}/{want.values['settling_5pct_s']:.2f}"
            assert first in text

    _run(tmp_path, body)


def test_opening_a_flight_shows_its_figure9_and_replays_table(tmp_path: Path) -> None:
    async def body(pilot: Any, app: ConsoleApp, screen: FlightsScreen, a: Path, b: Path) -> None:
        await pilot.press("enter")  # the newest: b
        await pilot.pause(0.3)
        assert screen.opened is not None and screen.opened.path == b
        text = screen_text(app)
        for title in ("(a) roll °", "(b) °/s", "(c) PWM µs"):
            assert title in text
        metrics = analyze(load_mcap(b))
        numbers = []
        for m in metrics:
            numbers.append(f"{m.step.start_s:.2f}")
            numbers.append(f"{math.degrees(m.step.size_rad):+.1f}")
            numbers.append(f"{m.values['rise_time_s']:.2f}")
            numbers.append(f"{math.degrees(m.values['rms_error_rad']):.2f}")  # type: ignore[arg-type]
        assert not missing_whole(text, numbers), missing_whole(text, numbers)
        await pilot.press("escape")
        await pilot.pause(0.2)
        assert screen.opened is None and "2 flights in " in screen_text(app)

    _run(tmp_path, body)


def test_two_flights_compared_side_by_side_with_their_parameter_differences(
    tmp_path: Path,
) -> None:
    async def body(pilot: Any, app: ConsoleApp, screen: FlightsScreen, a: Path, b: Path) -> None:
        await pilot.press("m", "down", "c")  # A = b (newest), B = a
        await pilot.pause(0.3)
        c = screen.comparison
        assert c is not None
        want = compare([load_mcap(b), load_mcap(a)])
        assert c.differences == {k: tuple(v) for k, v in want.differences.items()}
        assert list(c.differences) == ["params.MPC_N"]  # ARM_LEVEL_DEG is the same in both
        text = screen_text(app)
        assert "params.MPC_N: A 25.0  B 20.0" in text
        assert "compare A" in text and "vs" in text
        rise = [f"{r.summary['rise_time_s'].mean:.3f}" for r in want.runs]
        assert not missing_whole(text, rise)

    _run(tmp_path, body)


def test_the_outcome_is_the_sessions_own_verdict(tmp_path: Path) -> None:
    a, _b = write_logs(tmp_path)
    log = load_mcap(a)
    ended = [{"kind": "step_end"}, {"kind": "session_end", "text": "aborted: tilt 31 deg > 30"}]
    assert _outcome(ended, log) == ("aborted", "tilt 31 deg > 30")
    done = [{"kind": "session_end", "text": "completed: all flown", "outcome": "completed"}]
    assert _outcome(done, log) == ("completed", "all flown")
    assert _outcome([], log)[0] == "unfinished"
    bad = tmp_path / "broken-20261220-120000.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n garbage")
    flight = read_flight(bad)
    assert flight.outcome == "unreadable" and str(bad) in flight.reason


def test_the_log_of_a_card_still_flying_is_listed_not_read(tmp_path: Path) -> None:
    """Reading it would take the CPU the off-board loop needs, and it is incomplete."""
    import dataclasses

    a, b = write_logs(tmp_path / "logs")
    snap = flying_snapshot()
    assert snap.card.running
    snap = dataclasses.replace(snap, card=dataclasses.replace(snap.card, log_path=str(b)))
    source = FixedSource(snap, card_files(), tmp_path / "logs")

    async def go() -> None:
        app = ConsoleApp(source)
        async with app.run_test(size=SIZE) as pilot:
            for _ in range(200):
                await pilot.pause(0.05)
                if app.current_mode == "flight" and app.snapshot.card.running:
                    break
            await pilot.press("5")
            for _ in range(200):
                screen = app.screen
                if isinstance(screen, FlightsScreen) and a in getattr(screen, "flights", {}):
                    break
                await pilot.pause(0.05)
            await pilot.pause(0.3)
            assert isinstance(screen, FlightsScreen)
            assert screen.order == [b, a] and b not in screen.flights
            assert "flying…" in screen_text(app)

    asyncio.run(go())
