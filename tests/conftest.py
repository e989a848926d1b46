"""Test-suite wide settings: no state leaks into the home directory, one BLAS thread; the two lanes.

Lanes: ``dev.py test`` runs everything (``-m "not serial"`` on every core, then the ``serial``
tests alone); ``dev.py test --fast`` runs ``-m "not e2e"``. A test is
end-to-end (``e2e``) when it opens a real network socket or starts a process. It gets the marker

- explicitly (``@pytest.mark.e2e``), or
- from ``slow`` (the long end-to-end tests; every ``slow`` test is an ``e2e`` test), or
- from using a fixture that starts the SITL (:data:`E2E_FIXTURES`).

In the fast lane an unmarked test that binds or connects an internet socket or starts a Python
or ``coaxgcs`` process fails with a message naming the marker it lacks, so the lane stays what
it says.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from typing import Any

import pytest

_tmp = tempfile.mkdtemp(prefix="coaxgcs-tests-")
for var in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME", "MPLCONFIGDIR"):
    os.environ.setdefault(var, os.path.join(_tmp, var.lower()))
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("RERUN", "off")

pytest_plugins = ["pytester"]  # tests/test_lanes.py runs small suites under this conftest

#: Fixtures that start the SITL (a process on a loopback socket): their users are e2e tests.
E2E_FIXTURES = frozenset({"sitl", "start_sitl"})


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark as ``e2e`` every ``slow`` test and every test using a SITL fixture."""
    for item in items:
        if item.get_closest_marker("e2e") is not None:
            continue
        fixtures = set(getattr(item, "fixturenames", ()))
        if item.get_closest_marker("slow") is not None or fixtures & E2E_FIXTURES:
            item.add_marker(pytest.mark.e2e)


def _fast_lane(config: pytest.Config) -> bool:
    return "not e2e" in (config.getoption("markexpr", "") or "")


_INET = (socket.AF_INET, socket.AF_INET6)


def _ours(argv: Any) -> bool:
    """A Python interpreter or the coaxgcs script (a library's helper such as fc-list is not)."""
    first = argv if isinstance(argv, str | os.PathLike) else (next(iter(argv), "") if argv else "")
    name = os.path.basename(os.fspath(first)).split()[0] if first else ""
    return name.startswith(("python", "coaxgcs")) or os.fspath(first) == sys.executable


@pytest.fixture(autouse=True)
def _no_unmarked_e2e(request: pytest.FixtureRequest) -> Iterator[None]:
    """In the fast lane, refuse sockets and processes in a test not marked ``e2e``."""
    if not _fast_lane(request.config) or request.node.get_closest_marker("e2e") is not None:
        yield
        return
    name = request.node.nodeid

    def refuse(what: str) -> None:
        raise RuntimeError(
            f"{name} {what} but is not marked e2e: add @pytest.mark.e2e "
            "(dev.py test --fast leaves e2e tests out)"
        )

    real_bind, real_connect = socket.socket.bind, socket.socket.connect
    real_popen_init = subprocess.Popen.__init__

    def bind(self: socket.socket, address: Any) -> None:
        if self.family in _INET:
            refuse(f"binds a socket to {address!r}")
        real_bind(self, address)

    def connect(self: socket.socket, address: Any) -> None:
        if self.family in _INET:
            refuse(f"connects a socket to {address!r}")
        real_connect(self, address)

    def popen_init(self: subprocess.Popen[Any], *args: Any, **kwargs: Any) -> None:
        argv = args[0] if args else kwargs.get("args")
        if _ours(argv):
            refuse(f"starts a process ({argv!r})")
        real_popen_init(self, *args, **kwargs)

    mp = pytest.MonkeyPatch()
    mp.setattr(socket.socket, "bind", bind)
    mp.setattr(socket.socket, "connect", connect)
    mp.setattr(subprocess.Popen, "__init__", popen_init)
    try:
        yield
    finally:
        mp.undo()
