"""``coaxgcs init``: copies every shipped config, the copies load, nothing is ever overwritten."""

from __future__ import annotations

from pathlib import Path

import pytest

from coaxgcs.cli import main
from coaxgcs.config import CONFIG_DIR, load_airframe
from coaxgcs.sitl.config import load_sitl


def test_init_copies_every_shipped_config_and_the_copies_load(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dest = tmp_path / "mine"
    assert main(["init", str(dest)]) == 0
    shipped = sorted(p.relative_to(CONFIG_DIR) for p in CONFIG_DIR.rglob("*.toml"))
    assert sorted(p.relative_to(dest) for p in dest.rglob("*.toml")) == shipped
    assert {"airframe.toml", "controller.toml", "sitl.toml"} <= {p.name for p in shipped}
    for rel in shipped:
        assert (dest / rel).read_bytes() == (CONFIG_DIR / rel).read_bytes()
    # sitl.toml finds its airframe beside itself: an edit in the copy is what loads.
    text = (dest / "airframe.toml").read_text()
    (dest / "airframe.toml").write_text(text.replace("mass_kg = 2.84", "mass_kg = 3.5"))
    assert load_sitl(dest / "sitl.toml").airframe.rigid_body.mass_kg == 3.5
    assert load_airframe().rigid_body.mass_kg == 2.84  # the shipped default is untouched
    assert f"{len(shipped)} files written" in capsys.readouterr().out


def test_init_refuses_to_overwrite_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "cards").mkdir()
    mine = tmp_path / "cards" / "figure9.toml"
    mine.write_text("# my edits\n")
    assert main(["init", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "figure9.toml: already exists; nothing written" in err and err.count("\n") == 1
    assert mine.read_text() == "# my edits\n"
    assert sorted(p.name for p in tmp_path.rglob("*") if p.is_file()) == ["figure9.toml"]
