"""The two test lanes (tests/conftest.py): what ``dev.py test --fast`` leaves out, and that an
unmarked test opening a socket or starting a Python process fails there instead of slipping in.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

CONFTEST = Path(__file__).with_name("conftest.py")
ROOT = CONFTEST.parent.parent
#: In-process runs: no cache, and no snapshot plugin (its session hooks share one temp folder).
ISOLATED = ("-p", "no:cacheprovider", "-p", "no:textual-snapshot")

SAMPLE = """
import socket
import subprocess
import sys

import pytest


def test_pure():
    assert 1 + 1 == 2


@pytest.mark.slow
def test_long():
    assert True


def test_uses_the_sitl(sitl):
    assert sitl == "sitl"


def test_unmarked_socket():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))


def test_unmarked_process():
    subprocess.run([sys.executable, "-c", "pass"], check=True)


@pytest.mark.e2e
def test_marked_socket():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
"""


@pytest.fixture
def suite(pytester: pytest.Pytester) -> pytest.Pytester:
    pytester.makeconftest(
        CONFTEST.read_text() + '\n\n@pytest.fixture\ndef sitl():\n    return "sitl"\n'
    )
    pytester.makeini(
        "[pytest]\nmarkers =\n    slow: long\n    e2e: sockets\naddopts = --strict-markers\n"
    )
    pytester.makepyfile(test_sample=SAMPLE)
    return pytester


def test_fast_lane_leaves_out_e2e_and_refuses_unmarked_sockets_and_processes(
    suite: pytest.Pytester,
) -> None:
    result = suite.runpytest("-m", "not e2e", *ISOLATED)
    # slow, the SITL-fixture user and the marked socket test are deselected
    result.assert_outcomes(passed=1, failed=2, deselected=3)
    result.stdout.fnmatch_lines(
        [
            "*test_unmarked_socket binds a socket to *but is not marked e2e*",
            "*test_unmarked_process starts a process *but is not marked e2e*",
        ]
    )


@pytest.mark.e2e  # its sample suite binds a real UDP socket
def test_full_lane_runs_everything(suite: pytest.Pytester) -> None:
    suite.runpytest(*ISOLATED).assert_outcomes(passed=6)
    only_e2e = suite.runpytest("-m", "e2e", *ISOLATED)
    only_e2e.assert_outcomes(passed=3, deselected=3)


def _dev() -> ModuleType:
    spec = importlib.util.spec_from_file_location("dev", ROOT / "dev.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _pytest_command(monkeypatch: pytest.MonkeyPatch, argv: list[str]) -> list[list[str]]:
    """The pytest command lines ``dev.py ARGV`` would run (nothing is installed or run)."""
    dev = _dev()
    commands: list[list[str]] = []
    monkeypatch.setattr(dev, "ensure_env", lambda extras="test": None)

    def run(cmd: list[str]) -> int:
        commands.append(cmd)
        return 0

    monkeypatch.setattr(dev, "_run", run)
    assert dev.main(argv) == 0
    return [c[3:] for c in commands if c[1:3] == ["-m", "pytest"]]


def test_fast_lane_runs_on_every_core_and_the_full_lane_runs_serial_tests_alone(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    assert _pytest_command(monkeypatch, ["test", "--fast"]) == [
        ["-m", "not e2e", "-n", "auto"],
    ]  # fmt: skip
    # CI's lane: everything but the serial tests on every core, then the serial tests alone,
    # so a test judging the machine's own lateness never shares the cores with another test
    assert _pytest_command(monkeypatch, ["test", "-ra"]) == [
        ["-m", "not serial", "-n", "auto", "--dist", "worksteal", "-ra"],
        ["-m", "serial", "-ra"],
    ]  # fmt: skip
    # the caller's own choice of workers or markers wins
    assert _pytest_command(monkeypatch, ["test", "--fast", "-n", "1"]) == [
        ["-m", "not e2e", "-n", "1"],
    ]  # fmt: skip
    assert _pytest_command(monkeypatch, ["test", "--fast", "-p", "no:xdist"]) == [
        ["-m", "not e2e", "-p", "no:xdist"],
    ]  # fmt: skip
    assert _pytest_command(monkeypatch, ["test", "-m", "e2e"]) == [["-m", "e2e"]]


def test_a_full_lane_pass_that_selects_nothing_is_not_a_failure(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``dev.py test tests/x.py`` with no serial test in x.py: the serial pass collects nothing
    (pytest exit 5), which is not a failure while the other pass ran; both empty is."""
    dev = _dev()
    monkeypatch.setattr(dev, "ensure_env", lambda extras="test": None)
    for codes, want in (((0, 5), 0), ((5, 0), 0), ((1, 5), 1), ((5, 5), 5), ((0, 1), 1)):
        pytest_codes = iter(codes)

        def run(cmd: list[str], it: Any = pytest_codes) -> int:
            return next(it) if cmd[1:3] == ["-m", "pytest"] else 0

        monkeypatch.setattr(dev, "_run", run)
        assert dev.main(["test"]) == want, codes
