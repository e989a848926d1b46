"""Figure 9 files: PNG (300 dpi), PDF, SVG, CSV; three panels sharing time, the paper's style."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_hex
from PIL import Image

from replay.figures import ACTUAL_COLOR, EXPECTED_COLOR, figure9, write_figure9
from replay.flightlog import build
from tests.replay.helpers import synthetic_log


def test_files_exist_and_png_is_300_dpi(tmp_path: Path) -> None:
    log = synthetic_log()
    paths = write_figure9(log, tmp_path / "out", ["png", "pdf", "svg"], csv=True)
    assert [p.suffix for p in paths] == [".png", ".pdf", ".svg", ".csv"]
    for p in paths:
        assert p.is_file() and p.stat().st_size > 1000, p
    assert paths[1].read_bytes().startswith(b"%PDF")
    assert b"<svg" in paths[2].read_bytes()[:2000]
    with Image.open(paths[0]) as img:
        dpi = img.info["dpi"]
        assert min(dpi) >= 299.5
        assert img.size[0] >= 7 * 300 - 1


def test_three_panels_sharing_time_in_the_papers_colours() -> None:
    fig = figure9(synthetic_log(), "roll")
    axes = fig.axes
    assert len(axes) == 3
    a, b, c = axes
    assert a.get_shared_x_axes().joined(a, c) and a.get_shared_x_axes().joined(a, b)
    assert a.get_ylabel() == "roll (deg)"  # degrees by default, as the console shows
    assert b.get_ylabel() == "p (deg/s)"
    assert c.get_ylabel() == "PWM (µs)"
    assert "s" in c.get_xlabel()
    for ax in axes:
        actual, expected = ax.get_lines()[:2]
        assert to_hex(actual.get_color()) == ACTUAL_COLOR and actual.get_linestyle() == "-"
        assert to_hex(expected.get_color()) == EXPECTED_COLOR and expected.get_linestyle() == "--"
        # Four step starts, as dotted vertical lines.
        starts = [ln for ln in ax.get_lines() if ln.get_linestyle() == ":"]
        assert [np.asarray(ln.get_xdata())[0] for ln in starts] == pytest.approx(
            [1.0, 4.0, 7.0, 10.0]
        )


def test_units_agree_between_the_table_and_the_figure_and_legends_stay_off_the_data() -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from replay.metrics import step_metrics
    from replay.report import table
    from replay.steps import find_steps

    log = synthetic_log()
    steps = find_steps(log, "roll")
    deg, rad = figure9(log, "roll", steps), figure9(log, "roll", steps, units="rad")
    line_deg, line_rad = deg.axes[0].get_lines()[0], rad.axes[0].get_lines()[0]
    np.testing.assert_allclose(
        np.asarray(line_deg.get_ydata(), dtype=float),
        np.degrees(np.asarray(line_rad.get_ydata(), dtype=float)),
    )
    assert rad.axes[0].get_ylabel() == "roll (rad)"
    ms = [step_metrics(log, s) for s in steps]
    in_deg = table(ms, units="deg").splitlines()
    assert "size °" in in_deg[0] and f"{np.degrees(steps[0].size_rad):+.2f}" in in_deg[1]
    # Every legend sits beside its panel (right of the axes), not over the curves.
    FigureCanvasAgg(deg).draw()
    for ax in deg.axes:
        legend = ax.get_legend()
        assert legend is not None
        box = legend.get_window_extent()
        assert box.x0 >= ax.get_window_extent().x1 - 1


def test_an_aborted_card_is_marked_in_the_figure() -> None:
    import dataclasses

    log = dataclasses.replace(synthetic_log(), aborts=((5.5, "roll limit exceeded"),))
    fig = figure9(log, "roll")
    for ax in fig.axes:
        marks = [ln for ln in ax.get_lines() if np.asarray(ln.get_xdata())[0] == 5.5]
        assert len(marks) == 1
    legend = fig.axes[0].get_legend()
    assert legend is not None
    assert any(t.get_text().startswith("abort: roll limit") for t in legend.get_texts())


def test_csv_holds_the_plotted_data(tmp_path: Path) -> None:
    log = synthetic_log()
    (csv,) = write_figure9(log, tmp_path, [], csv=True)
    header = csv.read_text().splitlines()[0].split(",")
    assert header == [
        "t_s",
        "roll_rad",
        "roll_reference_rad",
        "roll_rate_rad_s",
        "roll_expected_rate_rad_s",
        "roll_pwm_us",
        "roll_expected_pwm_us",
    ]
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 0], log.t_s, atol=1e-9)
    np.testing.assert_allclose(data[:, 1], log.angle_rad[:, 0], rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(data[:, 5], log.pwm_us[:, 0])


def test_missing_expectations_are_labelled_not_hidden() -> None:
    src = synthetic_log()
    log = build(
        path="bare",
        source="synthetic",
        vehicle_time_s=src.t_s,
        angle_rad=src.angle_rad,
        rate_rad_s=src.rate_rad_s,
        reference_rad=src.reference_rad,
    )
    fig = figure9(log, "roll")
    legend = fig.axes[2].get_legend()
    assert legend is not None
    labels = [t.get_text() for t in legend.get_texts()]
    assert "expected PWM (not in log)" in labels
    with pytest.raises(ValueError, match="unknown figure format 'jpg'"):
        write_figure9(log, Path("unused"), ["jpg"])


def test_lines_break_at_link_gaps() -> None:
    log = synthetic_log((0.1,), drop=slice(200, 260))
    assert len(log.gaps) == 1
    fig = figure9(log, "roll")
    for ax in fig.axes:
        actual = ax.get_lines()[0]
        y = np.asarray(actual.get_ydata(), dtype=float)
        assert int(np.isnan(y).sum()) == 1  # one break, where the gap is
        x = np.asarray(actual.get_xdata(), dtype=float)
        assert x[np.isnan(y)][0] == pytest.approx(log.gaps[0].start_s)


def test_table_and_figure_share_card_time_when_the_log_holds_a_card(tmp_path: Path) -> None:
    from matplotlib.lines import Line2D

    from replay.log import load
    from replay.report import logs_json
    from replay.steps import find_steps
    from tests.replay.mcap_fixtures import write_flight

    starts: dict[float, list[float]] = {}
    for card_start_s in (0.0, 0.5):
        path = tmp_path / f"card{card_start_s}.mcap"
        write_flight(path, (0.1, -0.1, 0.2), hold_s=2.0, card_start_s=card_start_s)
        log = load(path)
        assert log.time_axis == "card time"
        steps = find_steps(log, "roll")
        starts[card_start_s] = [s.start_s for s in steps]
        fig = figure9(log, "roll", steps=steps)
        a, _b, c = fig.axes[:3]
        assert c.get_xlabel() == "time (s, card time)"
        step_lines = [
            float(np.asarray(ln.get_xdata())[0]) for ln in a.get_lines()
            if isinstance(ln, Line2D) and ln.get_linestyle() == ":"
        ]  # fmt: skip
        assert step_lines == pytest.approx(starts[card_start_s])  # the table's start_s
        # the first marker on the figure's axis is where the session marked the step
        assert log.markers[0].t_s == pytest.approx(1.0 - card_start_s, abs=0.02)
    assert len(starts[0.0]) == 3
    # a card that starts 0.5 s into the log moves every step 0.5 s earlier, in table and figure
    assert np.array(starts[0.5]) == pytest.approx(np.array(starts[0.0]) - 0.5, abs=1e-6)
    doc = logs_json([("x", [])], time_axes=[log.time_axis])
    assert doc["logs"][0]["time_axis"] == "card time"


def test_a_log_without_a_card_is_on_vehicle_time() -> None:
    log = synthetic_log()
    assert log.time_axis == "vehicle time"
    assert figure9(log).axes[2].get_xlabel() == "time (s, vehicle time)"
