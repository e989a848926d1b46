"""The real console stopped by a signal mid-card leaves the vehicle safe, its log valid and the
terminal restored (issue 10's "the same in the console", for ``kill`` and a hung-up terminal).

``coaxgcs tui --connect`` runs in a real terminal (tmux) against a SITL this test started, so
that the vehicle can be asked afterwards what state the console left it in. Two signals:
- SIGTERM to the console alone (``kill PID``): the console aborts the card with the signal's
  name, shows the safing until the vehicle confirms it, ends with status 0 and leaves the
  terminal's alternate screen;
- SIGHUP to the whole process group, console and engine process, as a terminal that closes
  sends it: the engine process must not die of it with the card flying (it did: it had
  Python's default SIGHUP action), and the console safes the vehicle as for SIGTERM;
- SIGKILL to the console alone: the engine process sees its pipe end, aborts the card and
  safes the vehicle before it ends.
"""

from __future__ import annotations

import os
import shutil
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from coaxgcs.console.options import EngineOptions
from coaxgcs.console.remote import RemoteEngine
from coaxgcs.recorder.repair import read_messages, summarize
from coaxgcs.sitl.launcher import SitlProcess
from coaxgcs.sitl.modes import MODE_HOLD
from coaxgcs.wire.codec import mavlink
from tests.coaxgcs.sitl.helpers import connect
from tests.coaxgcs.ui.fixtures import REPO
from tests.coaxgcs.ui.tmux_terminal import Terminal, console_command, private_server

pytestmark = [
    pytest.mark.e2e,
    # a console, its engine process and a SITL at once: run alone, so that the tests beside
    # it that time an off-board loop are not measuring this one's load
    pytest.mark.serial,
    pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux is not installed"),
]

FIGURE9 = REPO / "configs" / "cards" / "figure9.toml"


def _onboard_figure9(folder: Path) -> Path:
    """Figure 9's card (14 s of steps: long enough to be mid-card when the signal comes), on
    board (an off-board card's loop-timing check rightly refuses a loaded machine)."""
    text = FIGURE9.read_text().replace('mode = "offboard"', 'mode = "onboard"')
    assert 'mode = "onboard"' in text
    card = folder / "stop-signal.toml"
    card.write_text(text.replace('name = "figure9"', 'name = "stop-signal"'))
    return card


@pytest.fixture
def sitl() -> Iterator[SitlProcess]:
    with SitlProcess("udpin:127.0.0.1:0", speedup=1.0) as s:
        yield s


def status(screen: str) -> str:
    """The status bar's line of a screen."""
    return screen.split("\n", 1)[0]


def _children(pid: int) -> list[int]:
    with open(f"/proc/{pid}/task/{pid}/children") as f:
        return [int(p) for p in f.read().split()]


def _vehicle_state(sitl: SitlProcess) -> tuple[bool, int]:
    """(armed, custom mode) from a heartbeat the SITL sends a fresh ground station."""
    conn: Any = connect(sitl)
    try:
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
        assert hb is not None, "no heartbeat from the SITL"
        return bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED), int(hb.custom_mode)
    finally:
        conn.close()


