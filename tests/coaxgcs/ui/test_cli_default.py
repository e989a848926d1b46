"""``coaxgcs [OPTIONS]`` is ``coaxgcs tui [OPTIONS]`` (issue 14 item 2)."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from coaxgcs.cli import build_parser, default_command_argv, main


def _parse(argv: list[str]) -> argparse.Namespace:
    parser, mods = build_parser()
    return parser.parse_args(default_command_argv(argv, mods))


def test_bare_options_parse_as_the_tui_command(tmp_path: Path) -> None:
    opts = ["--log-dir", str(tmp_path), "--rate", "50", "--connect", "udpin:127.0.0.1:14550"]
    bare, tui = _parse(opts), _parse(["tui", *opts])
    assert bare.command == "tui"
    assert vars(bare) == vars(tui)
    assert bare.log_dir == tmp_path and bare.rate == 50.0
    assert vars(_parse([f"--log-dir={tmp_path}"])) == vars(_parse(["tui", f"--log-dir={tmp_path}"]))
    assert _parse([]).command == "tui"


def test_bare_and_tui_end_the_same_on_a_bad_connection(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Both refuse the bad string before anything starts, with the same line and code."""
    args = ["--log-dir", str(tmp_path), "--connect", "carrier-pigeon:1"]
    code_bare = main(args)
    err_bare = capsys.readouterr().err
    code_tui = main(["tui", *args])
    err_tui = capsys.readouterr().err
    assert code_bare == code_tui == 1
    assert err_bare == err_tui and err_bare.startswith("coaxgcs tui: error:")


def test_top_level_options_stay_top_level(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as ex:
        main(["--version"])
    assert ex.value.code == 0 and capsys.readouterr().out.startswith("coaxgcs ")
    with pytest.raises(SystemExit) as ex:
        main(["--help"])
    assert ex.value.code == 0 and "COMMAND" in capsys.readouterr().out
    # An option neither coaxgcs nor tui knows is a usage error (exit 2) that names it.
    with pytest.raises(SystemExit) as ex:
        main(["--no-such-option"])
    assert (
        ex.value.code == 2 and "unrecognized arguments: --no-such-option" in capsys.readouterr().err
    )
