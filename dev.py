#!/usr/bin/env python3
"""Set-up and entry point for a fresh clone: needs only Python 3.11+.

    python3 dev.py demo    # the Figure 9 flight test against the built-in SITL
    python3 dev.py test    # ruff, mypy, the import contracts and the whole test suite (CI)
                           # (-m "not serial" on every core, then the `serial` tests alone)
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
    # Bytecode caches in the checkout's (ignored) __pycache__: with PYTHONDONTWRITEBYTECODE set,
    # as on this project's machines, every pytest worker re-did pytest's assertion rewriting of
    # every test module (9 s of a fast lane's collection) and every SITL and `coaxgcs fly`
    # process compiled the project again.
    env.pop("PYTHONDONTWRITEBYTECODE", None)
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


def _chose_workers(pytest_args: list[str]) -> bool:
    return any(a in {"-n", "--numprocesses", "no:xdist"} or a.startswith("-n") for a in pytest_args)


def _workers(pytest_args: list[str]) -> list[str]:
    """pytest-xdist options for the fast lane: one worker per core, unless the caller chose."""
    return [] if _chose_workers(pytest_args) else ["-n", "auto"]


def pytest_passes(pytest_args: list[str]) -> list[list[str]]:
    """The pytest runs of ``dev.py test ARGS``, in order.

    ``--fast``: ``-m "not e2e"`` on every core (pure computation on files and memory).
    The full lane (CI) is two passes: everything but the ``serial`` tests on every core, the
    work stolen by idle workers (the end-to-end tests differ 100-fold in length), then the
    ``serial`` tests one at a time. The end-to-end tests judge time on the vehicle's clock or
    by events, so two of them sharing the cores is load they must bear; ``serial`` marks the few
    whose result is the machine's own timing (a stopped process's stale commands, the link-loss
    abort's lateness, a real-time identification flight), which a neighbouring test would
    change.
    A caller who picks ``-m`` or the workers gets one run with exactly those options.
    """
    args = list(pytest_args)
    if "--fast" in args:
        args.remove("--fast")
        return [["-m", "not e2e", *_workers(args), *args]]
    if _chose_workers(args) or "-m" in args:
        return [args]
    return [
        ["-m", "not serial", "-n", "auto", "--dist", "worksteal", *args],
        ["-m", "serial", *args],
    ]


#: pytest's exit code when a pass selected no test (a path given holds no ``serial`` test).
NO_TESTS_COLLECTED = 5


def main(argv: list[str]) -> int:
    if not argv or argv[0] in {"-h", "--help"}:
        print(__doc__)
        return 0
    what, rest = argv[0], argv[1:]
    if what == "test":
        ensure_env("test")
        for step in (
            [str(BIN / "ruff"), "check", "."],
            [str(BIN / "ruff"), "format", "--check", "."],
            [str(BIN / "mypy")],
            [str(BIN / "lint-imports"), "--no-cache"],
        ):
            code = _run(step)
            if code != 0:
                return code
        passes = pytest_passes(rest)
        codes = [_run([str(PY), "-m", "pytest", *args]) for args in passes]
        if len(passes) > 1 and codes.count(NO_TESTS_COLLECTED) < len(codes):
            codes = [0 if c == NO_TESTS_COLLECTED else c for c in codes]
        return next((c for c in codes if c != 0), 0)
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
