"""The console's pure parts: plot geometry, snapshot thinning, parameter checks, headless core."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from coaxgcs.console.params_model import ParamModel, problem
from coaxgcs.console.remote import thin
from coaxgcs.console.state import ParamRow
from coaxgcs.console.telemetry import Ring
from coaxgcs.params.client import DownloadDone, ParamValue, SetDone
from coaxgcs.ui.widgets.plot import Series, _dots, y_range
from coaxgcs.wire.codec import mavlink

REAL = mavlink.MAV_PARAM_TYPE_REAL32
INT = mavlink.MAV_PARAM_TYPE_INT32


def test_plot_dots_join_columns_and_stay_on_the_grid() -> None:
    xy = np.array([[0.0, 0.0], [1.0, 10.0], [2.0, 0.0]])
    d = _dots(xy, 0.0, 2.0, 0.0, 10.0, w=21, h=11)
    assert d[:, 0].min() == 0 and d[:, 0].max() == 20
    assert d[:, 1].min() == 0 and d[:, 1].max() == 10
    # The jump from 0 to 10 is one unbroken vertical run at the middle column.
    assert set(d[d[:, 0] == 10][:, 1].astype(int)) == set(range(11))


def test_plot_ignores_points_outside_the_window_and_nan() -> None:
    xy = np.array([[-5.0, 1.0], [0.5, math.nan], [1.0, 1.0]])
    d = _dots(xy, 0.0, 2.0, 0.0, 2.0, w=10, h=4)
    assert len(d) == 1


def test_y_range_covers_the_data_with_a_minimum_span() -> None:
    flat = Series("a", np.array([[0.0, 5.0], [1.0, 5.0]]), "red")
    lo, hi = y_range([flat], min_span=2.0)
    assert lo < 5.0 < hi and hi - lo >= 2.0
    wide = Series("b", np.array([[0.0, -10.0], [1.0, 30.0]]), "red")
    lo, hi = y_range([flat, wide], min_span=2.0)
    assert lo <= -10.0 and hi >= 30.0


def test_thin_keeps_the_newest_row_and_bounds_the_count() -> None:
    rows = np.column_stack([np.arange(2501.0), np.arange(2501.0)])
    out = thin(rows, 600)
    assert len(out) <= 601 and out[-1, 0] == 2500.0
    assert np.all(np.diff(out[:, 0]) > 0)
    assert thin(rows[:10], 600) is not None and len(thin(rows[:10], 600)) == 10


def test_ring_returns_rows_in_order_after_wrapping() -> None:
    ring = Ring(capacity=5, width=1)
    for t in range(8):
        ring.append(float(t), 10.0 * t)
    rows = ring.since(-math.inf)
    assert rows[:, 0].tolist() == [3.0, 4.0, 5.0, 6.0, 7.0]
    assert ring.since(6.0)[:, 1].tolist() == [60.0, 70.0]


def test_parameter_problems_name_the_parameter_and_the_range() -> None:
    row = ParamRow("ARM_LEVEL_DEG", 5.0, REAL, 0.5, 90.0)
    assert problem(row, 7.5) is None
    assert problem(row, 500.0) == "ARM_LEVEL_DEG=500 out of range [0.5, 90]"
    assert "not a finite number" in (problem(row, math.nan) or "")
    assert problem(ParamRow("MPC_N", 20.0, INT), 2.5) == "MPC_N=2.5 is not an integer"


def test_param_model_refuses_before_sending_and_keeps_read_backs() -> None:
    model = ParamModel()
    values = {
        "ARM_LEVEL_DEG": ParamValue("ARM_LEVEL_DEG", 5.0, REAL, 0),
        "DIST_MODE": ParamValue("DIST_MODE", 0.0, INT, 1),
    }
    model.downloaded(DownloadDone(values, 2, ()), sitl=True)  # ranges of the SITL contract
    allowed, refused = model.check({"ARM_LEVEL_DEG": 6.0, "DIST_MODE": 9.0, "NOPE": 1.0})
    assert allowed == {"ARM_LEVEL_DEG": 6.0}
    reasons = {r.name: r.reason for r in refused}
    assert "out of range [0, 4]" in reasons["DIST_MODE"]
    assert "no such parameter" in reasons["NOPE"]
    rows = model.record_results(
        refused,
        {
            "ARM_LEVEL_DEG": SetDone("ARM_LEVEL_DEG", 6.0, 6.0, True, 1, "verified"),
        },
    )
    assert [r.ok for r in rows] == [False, False, True]
    assert model.values()["ARM_LEVEL_DEG"] == 6.0
    assert model.view().generation > 0


@pytest.mark.e2e  # starts a process
def test_the_engine_runs_without_textual() -> None:
    code = (
        "import sys; import coaxgcs.console.engine, coaxgcs.console.remote; "
        "print(any(m == 'textual' or m.startswith('textual.') for m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_the_card_view_shows_the_limits_and_says_which_are_defaults(tmp_path: Path) -> None:
    """A card without [limits] flies the defaults: the console's preflight panel says so."""
    from coaxgcs.console.engine import Engine, EngineOptions
    from coaxgcs.ui.screens.card import checks_text

    bare = tmp_path / "bare.toml"
    bare.write_text('name = "bare"\n[[roll]]\nkind = "step"\nangle_deg = 5.0\nduration_s = 1.0\n')
    engine = Engine(EngineOptions(card_path=bare, log_dir=tmp_path))  # not started: no link
    try:
        view = engine.snapshot().card
    finally:
        engine.close()
    assert view.limits.endswith("(all defaults: the card sets no [limits])")
    assert "link silence < 0.5 s" in view.limits
    shown = checks_text(view).plain
    assert f"abort limits {view.limits}" in shown


