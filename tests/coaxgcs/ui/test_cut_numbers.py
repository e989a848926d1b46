"""The cut-number rule (tests/coaxgcs/ui/cut_numbers.py) against lines the console drew
before issue 14's last fixes, and against lines that are fine."""

from __future__ import annotations

from tests.coaxgcs.ui.cut_numbers import cut_numbers

W = 80


def _rules(lines: list[str]) -> list[str]:
    return [c.rule for c in cut_numbers(lines, W)]


def test_an_ellipsis_after_a_number_is_a_cut() -> None:
    # The flight screen's link panel at 80x24 (46 columns), as it was.
    old = "lost 3 (0.1%) crc 1 sig 0 rtt 0.4ms outages 0…      │     ⢸          ⣧          "
    assert _rules([old]) == ["ellipsis"]
    assert _rules(["status 12.…"]) == ["ellipsis"]
    assert _rules(["done at 69%…"]) == ["ellipsis"]


def test_a_digit_in_the_last_column_is_a_cut() -> None:
    # The PWM plot's legend as it was: the third servo's value fell off the edge.
    old = "solve 0.31 ms latency 1.2 ms status solved    PWM µs  ━ s1 1540  ━ s2 1540  ━ s3"
    assert len(old) == W
    assert _rules([old]) == ["edge"]
    # tmux removes trailing blanks: a number ending before the edge is not at it.
    assert _rules(["x_s +8.00 +0.00"]) == []


def test_a_number_broken_by_wrapping_is_a_cut() -> None:
    # The card's step list as it was, wrapped in the middle of a number.
    assert _rules(["  0.50-  2.00 s  roll step +0.", "0 -> +10.0 deg"]) == ["wrapped"]
    assert _rules(["size +0.   │ next"]) == ["wrapped"]


def test_whole_numbers_names_and_text_cut_with_an_ellipsis_are_not() -> None:
    fine = [
        " card  link UP  disarmed HOLD | short-roll-step completed          Ctrl+X ABORT ",
        "fig9 short-roll-s…_figure9_roll .png .svg .csv",
        "short-roll-step offboard 3.5 s: One 8 deg rol…",
        " 1  0.50  +8.0   0.21   4.3  0.42  0.05  1.90 ",
        "   8.8┤          ⢰⠒⠒⢒⡶⠒⠒⠒⠒⠒⠒⠒⠒",
        "       0         0.5        1         1.5       2          2.5       3         s",
        "v1.2.3 and 3 s. Then more",
        "",
    ]
    assert _rules(fine) == []
