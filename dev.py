#!/usr/bin/env python3
"""Set-up and entry point for a fresh clone: needs only Python 3.11+.

    python3 dev.py demo    # the Figure 9 flight test against the built-in SITL
    python3 dev.py test    # ruff, mypy, the import contracts and the whole test suite (CI)
    python3 dev.py test --fast   # the same without the end-to-end tests (-m "not e2e"), -n auto
    python3 dev.py bench   # every benchmark under benchmarks/
    python3 dev.py run ARGS...   # any coaxgcs command inside the project's environment

The first call creates `.venv/` and installs the project with its test extra; later calls
reinstall only when `pyproject.toml` or `setup.py` changed (a hash stamp in `.venv/`).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
BIN = VENV / ("Scripts" if os.name == "nt" else "bin")
PY = BIN / "python"
STAMP = VENV / ".coaxgcs-install-stamp"


def _env() -> dict[str, str]:
    env = dict(os.environ)
    # Small matrices in tight loops: multi-threaded BLAS only adds stalls.
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    env.setdefault("OMP_NUM_THREADS", "1")
    env.setdefault("MKL_NUM_THREADS", "1")
    env.setdefault("MPLBACKEND", "Agg")
    return env


def ensure_env(extras: str = "test") -> None:
    """Create the virtual environment and install the project if anything changed."""
    if sys.version_info < (3, 11):
        sys.exit(f"coaxgcs needs Python 3.11 or newer, this is {sys.version.split()[0]}")
    if not PY.exists():
        print("creating .venv ...", flush=True)
        venv.EnvBuilder(with_pip=True).create(VENV)
    recipe = (ROOT / "pyproject.toml").read_bytes() + (ROOT / "setup.py").read_bytes()
    want = hashlib.sha256(recipe + extras.encode()).hexdigest()
    if STAMP.exists() and STAMP.read_text() == want:
        return
    print(f"installing coaxgcs[{extras}] into .venv ...", flush=True)
    subprocess.run(
        [
            str(PY),
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "-e",
            f"{ROOT}[{extras}]",
        ],
        check=True,
        env=_env(),
    )
    STAMP.write_text(want)


def _run(cmd: list[str]) -> int:
    return subprocess.run(cmd, cwd=ROOT, env=_env()).returncode


def _workers(pytest_args: list[str]) -> list[str]:
    """pytest-xdist options for the fast lane: one worker per core, unless the caller chose.

    Only the fast lane runs in parallel: its tests are pure computation on files and memory
    (no socket, no process), so they cannot disturb each other. The full lane stays serial:
    its end-to-end tests judge the SITL's rates and the link's timing, and two of them sharing
    2 cores would test the machine rather than the code.
    """
    chosen = any(
        a in {"-n", "--numprocesses", "no:xdist"} or a.startswith("-n") for a in pytest_args
    )
    return [] if chosen else ["-n", "auto"]


def main(argv: list[str]) -> int:
    if not argv or argv[0] in {"-h", "--help"}:
        print(__doc__)
        return 0
    what, rest = argv[0], argv[1:]
    if what == "test":
        ensure_env("test")
        pytest_args = list(rest)
        if "--fast" in pytest_args:
            pytest_args.remove("--fast")
            pytest_args = ["-m", "not e2e", *_workers(pytest_args), *pytest_args]
        for step in (
            [str(BIN / "ruff"), "check", "."],
            [str(BIN / "ruff"), "format", "--check", "."],
            [str(BIN / "mypy")],
            [str(BIN / "lint-imports"), "--no-cache"],
            [str(PY), "-m", "pytest", *pytest_args],
        ):
            code = _run(step)
            if code != 0:
                return code
        return 0
    if what == "demo":
        ensure_env("test")
        return _run([str(BIN / "coaxgcs"), "demo", *rest])
    if what == "bench":
        ensure_env("test,bench")
        scripts = sorted((ROOT / "benchmarks").glob("*.py"))
        return max((_run([str(PY), str(s), *rest]) for s in scripts), default=0)
    if what == "run":
        ensure_env("test")
        return _run([str(BIN / "coaxgcs"), *rest])
    print(f"unknown command {what!r}; expected demo, test, bench or run", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
