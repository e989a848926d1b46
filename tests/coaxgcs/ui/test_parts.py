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
