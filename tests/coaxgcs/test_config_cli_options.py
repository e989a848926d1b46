"""Numeric command-line options are checked before anything connects (issue 10, item 10).

Through the real :func:`coaxgcs.cli.main`: a bad number is a usage error (exit 2, one line
naming the option and the rule), never taken as given. Before, ``record --duration nan``
recorded for ever, ``--duration -5`` wrote a file and exited 0, ``--timeout -1`` was taken.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

import pytest

from coaxgcs.cli import main
from coaxgcs.commands.argtypes import message_rate, number, rate_hz, seconds, whole_number

#: Nothing listens here: an option that got through would end in a link error (exit 1).
NOWHERE = "udpin:127.0.0.1:9"


def _usage_error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err.strip().splitlines()[-1]


@pytest.mark.parametrize(
    ("option", "value", "rule"),
    [
        ("--duration", "nan", "expected a finite number > 0 s, got 'nan'"),
        ("--duration", "-5", "expected a finite number > 0 s, got '-5'"),
        ("--duration", "0", "> 0 s"),
        ("--duration", "inf", "finite"),
        ("--duration", "five", "expected a number (> 0 s), got 'five'"),
        ("--timeout", "-1", "expected a finite number > 0 and <= 86400 s, got '-1'"),
        ("--timeout", "nan", "got 'nan'"),
        ("--timeout", "1e300", "<= 86400 s"),
        ("--link-timeout", "inf", "<= 86400 s, got 'inf'"),
        ("--rate", "ATTITUDE=nan", "ATTITUDE: expected a finite number > 0 and <= 1000 Hz"),
        ("--rate", "ATTITUDE=-10", "ATTITUDE: expected a finite number"),
        ("--rate", "ATTITUDE", "expected MESSAGE=HZ"),
    ],
)
def test_record_refuses_a_bad_number_as_a_usage_error(
    option: str, value: str, rule: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "r.mcap"
    argv = ["record", "--connect", NOWHERE, "--log", str(log), "--timeout", "0.2"]
    line = _usage_error(capsys, [*argv, option, value])
    assert line.startswith(f"coaxgcs record: error: argument {option}: ")
    assert rule in line
    assert not log.exists()  # refused before anything was opened


@pytest.mark.parametrize("value", ["nan", "0", "-100", "1001", "inf"])
def test_tui_refuses_a_bad_rate_as_a_usage_error(
    value: str, capsys: pytest.CaptureFixture[str]
) -> None:
    line = _usage_error(capsys, ["tui", "--rate", value])
    assert line == (
        f"coaxgcs tui: error: argument --rate: expected a finite number > 0 and <= 1000 Hz, "
        f"got {value!r}"
    )


def test_the_shared_types_take_what_is_in_bounds() -> None:
    assert seconds("0.5") == 0.5 and seconds("86400") == 86400.0
    assert rate_hz("1000") == 1000.0
    assert message_rate("ATTITUDE=250") == "ATTITUDE=250"
    at_least_zero = number(0.0, 10.0, low_open=False, unit="deg")
    assert at_least_zero("0") == 0.0
    with pytest.raises(argparse.ArgumentTypeError, match=r">= 0 and <= 10 deg, got '10.5'"):
        at_least_zero("10.5")


@pytest.mark.parametrize(
    "command", [["params", "pull", "--out", "x.parm"], ["params", "diff", "x"]]
)
@pytest.mark.parametrize(("option", "value"), [("--timeout", "nan"), ("--link-timeout", "-1")])
def test_every_command_with_the_link_options_checks_them(
    command: list[str], option: str, value: str, capsys: pytest.CaptureFixture[str]
) -> None:
    # The shared link options are checked where they are defined (commands.link_options), so
    # `params` refuses them too (it used to wait "nan s" for a heartbeat and exit 1).
    line = _usage_error(capsys, [*command, "--connect", NOWHERE, option, value])
    assert f"argument {option}: expected a finite number > 0 and <= 86400 s" in line


@pytest.mark.parametrize(
    ("kind", "good", "bad"),
    [(whole_number(1, "a positive integer"), "3", ["0", "-2", "two", "1.5"])],
)
def test_whole_numbers_below_their_bound_or_not_integers_are_refused(
    kind: Callable[[str], int], good: str, bad: list[str]
) -> None:
    assert kind(good) == int(good)
    for text in bad:
        with pytest.raises(argparse.ArgumentTypeError, match=f"a positive integer, got {text!r}"):
            kind(text)
