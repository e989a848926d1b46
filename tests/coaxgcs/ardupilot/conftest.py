"""The ``ardupilot`` tests' fixture: ArduPilot's SITL, when ``COAXGCS_ARDUPILOT_SITL`` names it."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.coaxgcs.ardupilot.sitl import ArduPilotSitl, binary, skip_reason


@pytest.fixture(scope="module")
def ardupilot() -> Iterator[ArduPilotSitl]:
    """One ArduPilot SITL (coax frame) for a test module; skipped, saying why, without one."""
    exe = binary()
    if exe is None:
        pytest.skip(skip_reason())
    with ArduPilotSitl(exe) as sitl:
        yield sitl
