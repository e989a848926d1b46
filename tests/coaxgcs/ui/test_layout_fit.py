"""At 80x24 and 120x40 no number is cut, on every screen with fixed data (issue 14, item 3):
the status bar keeps the card's outcome and progress whole, the footer fits 80 columns with
the simulator's R, the parameter units have their own column, and counts read "1 parameter".
The same rule (tests/coaxgcs/ui/cut_numbers.py) is checked in a real terminal by
test_tmux_80x24.py."""

from __future__ import annotations

import asyncio
import dataclasses
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

import pytest
from textual.widgets import Footer
from textual.widgets._footer import FooterKey

from coaxgcs.console.params_model import contract_ranges
from coaxgcs.console.state import EventLine, ParamRow, ParamsView, SimulatorView, Snapshot
from coaxgcs.ui.app import ConsoleApp
from coaxgcs.ui.source import FixedSource
from tests.coaxgcs.ui.cut_numbers import cut_numbers
from tests.coaxgcs.ui.fixtures import T0, card_files, flying_snapshot, redrawn
from tests.coaxgcs.ui.result_fixtures import result_snapshot
from tests.coaxgcs.ui.screen_text import screen_text

SIZES = [(80, 24), (120, 40)]


def contract_params(snap: Snapshot) -> Snapshot:
    """``snap`` with the whole coaxgcs SITL table (its ranges and meanings with units)."""
    rows = tuple(
        ParamRow(name, 1.0, 9, lo, hi, doc)
        for name, (lo, hi, doc) in sorted(contract_ranges().items())
    )
    view = ParamsView(received=len(rows), total=len(rows), rows=rows, generation=1)
    return dataclasses.replace(snap, params=view)


def exited(snap: Snapshot) -> Snapshot:
    """``snap`` after the built-in SITL was killed."""
    sim = SimulatorView("exited", 4242, "killed by signal 9 (SIGKILL)", ("sitl: bye",), 0)
    link = dataclasses.replace(snap.link, state="lost")
    return dataclasses.replace(snap, simulator=sim, link=link)


def _drive(
    snap: Snapshot,
    size: tuple[int, int],
    visits: list[list[str]],
    check: Callable[[ConsoleApp, int], Any],
) -> None:
    """One app on ``snap``: for each visit, press its keys, then ``check(app, visit index)``."""

    async def go() -> None:
        app = ConsoleApp(FixedSource(snap, card_files()))
        async with app.run_test(size=size) as pilot:
            await redrawn(pilot, app)
            for k, keys in enumerate(visits):
                for key in keys:
                    await pilot.press(key)
                await redrawn(pilot, app)
                result = check(app, k)
                if isinstance(result, Awaitable):
                    await result

    asyncio.run(go())


def _lines(app: ConsoleApp) -> list[str]:
    return screen_text(app).split("\n")


def _no_cut(width: int, where: list[str]) -> Callable[[ConsoleApp, int], None]:
    def check(app: ConsoleApp, k: int) -> None:
        cuts = cut_numbers(_lines(app), width)
        assert not cuts, f"{where[k]}:\n" + "\n".join(map(str, cuts))

    return check


#: Each fixed snapshot and the screens shown on it (keys pressed, one list per screen).
VISITS: dict[str, tuple[Callable[[], Snapshot], list[list[str]]]] = {
    "flying": (flying_snapshot, [["1"], ["2"], ["4"]]),
    "result": (result_snapshot, [["2"], ["f"]]),
    "aborted": (lambda: result_snapshot(aborted=True), [["2"]]),
    "params": (lambda: contract_params(flying_snapshot()), [["3"], ["pagedown"], ["end"]]),
    "exited": (lambda: exited(flying_snapshot()), [["1"], ["3"]]),
}


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
@pytest.mark.parametrize("name", list(VISITS))
def test_no_number_is_cut(name: str, size: tuple[int, int]) -> None:
    make, visits = VISITS[name]
    _drive(make(), size, visits, _no_cut(size[0], [f"{name} {v}" for v in visits]))


SCREEN_KEYS = [["1"], ["2"], ["3"], ["4"], ["5"]]


