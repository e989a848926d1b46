"""The wheel installs anywhere: built from the sources, installed into a fresh virtual
environment, it runs ``coaxgcs init``, ``coaxgcs sim`` and ``coaxgcs demo`` from an empty folder.

The fresh environment reuses the project's installed dependencies (a ``.pth`` line pointing at
this interpreter's site-packages; a plain path line adds the folder, it does not run the editable
install's finder there), and the wheel is installed with ``--no-deps --no-index``: no network.
Every command runs from an empty temporary folder with no ``PYTHONPATH``, and the test checks that
``coaxgcs`` is imported from the fresh environment, so what runs is the wheel, not the checkout.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from collections.abc import Iterator
from pathlib import Path

import pytest

pytestmark = pytest.mark.e2e

REPO = Path(__file__).resolve().parent.parent
#: What the wheel is built from (a copy, so the build writes nothing into the checkout).
SOURCES = ("pyproject.toml", "setup.py", "README.md", "coaxgcs", "controller", "replay", "configs")


def _run(cmd: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"{cmd}: exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    return proc


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, dict[str, str]]]:
    """``(bin folder of a fresh venv with the wheel installed, environment to run it in)``."""
    root = tmp_path_factory.mktemp("wheel")
    src = root / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "*.pyc")
    for name in SOURCES:
        if (REPO / name).is_dir():
            shutil.copytree(REPO / name, src / name, ignore=ignore)
        else:
            shutil.copy2(REPO / name, src / name)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    dist = root / "dist"
    # The build backend (setuptools, wheel) comes the way dev.py's install gets it: pip's
    # isolated build environment, from its cache or configured index.
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check"]
    _run([*pip, "wheel", "--no-deps", "-q", "-w", str(dist), str(src)], root, env)
    (wheel,) = dist.glob("coaxgcs-*.whl")

    env_dir = root / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    bin_dir = env_dir / ("Scripts" if os.name == "nt" else "bin")
    py = bin_dir / "python"
    purelib = _run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], root, env
    ).stdout.strip()
    Path(purelib, "project-deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    offline = ["--no-deps", "--no-index", "--ignore-installed"]
    _run([*pip, "--python", str(py), "install", "-q", *offline, str(wheel)], root, env)
    yield bin_dir, env


def test_the_wheel_not_the_checkout_is_what_runs(
    installed: tuple[Path, dict[str, str]], tmp_path: Path
) -> None:
    bin_dir, env = installed
    code = "import coaxgcs, coaxgcs.config as c; print(coaxgcs.__file__); print(c.CONFIG_DIR)"
    out = _run([str(bin_dir / "python"), "-c", code], tmp_path, env).stdout.split()
    env_root = bin_dir.parent.resolve()
    assert all(Path(p).resolve().is_relative_to(env_root) for p in out), out
    assert Path(out[1], "cards", "figure9.toml").is_file()


def test_init_then_sim_from_an_empty_folder(
    installed: tuple[Path, dict[str, str]], tmp_path: Path
) -> None:
    bin_dir, env = installed
    coaxgcs = str(bin_dir / "coaxgcs")
    _run([coaxgcs, "init", "cfg"], tmp_path, env)
    shipped = sorted(p.relative_to(REPO / "configs") for p in (REPO / "configs").rglob("*.toml"))
    assert sorted(p.relative_to(tmp_path / "cfg") for p in (tmp_path / "cfg").rglob("*.toml")) == (
        shipped
    )
    scenario = "cfg/scenarios/paper-initial-state-no-terminal.toml"
    out = _run([coaxgcs, "sim", scenario, "--json"], tmp_path, env).stdout
    controllers = json.loads(out)["controllers"]
    assert controllers and all(c["axes"]["roll"]["settling_2pct_s"] for c in controllers.values())


def test_demo_from_an_empty_folder(installed: tuple[Path, dict[str, str]], tmp_path: Path) -> None:
    bin_dir, env = installed
    cmd = [str(bin_dir / "coaxgcs"), "demo", "--out", "out"]
    for _ in range(3):
        proc = subprocess.run(
            cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600
        )
        # The demo flies off board: its loop_timing preflight refuses a machine too loaded to
        # close the loop in time (nothing armed), which is right and not this test's subject.
        if "preflight loop_timing: FAILED" not in proc.stdout:
            break
    assert proc.returncode == 0, f"{cmd}: exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    assert (tmp_path / "out" / "figure9.mcap").stat().st_size > 0
    assert list((tmp_path / "out").glob("demo*.png")), proc.stdout
