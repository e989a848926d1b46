"""Find numbers a screen shows cut: the rule of the 80x24 checks (issue 14, item 3).

A screen is a list of lines, one per terminal row, as ``tmux capture-pane -p`` or the pilot's
compositor gives them. A number counts as cut when it

- ``ellipsis``: is followed by "…" (a digit, or a digit and "." or "%", right before it):
  an overflow ellipsis that fell inside or right after a number, which then may be missing
  digits ("outages 0…" was "outages 0 rx 305/s"; "1.5…" was "1.52");
- ``edge``: touches the terminal's right edge (a digit in the last column): the terminal
  cuts what does not fit there without a mark, so a number ending exactly at the edge cannot
  be told from one cut there; the layout leaves the last column to anything but digits;
- ``wrapped``: is broken over two lines by wrapping, which leaves a line (or a cell of it)
  ending in a digit and a bare decimal point ("+0." then "0 -> +10.0 deg").

What it cannot see: a number cut silently (no ellipsis) at the edge of a widget inside the
screen; the console's texts use ellipsis overflow for that reason, and its plots fit their
legends to their width.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

_ELLIPSIS = re.compile(r"\d[.%]?…")
#: A number then a bare point, then the end of the line, a run of blanks or a box border.
_WRAPPED = re.compile(r"(?<![\w.])[+-]?\d+\.(?=$| {2,}|\s*[│▎▊█┃|])")


@dataclass(frozen=True)
class Cut:
    """One cut number: where (row, column) and which rule, with the line around it."""

    row: int
    col: int
    rule: str
    line: str

    def __str__(self) -> str:
        return f"row {self.row} col {self.col} ({self.rule}): {self.line.rstrip()!r}"


def cut_numbers(lines: list[str], width: int) -> list[Cut]:
    """Every cut number of the screen ``lines`` (``width`` columns); see the module docstring.
    Lines may come with their trailing blanks removed (tmux does that)."""
    cuts = []
    for row, line in enumerate(lines):
        for m in _ELLIPSIS.finditer(line):
            cuts.append(Cut(row, m.start(), "ellipsis", line))
        if len(line) >= width and line[width - 1].isdigit():
            cuts.append(Cut(row, width - 1, "edge", line))
        for m in _WRAPPED.finditer(line):
            cuts.append(Cut(row, m.start(), "wrapped", line))
    return cuts