# ---------------------------------------------------------------- issue 14 items 3 and 6


def test_tick_row_labels_round_times_at_their_columns() -> None:
    from coaxgcs.ui.widgets.plot import tick_row

    row = tick_row(0.0, 12.0, 61)
    assert len(row) == 61
    labels = row.split()
    assert labels[0] == "0" and "12" in labels
    steps = [float(x) for x in labels if x != "s"]
    assert steps == sorted(set(steps))
    # A label starts at the column of its value (6 s in the middle of 0..12 over 61).
    assert row.index("6") == 30
    assert tick_row(0.0, 0.0, 20).strip() == ""  # no span: no ticks, no crash


def test_plot_draws_vertical_marks_and_time_ticks() -> None:
    import asyncio

    from textual.app import App, ComposeResult

    from coaxgcs.ui.widgets.plot import TracePlot, VLine

    class One(App[None]):
        def compose(self) -> ComposeResult:
            yield TracePlot("roll °", x_ticks=True, id="p")

    async def run() -> tuple[str, int]:
        app = One()
        async with app.run_test(size=(60, 8)) as pilot:
            plot = app.query_one(TracePlot)
            xy = np.column_stack([np.linspace(0, 10, 50), np.linspace(0, 5, 50)])
            plot.show([Series("roll", xy, "green")], 0.0, 10.0, vlines=[VLine(5.0, "red", "┃")])
            await pilot.pause()
            return str(plot.render()), plot.size.height

    text, height = asyncio.run(run())
    lines = text.split("\n")
    assert len(lines) == height  # legend, dot rows, ticks
    assert "┃" in text  # the abort mark
    assert lines[-1].split()[:3] == ["0", "1", "2"]  # the time ticks row


def test_maneuver_rows_show_each_segments_size(tmp_path: Path) -> None:
    """Doublet, 3-2-1-1 and chirp rows give their amplitude (issue 14 item 3), numbers first."""
    from coaxgcs.console.views import maneuvers
    from coaxgcs.session.card import load_card

    rows = maneuvers(load_card(Path(__file__).parents[3] / "configs/cards/maneuvers.toml"))
    by_kind = {r.split()[-1]: r for r in rows}
    assert "+0.0→+5.0°" in by_kind["ramp"]
    assert "±5.0°" in by_kind["doublet"] and "±4.0°" in by_kind["3-2-1-1"]
    assert "±3.0° 0.2-2Hz" in by_kind["chirp"]
    assert not any("+0.0 -> +0.0" in r for r in rows)
    assert max(len(r) for r in rows) <= 34  # the card screen's left column