@pytest.mark.parametrize(
    "how", ["SIGTERM to the console", "SIGHUP to the process group", "SIGKILL to the console"]
)
def test_a_console_stopped_by_a_signal_mid_card_leaves_the_vehicle_safe(
    sitl: SitlProcess, tmp_path: Path, how: str
) -> None:
    logs = tmp_path / "logs"
    card = _onboard_figure9(tmp_path)
    command = console_command(
        tmp_path, "tui", "--connect", sitl.gcs_link, "--card", str(card), "--log-dir", str(logs)
    )
    term = Terminal(private_server("stop"), command, (120, 40))
    try:
        term.wait_for(
            "the flight screen, table downloaded",
            lambda t: "link UP" in status(t) and "params" not in status(t) and "PWM 1" in t,
        )
        term.keys("2")
        term.wait_for("the card screen", lambda t: " card " in status(t))
        term.keys("S")
        term.wait_for("the start question", lambda t: "Start card" in t)
        term.keys("y")
        term.wait_for("the card flying", lambda t: "ARMED" in status(t) and "running" in status(t))
        shell = int(term.value("#{pane_pid}"))
        (console,) = _children(shell)
        engines = _children(console)
        assert engines, "the console has no engine process"
        if how.startswith("SIGTERM"):
            os.kill(console, signal.SIGTERM)
            reason = "operator abort (SIGTERM)"
        elif how.startswith("SIGHUP"):
            os.killpg(os.getpgid(console), signal.SIGHUP)
            reason = "operator abort (SIGHUP)"
        else:  # nothing of the console runs any more: the engine sees its pipe end
            os.kill(console, signal.SIGKILL)
            reason = "console closed"
        if how.startswith("SIGTERM"):
            end = term.wait_for("the console's exit", lambda t: "console-exited-" in t)
            assert "console-exited-0" in end, end
            assert term.value("#{alternate_on}") == "0"  # the terminal was given back
        # The engine process ends once the vehicle is safe (or its safing gave up).
        _wait_gone(engines[0])
    finally:
        term.close()
    armed, mode = _vehicle_state(sitl)
    assert not armed and mode == MODE_HOLD, (armed, mode)
    (flown,) = [p for p in logs.glob("stop-signal-*.mcap")]
    events = [rec for _, _, rec in read_messages(flown, "/events")]
    kinds = [e["kind"] for e in events]
    aborts = [e for e in events if e["kind"] == "abort"]
    assert aborts and aborts[0]["text"].endswith(reason), aborts
    assert kinds.index("abort") < kinds.index("disarmed")
    assert summarize(flown).complete


def _wait_gone(pid: int, timeout_s: float = 60.0) -> None:
    """Until ``pid`` has exited (an event, polled; the bound is for a test gone wrong)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        with open(f"/proc/{pid}/stat") as f:
            if f.read().split()[2] == "Z":  # exited, not yet reaped
                return
        time.sleep(0.1)
    raise AssertionError(f"process {pid} still running after {timeout_s:g} s")


def test_a_console_that_dies_in_the_middle_of_an_answer_still_has_the_vehicle_safed(
    sitl: SitlProcess, tmp_path: Path
) -> None:
    """The engine process answers the console's snapshots 20 times a second, so a console
    killed mid-card most often dies while an answer is on its way. The answer's send then
    fails; that ended the engine process at once, with the card flying and the vehicle armed
    (the CI run of 03:54 caught it: armed, ONBOARD_ATTITUDE). Here the death is exact: the
    request is written, then the console's end of the pipe closed, before the engine answers.
    """
    logs = tmp_path / "logs"
    options = EngineOptions(
        connect=sitl.gcs_link, card_path=_onboard_figure9(tmp_path), log_dir=logs, figures=False
    )
    engine = RemoteEngine(options).start(wait=True)
    try:
        deadline = time.monotonic() + 60.0  # a bound on a test gone wrong
        while not (engine.snapshot().link.state == "up" and engine.snapshot().params.rows):
            assert time.monotonic() < deadline, "no link and table"
            time.sleep(0.1)
        engine.start_card()
        while engine.snapshot().card.phase != "running":
            assert time.monotonic() < deadline, f"not flying: {engine.snapshot().card}"
            time.sleep(0.1)
        engine._conn.send(("snapshot", ()))  # asked, and gone before the answer
        engine._conn.close()
        engine._proc.join(60.0)
        assert engine._proc.exitcode is not None, "the engine process did not end"
    finally:
        engine._closed = True  # its pipe is gone; only the process is left to end
        if engine._proc.is_alive():
            engine._proc.kill()
    armed, mode = _vehicle_state(sitl)
    assert not armed and mode == MODE_HOLD, (armed, mode)
    (flown,) = list(logs.glob("stop-signal-*.mcap"))
    aborts = [rec for _, _, rec in read_messages(flown, "/events") if rec["kind"] == "abort"]
    assert aborts and aborts[0]["text"].endswith("console closed"), aborts
    assert summarize(flown).complete
