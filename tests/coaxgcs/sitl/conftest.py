"""Fixtures: a SITL subprocess per test, on a port it picks itself."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest

from coaxgcs.sitl.launcher import SitlProcess


@pytest.fixture
def start_sitl() -> Iterator[Callable[..., SitlProcess]]:
    """``start_sitl(link="udpin:127.0.0.1:0", speedup=..., ...)`` -> a running SitlProcess."""
    started: list[SitlProcess] = []

    def _start(link: str = "udpin:127.0.0.1:0", **kw: Any) -> SitlProcess:
        sitl = SitlProcess(link, **kw).start()
        started.append(sitl)
        return sitl

    yield _start
    for sitl in started:
        sitl.__exit__(None, None, None)