def test_figure9_panels_and_flights_come_from_replay(tmp_path: Path) -> None:
    """The panels are replay's Figure 9 columns in degrees; the flights list reads card logs
    (never the console's own), their steps with replay.metrics.analyze, compared as replay
    --compare does."""
    from coaxgcs.console.flights import compare_flights, flight_files, read_flight
    from replay.figures import figure9_columns
    from replay.mcap_log import load_mcap
    from replay.metrics import analyze
    from tests.replay.mcap_fixtures import write_flight

    write_flight(tmp_path / "a-20261220-100000.mcap", params={"MPC_N": 20.0})
    write_flight(tmp_path / "b-20261220-110000.mcap", (0.15, -0.1), params={"MPC_N": 25.0})
    (tmp_path / "console-20261220-100000.mcap").write_bytes(b"not a flight")
    (tmp_path / "broken-20261220-120000.mcap").write_bytes(b"not mcap at all")
    files = flight_files(tmp_path)
    assert sorted(f.path.name for f in files) == [
        "a-20261220-100000.mcap",
        "b-20261220-110000.mcap",
        "broken-20261220-120000.mcap",
    ]
    flights = {f.path.name: read_flight(f) for f in files}
    broken = flights["broken-20261220-120000.mcap"]
    assert broken.outcome == "unreadable" and "broken-20261220-120000.mcap" in broken.reason
    a = flights["a-20261220-100000.mcap"]
    log = load_mcap(a.path)
    cols = figure9_columns(log)
    assert a.panels is not None
    # Thinned rows of replay's own columns, in degrees.
    row = a.panels.angle_deg[10]
    k = int(np.flatnonzero(cols["t_s"] == row[0])[0])
    assert row[1] == pytest.approx(math.degrees(cols["roll_rad"][k]))
    assert len(a.panels.pwm_us) and len(a.panels.expected_rate_deg_s)
    want = analyze(log)
    assert [r.size_deg for r in a.steps] == pytest.approx(
        [math.degrees(m.step.size_rad) for m in want]
    )
    assert a.steps[0].settling_5pct_s == pytest.approx(want[0].values["settling_5pct_s"])
    assert a.outcome == "unfinished"  # the fixture writes no end of session
    c = compare_flights(a, flights["b-20261220-110000.mcap"])
    assert c.differences == {"params.MPC_N": ("20.0", "25.0")}
    assert c.step_counts == (4, 2) and len(c.aligned[0]) == 4
    assert "parameters that differ" in c.table


def test_tick_row_leaves_the_last_column_to_no_digit() -> None:
    """A label that would end at the right edge ends one column short (a digit in the
    terminal's last column reads as a number cut there)."""
    from coaxgcs.ui.widgets.plot import tick_row

    for x1, width in ((3.5, 47), (12.0, 61), (3.0, 40), (10.0, 20)):
        row = tick_row(0.0, x1, width)
        assert len(row) == width and not row[-1].isdigit(), (x1, width, row)


def test_a_plot_note_is_shortened_at_a_word_never_after_a_number() -> None:
    from coaxgcs.ui.widgets.plot import shorten_note

    note = "last 10 s, vehicle time"
    assert shorten_note(note, 40) == note
    assert shorten_note(note, 12) == "last 10 s,…"
    assert shorten_note(note, 9) == "last…"  # not "last 10 …"
    assert shorten_note("F: Figure 9", 10) == "F: Figure…"
    assert shorten_note("F: Figure 9", 2) == ""


def test_a_plot_draws_only_on_change_and_at_most_plot_max_hz_the_last_call_drawn() -> None:
    """An unchanged show() draws nothing; a burst of shows is drawn at most PLOT_MAX_HZ (the
    console benchmark's CPU), and the last one always is."""
    import asyncio

    from textual.app import App, ComposeResult

    from coaxgcs.ui.widgets.plot import PLOT_MAX_HZ, TracePlot
    from tests.coaxgcs.ui.screen_text import screen_text

    class One(App[None]):
        def compose(self) -> ComposeResult:
            yield TracePlot("roll °", id="p")

    def series(v: float) -> list[Series]:
        return [Series("roll", np.array([[0.0, 0.0], [1.0, v]]), "red")]

    async def go() -> None:
        app = One()
        async with app.run_test(size=(60, 10)) as pilot:
            plot = app.query_one(TracePlot)
            plot.show(series(1.0), 0.0, 1.0)
            await pilot.pause(0.3)
            drawn = plot.renders
            assert drawn >= 1
            for _ in range(5):  # the same data: nothing to draw
                plot.show(series(1.0), 0.0, 1.0)
                await pilot.pause()
            assert plot.renders == drawn
            start = asyncio.get_running_loop().time()
            for k in range(20):  # a burst within one period: at most two frames
                plot.show(series(2.0 + k), 0.0, 1.0)
            for _ in range(100):  # until the last one is on the screen (an event)
                await pilot.pause(0.02)
                if "roll +21.00" in screen_text(app):
                    break
            elapsed = asyncio.get_running_loop().time() - start
            assert "roll +21.00" in screen_text(app)
            assert plot.renders - drawn <= 1 + elapsed * PLOT_MAX_HZ, (plot.renders, elapsed)

    asyncio.run(go())
