"""``coaxgcs sitl`` refuses bad numeric options and unreadable key files before it starts
(issue 10 item 10): one line naming the option or file and the rule; usage errors exit 2."""

from __future__ import annotations

from pathlib import Path

import pytest

from coaxgcs.cli import main


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (["--duration", "-1"], "--duration"),
        (["--duration", "nan"], "--duration"),
        (["--duration", "0"], "--duration"),
        (["--duration", "inf"], "--duration"),
        (["--speedup", "nan"], "--speedup"),
        (["--speedup", "-2"], "--speedup"),
        (["--speedup", "inf"], "--speedup"),
        (["--sysid", "0"], "--sysid"),
        (["--compid", "256"], "--compid"),
    ],
)
def test_bad_numeric_options_are_usage_errors(
    args: list[str], option: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["sitl", "--link", "udpin:127.0.0.1:0", *args])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith(f"coaxgcs sitl: error: {option}: expected")
    assert "SITL READY" not in capsys.readouterr().out


@pytest.mark.parametrize("content", [b"\xff\xfe\x00\x01binary key", b"\x00" * 32])
def test_a_binary_signing_key_file_is_refused_naming_it(
    tmp_path: Path, content: bytes, capsys: pytest.CaptureFixture[str]
) -> None:
    key = tmp_path / "key.bin"
    key.write_bytes(content)
    code = main(["sitl", "--link", "udpin:127.0.0.1:0", "--signing-key", str(key)])
    err = capsys.readouterr().err
    assert code == 1
    assert err.count("\n") == 1 and f"error: {key}: expected 64 hex digits" in err
