"""``.parm`` files: load, save, diff."""

from __future__ import annotations

from pathlib import Path

import pytest

from coaxgcs.errors import ConfigError
from coaxgcs.params import parmfile
from coaxgcs.params.encoding import f32


def test_load_accepts_comments_commas_and_tabs(tmp_path: Path) -> None:
    p = tmp_path / "a.parm"
    p.write_text("# MAVProxy style\nATC_RAT_RLL_P 0.135\nMP_STYLE,2 # trailing\n\tTAB\t-1e-3\n\n")
    assert parmfile.load(p) == {"ATC_RAT_RLL_P": 0.135, "MP_STYLE": 2.0, "TAB": -0.001}


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("A 1 2\n", "line 1.*expected 'NAME VALUE'"),
        ("OK 1\nB x\n", "line 2.*B: expected a number"),
        ("A 1\nA 2\n", "A appears twice"),
        ("A nan\n", "finite"),
        ("THIS_NAME_IS_TOO_LONG 1\n", "not a parameter id"),
    ],
)
def test_bad_files_refused_naming_file_and_line(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "bad.parm"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match) as info:
        parmfile.load(p)
    assert "bad.parm" in str(info.value)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="file not found"):
        parmfile.load(tmp_path / "none.parm")


def test_save_round_trips_float32_values_exactly(tmp_path: Path) -> None:
    values = {"B": f32(0.1), "A": f32(12345.678), "INT": 7.0, "TINY": f32(1.2e-7), "L": -9876.5}
    p = tmp_path / "s.parm"
    parmfile.save(p, values, header="pulled from vehicle 1/1")
    text = p.read_text()
    assert text.splitlines()[0] == "# pulled from vehicle 1/1"
    assert "B 0.1\n" in text and "INT 7\n" in text  # short, readable numbers
    loaded = parmfile.load(p)
    assert list(loaded) == ["A", "B", "INT", "L", "TINY"]
    assert {k: f32(v) for k, v in loaded.items()} == values


def test_diff_shows_added_removed_and_changed() -> None:
    old = {"A": 1.0, "B": 2.0, "C": f32(0.1)}
    new = {"A": 1.5, "C": 0.1, "D": 4.0}
    d = parmfile.diff(old, new)
    assert d.changed == {"A": (1.0, 1.5)}  # C equal within float32 precision
    assert d.added == {"D": 4.0} and d.removed == {"B": 2.0}
    assert d.lines() == ["~ A 1 -> 1.5", "+ D 4 (only in file)", "- B 2 (only in vehicle)"]
    assert parmfile.diff(new, new).empty


def test_diff_lines_carry_notes_for_the_names_given() -> None:
    d = parmfile.diff({"A": 1.0, "B": 2.0, "C": 3.0}, {"A": 1.5, "B": 2.0, "D": 4.0})
    lines = d.lines(notes={"A": "push skips it", "C": "gone"})
    assert lines == [
        "~ A 1 -> 1.5 (push skips it)",
        "+ D 4 (only in file)",
        "- C 3 (only in vehicle) (gone)",
    ]