def test_the_status_bar_keeps_progress_and_outcome_whole_at_80() -> None:
    """'running 69%' and 'completed' (they were 'runn…' and 'complet…') on every screen."""

    def running(app: ConsoleApp, k: int) -> None:
        status = _lines(app)[0]
        assert "running 69%" in status and status.rstrip().endswith("Ctrl+X ABORT"), status

    def completed(app: ConsoleApp, k: int) -> None:
        status = _lines(app)[0]
        assert "completed" in status, status

    _drive(flying_snapshot(), (80, 24), SCREEN_KEYS, running)
    _drive(result_snapshot(), (80, 24), SCREEN_KEYS, completed)


def test_the_footer_fits_80_columns_with_restart_sim() -> None:
    """Once the built-in SITL has exited, R Restart sim shows and the footer still ends with
    '? Help Q Quit' inside 80 columns on every screen (it ran off the edge on the card, log
    and flights screens); arm, disarm and hold leave it (there is no vehicle)."""

    def check(app: ConsoleApp, k: int) -> None:
        footer = app.screen.query_one(Footer)
        keys = list(footer.query(FooterKey))
        assert keys, "no footer keys"
        right = max(key.region.right for key in keys)
        assert right <= 80, f"screen {k + 1}: the footer ends at column {right}"
        line = _lines(app)[-1]
        assert "R Restart sim" in line and line.rstrip().endswith("? Help Q Quit"), line
        assert "Arm" not in line and "Hold" not in line and "Refresh" not in line, line

    _drive(exited(flying_snapshot()), (80, 24), SCREEN_KEYS, check)


def test_every_parameter_unit_is_shown_whole_in_its_own_column_at_80x24() -> None:
    """The meaning's unit (after its last comma) has a column; the meaning wraps at spaces."""
    from coaxgcs.ui.screens.params import split_unit

    snap = contract_params(flying_snapshot())
    units = {r.name: split_unit(r.doc)[1] for r in snap.params.rows}
    assert {"N·m", "kg·m²", "rad/s²", "ms", "µs", "deg"} <= set(units.values())

    async def go() -> None:
        app = ConsoleApp(FixedSource(snap, card_files()))
        async with app.run_test(size=(80, 24)) as pilot:
            await redrawn(pilot, app)
            await pilot.press("3")
            await redrawn(pilot, app)
            seen: set[str] = set()
            for _ in range(len(units)):  # down the whole table, a screen at a time
                for line in _lines(app):
                    cells = line.split()
                    if cells and cells[0] in units:
                        seen.add(cells[0])
                        if units[cells[0]]:
                            assert f"  {units[cells[0]]}  " in line, (cells[0], line)
                if seen == set(units):
                    break
                await pilot.press("pagedown")
                await redrawn(pilot, app, 1)
            assert seen == set(units), sorted(set(units) - seen)

    asyncio.run(go())


def test_counts_of_one_are_singular() -> None:
    """'1 parameter', '1 of 1 line' (the console said '1 parameters')."""
    snap = flying_snapshot()
    one = dataclasses.replace(
        snap,
        params=dataclasses.replace(snap.params, rows=snap.params.rows[:1], results=()),
        events=(EventLine(T0, "statustext", "Armed"),),
    )

    def check(app: ConsoleApp, k: int) -> None:
        text = screen_text(app)
        if k == 0:
            assert "1 parameter " in text and "1 parameters" not in text
        else:
            assert "1 of 1 line " in text and "1 lines" not in text

    _drive(one, (80, 24), [["3"], ["4"]], check)


def test_flights_screen_has_no_cut_number(tmp_path: Path) -> None:
    from tests.coaxgcs.ui.test_flights import flights_app, open_flights, write_logs

    write_logs(tmp_path / "logs")

    async def go() -> None:
        for size in SIZES:
            app = flights_app(tmp_path / "logs")
            async with app.run_test(size=size) as pilot:
                await open_flights(pilot, app)
                for keys in ([], ["enter"]):
                    for key in keys:
                        await pilot.press(key)
                    await redrawn(pilot, app)
                    cuts = cut_numbers(_lines(app), size[0])
                    assert not cuts, "\n".join(map(str, cuts))

    asyncio.run(go())
