"""The layering contracts in pyproject.toml catch what they promise to catch.

Each case copies the three packages and the real pyproject.toml into a temporary folder, adds
one deliberately wrong import, and runs ``lint-imports`` on that copy for the contract the import
breaks: it must fail there and pass on the same copy without the bad file. (``dev.py test`` runs
the contracts on the real tree.)
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.e2e  # lint-imports runs as a process on the copy

REPO = Path(__file__).resolve().parent.parent
LINT_IMPORTS = Path(sys.executable).parent / "lint-imports"

#: contract id -> (new module in the copy, its source): one wrong import per contract.
BAD_IMPORTS: dict[str, tuple[str, str]] = {
    "layers": ("controller/_bad_upward.py", "import replay.schema\n"),
    "textual": ("coaxgcs/link/_bad_textual.py", "import textual.app\n"),
    "pymavlink": ("coaxgcs/session/_bad_pymavlink.py", "from pymavlink import mavutil\n"),
    "mavlink-setup": ("replay/_bad_setup.py", "from replay.mavlink import mavutil\n"),
    "acyclic": ("controller/_bad_cycle.py", "import controller.metrics\n"),
    "console-headless": ("coaxgcs/console/_bad_screen.py", "import coaxgcs.ui.app\n"),
    "link-records-nothing": ("coaxgcs/link/_bad_recorder.py", "import coaxgcs.recorder.writer\n"),
}


@pytest.fixture(scope="module")
def copy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("layering")
    for pkg in ("coaxgcs", "controller", "replay"):
        shutil.copytree(REPO / pkg, root / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy2(REPO / "pyproject.toml", root / "pyproject.toml")
    return root


def _lint(root: Path, contract: str) -> subprocess.CompletedProcess[str]:
    # PYTHONPATH puts the copy ahead of the editable install, so grimp reads the copy.
    env = {**os.environ, "PYTHONPATH": str(root)}
    cmd = [str(LINT_IMPORTS), "--no-cache", "--contract", contract]
    return subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("contract", sorted(BAD_IMPORTS))
def test_a_wrong_import_breaks_its_contract(copy: Path, contract: str) -> None:
    rel, source = BAD_IMPORTS[contract]
    bad = copy / rel
    extra: Path | None = None
    if contract == "acyclic":
        # controller.metrics imports the bad module back: a cycle between two siblings.
        extra = copy / "controller" / "metrics.py"
        original = extra.read_text()
        extra.write_text(original + "\nimport controller._bad_cycle  # noqa\n")
    bad.write_text(source)
    try:
        broken = _lint(copy, contract)
    finally:
        bad.unlink()
        if extra is not None:
            extra.write_text(original)
    assert broken.returncode == 1, broken.stdout + broken.stderr
    assert "BROKEN" in broken.stdout
    assert Path(rel).stem in broken.stdout  # the report names the bad module

    clean = _lint(copy, contract)
    assert clean.returncode == 0, clean.stdout + clean.stderr
    assert "KEPT" in clean.stdout
