"""The real console in a real terminal of exactly 80x24 (tmux): no number is cut on the main
screens (issue 14's acceptance: "a tmux check that at 80x24 no number is cut").

``coaxgcs tui`` with the built-in SITL runs in a detached tmux session on a private server;
the test presses keys with ``tmux send-keys``, reads the screen with ``tmux capture-pane -p``
and checks every capture with the rule of tests/coaxgcs/ui/cut_numbers.py (a digit before
"…", a digit in the last column, a number broken by wrapping). It flies the short roll-step
card on board (off board, its loop-timing preflight check fails on a loaded machine) so that
the card screen shows a finished card's Figure 9 and its table, then the parameters, the log
and the flights screens. Every wait is for text on the screen (polled,
with a generous deadline), none is a fixed sleep.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.coaxgcs.ui.cut_numbers import cut_numbers
from tests.coaxgcs.ui.fixtures import onboard_card
from tests.coaxgcs.ui.tmux_terminal import Terminal, console_command, private_server

WIDTH, HEIGHT = 80, 24

pytestmark = [
    pytest.mark.e2e,
    pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux is not installed"),
]


@pytest.fixture
def terminal(tmp_path: Path) -> Iterator[Terminal]:
    command = console_command(
        tmp_path, "tui", "--log-dir", str(tmp_path / "logs"), "--card", str(onboard_card(tmp_path))
    )
    term = Terminal(private_server("test"), command, (WIDTH, HEIGHT))
    try:
        yield term
    finally:
        term.close()


def _status(text: str) -> str:
    return text.split("\n", 1)[0]


def _flight_listed(text: str) -> bool:
    """The flights screen lists the card's log, read (its outcome in its row)."""
    rows = text.split("\n")
    return "1 flight in" in text and any(
        "tmux-ro" in row and "completed" in row and "reading" not in row for row in rows[3:8]
    )


def test_no_number_is_cut_at_80x24_on_the_main_screens(terminal: Terminal) -> None:
    assert terminal.size() == (WIDTH, HEIGHT)
    captures: dict[str, list[str]] = {}

    def capture(name: str) -> None:
        captures[name] = terminal.lines()

    # The flight screen, once the table has downloaded (the status bar says params n/N).
    terminal.wait_for(
        "the flight screen with the link up",
        lambda t: " flight " in _status(t) and "link UP" in _status(t)
        and "params" not in _status(t),
    )  # fmt: skip
    terminal.wait_for("the vehicle's PWM", lambda t: "PWM 1" in t)
    capture("flight")

    # Fly the card: S asks, y starts it; the card screen shows its result when it ends.
    terminal.keys("2")
    terminal.wait_for("the card screen", lambda t: " card " in _status(t))
    terminal.keys("S")
    terminal.wait_for("the start question", lambda t: "Start card" in t)
    terminal.keys("y")
    ends = ("COMPLETED", "ABORTED", "FAILED", "preflight failed")
    done = terminal.wait_for("the card's end", lambda t: any(w in t for w in ends))
    assert "COMPLETED" in done, done
    # The status bar says so in full (it read "complet…" at 80 columns).
    assert "completed" in _status(done), _status(done)
    terminal.wait_for("Figure 9's panels", lambda t: "(a) roll" in t and "(c) PWM" in t)
    capture("card: Figure 9")
    terminal.keys("f")
    terminal.wait_for("the card's step table", lambda t: "rise s" in t)
    capture("card: table")

    terminal.keys("3")
    terminal.wait_for("the parameter table", lambda t: "unit" in t and "meaning" in t)
    capture("parameters")
    terminal.keys("4")
    terminal.wait_for("the log", lambda t: "kind all" in t)
    capture("log")
    terminal.keys("5")
    terminal.wait_for("the flights, read", _flight_listed)
    capture("flights")

    problems = [
        f"{name}: {cut}" for name, lines in captures.items() for cut in cut_numbers(lines, WIDTH)
    ]
    assert not problems, (
        "\n".join(problems)
        + "\n\n"
        + "\n\n".join(f"--- {name}\n" + "\n".join(lines) for name, lines in captures.items())
    )

    # Quit (the card disarmed the vehicle at its end: no question) and the console ends.
    terminal.keys("q")
    terminal.wait_for("the console's exit", lambda t: "console-exited-" in t, 30.0)
    assert "console-exited-0" in "\n".join(terminal.lines())
