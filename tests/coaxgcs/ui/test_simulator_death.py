"""The built-in SITL's death (issue 14 item 7), against the real one: kill -9 (and a SIGINT,
which leaves lines on its stderr) are reported in the banner with the exit status and the last
stderr lines, the process is reaped (no zombie), the vehicle values are marked stale, and R
restarts it; the link, fresh values and the parameter table come back."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest
from textual.widgets._footer import FooterKey

from coaxgcs.console.engine import Engine, EngineOptions
from coaxgcs.ui.app import ConsoleApp
from tests.coaxgcs.ui.test_pilot import (
    SIZE,
    UI_WAIT_S,
    connected,
    quick_keys,  # noqa: F401 - the autouse fixture, for this module too
    sync,
    text_of,
    wait_for,
)

pytestmark = pytest.mark.e2e


def _zombie(pid: int) -> bool:
    """The process exists as a zombie (ended, not reaped)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return False


def _footer_keys(app: ConsoleApp) -> set[str]:
    return {k.key for k in app.screen.query(FooterKey)}


async def _dies_and_comes_back(pilot: object, app: ConsoleApp, engine: Engine, sig: int) -> str:
    """Send ``sig`` to the SITL; check the banner, the reaping and the stale marks; press R and
    check everything is back. Returns the banner's text."""
    assert engine.sitl is not None
    pid = engine.sitl.pid
    assert pid is not None
    restarts = app.snapshot.simulator.restarts
    os.kill(pid, sig)
    await wait_for(pilot, lambda: app.snapshot.simulator.exited, 10.0, "the exit noticed")
    banner = app.screen.query_one("#link-banner")
    await wait_for(pilot, lambda: "SIMULATOR EXITED" in str(banner.render()), UI_WAIT_S, "banner")
    assert banner.has_class("lost")
    text = str(banner.render())
    assert f"(pid {pid})" in text and "R restarts it" in text
    assert not _zombie(pid) and not os.path.exists(f"/proc/{pid}")  # reaped
    await wait_for(pilot, lambda: "STALE" in text_of(app, "#vehicle-panel"), UI_WAIT_S, "stale")
    assert "STALE" in text_of(app, "#status-text")
    assert "R restarts it" in text_of(app, "#hint")
    await wait_for(pilot, lambda: "R" in _footer_keys(app), UI_WAIT_S, "R in the footer")
    sitl_lines = [e.text for e in app.snapshot.events if e.kind == "sitl"]
    assert any(f"(pid {pid}) exited" in t for t in sitl_lines), sitl_lines

    def downloads() -> int:
        return sum(e.text.endswith("parameters downloaded") for e in app.snapshot.events)

    before = downloads()
    await pilot.press("r")  # type: ignore[attr-defined]
    await wait_for(
        pilot, lambda: app.snapshot.simulator.restarts == restarts + 1, 30.0, "the restart"
    )
    assert engine.sitl.pid != pid
    await wait_for(pilot, lambda: app.snapshot.link.state == "up", 20.0, "the link back")
    await wait_for(pilot, lambda: not banner.has_class("lost"), UI_WAIT_S, "the banner gone")
    await wait_for(pilot, lambda: "STALE" not in text_of(app, "#vehicle-panel"), 5.0, "fresh")
    assert "R" not in _footer_keys(app)  # only while there is something to restart
    # The new vehicle's table, downloaded again without a key.
    await wait_for(pilot, lambda: downloads() > before, 20.0, "the table again")
    return text


@sync
async def test_the_simulator_s_death_is_reported_reaped_and_r_restarts_it(
    tmp_path: Path,
) -> None:
    engine = Engine(EngineOptions(log_dir=tmp_path, figures=False, link_timeout_s=2.0)).start()
    try:
        app = ConsoleApp(engine)
        async with app.run_test(size=SIZE) as pilot:
            await connected(pilot, app)
            await wait_for(pilot, lambda: len(app.snapshot.params.rows) > 100, 20.0, "params")
            killed = await _dies_and_comes_back(pilot, app, engine, signal.SIGKILL)
            assert "killed by signal 9 (SIGKILL)" in killed
            # SIGINT: the SITL stops with its counters and "interrupted" on stderr, exit 130.
            interrupted = await _dies_and_comes_back(pilot, app, engine, signal.SIGINT)
            assert "exit status 130" in interrupted
            assert "SITL STOPPED" in interrupted and "coaxgcs sitl: interrupted" in interrupted
            tail = [e.text for e in app.snapshot.events if e.text.startswith("SITL stderr: ")]
            assert "SITL stderr: coaxgcs sitl: interrupted" in tail
    finally:
        engine.close()
    assert engine.sitl is not None and not engine.sitl.alive
