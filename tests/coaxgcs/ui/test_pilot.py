"""Pilot tests: the console driven by keys against the real SITL over loopback.

One SITL serves the module (the link-loss test kills and restarts it, so it runs last); each
test builds its own engine (link, recorder, card runs) and app.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import itertools
import re
import time
from collections.abc import AsyncIterator, Callable, Coroutine, Iterator
from pathlib import Path
from typing import Any

import pytest
from textual.screen import ModalScreen

from coaxgcs.console.engine import Engine, EngineOptions
from coaxgcs.console.remote import RemoteEngine
from coaxgcs.recorder.repair import read_messages
from coaxgcs.sitl.launcher import SitlProcess
from coaxgcs.ui.app import ConsoleApp
from coaxgcs.ui.screens.card import CardScreen
from coaxgcs.ui.screens.dialogs import ConfirmScreen, HelpScreen, PromptScreen
from coaxgcs.ui.screens.params import ParamsScreen
from replay.schema import ATTITUDE
from tests.coaxgcs.ui.fixtures import CARD, onboard_card

SIZE = (100, 30)


def sync(fn: Callable[..., Coroutine[Any, Any, None]]) -> Callable[..., None]:
    """Run an async test body in its own event loop (no pytest-asyncio needed)."""

    @functools.wraps(fn)
    def run(*args: Any, **kwargs: Any) -> None:
        asyncio.run(fn(*args, **kwargs))

    return run


async def _short_idle(min_sleep: float = 0.0, max_sleep: float = 1.0) -> None:
    await asyncio.sleep(0.02)


@pytest.fixture(autouse=True)
def quick_keys(monkeypatch: pytest.MonkeyPatch) -> None:
    """Textual's pilot waits after each key until the process is idle (CPU time stops
    advancing), at most 1 s twice; the link thread keeps this process busy all the time,
    so every key would cost 2 s. A short fixed pause is enough here: the tests wait for the
    state they need explicitly."""
    monkeypatch.setattr("textual.app.wait_for_idle", _short_idle)
    monkeypatch.setattr("textual.pilot.wait_for_idle", _short_idle)


@pytest.fixture(scope="module")
def sitl(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SitlProcess]:
    # Longer than the 100 ms default: the engine answers each ATTITUDE sample at 20 Hz, so a
    # stall of this test process (console and engine share it; seen: 111 ms between two sent
    # SET_ACTUATOR_CONTROL_TARGET) or of the SITL (its telemetry, caught up, arrives late)
    # makes a command late in vehicle time, and a 100 ms failsafe trips on it. These tests are
    # about the console. (The SITL no longer trips on commands that wait in its
    # socket: it acts on each at its arrival time.)
    params = tmp_path_factory.mktemp("sitl") / "sitl.parm"
    params.write_text("FS_OFFB_TO_MS 500\n")
    with SitlProcess("udpin:127.0.0.1:0", params_file=params) as proc:
        yield proc


def make_engine(sitl: SitlProcess | None, tmp: Path, **kw: Any) -> Engine:
    opts = EngineOptions(
        connect=sitl.gcs_link if sitl is not None else None,
        card_path=kw.pop("card_path", CARD),
        log_dir=tmp,
        link_timeout_s=kw.pop("link_timeout_s", 3.0),
        figures=kw.pop("figures", False),
        **kw,
    )
    return Engine(opts).start()


#: How long a redraw, a screen switch or a drawn notice may take before the test calls it
#: lost: a bound on a test gone wrong, not a judgement (the app shares this process with the
#: engine, the recorder and the telemetry, on a machine running other tests).
UI_WAIT_S = 15.0


async def wait_for(pilot: Any, cond: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        await pilot.pause(0.05)


async def connected(pilot: Any, app: ConsoleApp) -> None:
    """The link up, ATTITUDE drawn, and the table the console downloads at connect in (a card
    is refused while it downloads)."""
    await wait_for(pilot, lambda: app.snapshot.link.state == "up", 15.0, "the link")
    await wait_for(pilot, lambda: app.snapshot.vehicle.attitude_deg is not None, 5.0, "ATTITUDE")

    def table() -> bool:
        p = app.snapshot.params
        return bool(p.rows) and not p.downloading

    await wait_for(pilot, table, 30.0, "the parameter table downloaded at connect")


@contextlib.asynccontextmanager
async def console(
    sitl: SitlProcess, tmp: Path, **kw: Any
) -> AsyncIterator[tuple[Engine, ConsoleApp, Any]]:
    """A fresh engine (``make_engine`` options) and its app, connected; the engine is closed on
    the way out, after the app."""
    engine = make_engine(sitl, tmp, **kw)
    try:
        app = ConsoleApp(engine)
        async with app.run_test(size=SIZE) as pilot:
            await connected(pilot, app)
            yield engine, app, pilot
    finally:
        engine.close()


def text_of(app: ConsoleApp, selector: str) -> str:
    return str(app.screen.query_one(selector).render())


@pytest.mark.e2e  # starts the SITL / binds a UDP socket
@sync
async def test_console_as_the_cli_runs_it(tmp_path: Path) -> None:
    """Engine in its own process starting the built-in SITL: the splash while it starts, then
    connect, show, fly (on-board), abort."""
    card = onboard_card(tmp_path, "cli-roll-step")
    engine = RemoteEngine(EngineOptions(card_path=card, log_dir=tmp_path, figures=False))
    engine.start()  # returns at once: the process and the SITL start meanwhile
    try:
        app = ConsoleApp(engine)
        async with app.run_test(size=(80, 24)) as pilot:
            await wait_for(pilot, lambda: app.splash_painted_at is not None, 10.0, "a paint")
            assert app.starting_at_first_paint is True  # drawn before the engine was up
            await connected(pilot, app)
            assert app.flight_shown_at is not None
            await wait_for(
                pilot, lambda: "COAXIAL" in text_of(app, "#link-panel"), UI_WAIT_S, "draw"
            )
            link = text_of(app, "#link-panel")
            assert "UP" in link and "built-in SITL" in link
            shown = re.compile(r"att (\d+)/100")  # achieved/requested, in Hz

            def rate_drawn() -> bool:
                m = shown.search(text_of(app, "#link-panel"))
                return m is not None and int(m[1]) > 80

            await wait_for(pilot, rate_drawn, 5.0, "the rate drawn")
            assert "PWM 15" in text_of(app, "#vehicle-panel")
            await _start_card(pilot, app)
            await pilot.press("1", "ctrl+x")
            await wait_for(pilot, lambda: app.snapshot.card.phase == "done", 5.0, "the abort")
            assert app.snapshot.card.outcome == "aborted"
            assert "operator abort" in app.snapshot.card.reason
            assert app.redraws > 10
    finally:
        engine.close()
    assert engine._proc.exitcode == 0  # closed cleanly (its SITL stopped with it)


@sync
async def test_arm_asks_for_confirmation(sitl: SitlProcess, tmp_path: Path) -> None:
    async with console(sitl, tmp_path) as (_engine, app, pilot):
        await pilot.press("A")
        assert isinstance(app.screen, ConfirmScreen)
        await pilot.press("n")
        assert not isinstance(app.screen, ConfirmScreen)
        await pilot.pause(1.0)
        assert not app.snapshot.vehicle.armed  # refused: nothing was sent
        await pilot.press("A", "y")
        await wait_for(pilot, lambda: app.snapshot.vehicle.armed, 5.0, "armed")
        # Abort with no card: the safe state; a vehicle reached with --connect may be in
        # the air, so it is held level rather than disarmed.
        await pilot.press("ctrl+x")
        await wait_for(pilot, lambda: app.snapshot.vehicle.mode == "HOLD", 5.0, "HOLD")
        assert app.snapshot.vehicle.armed
        await pilot.press("D", "y")
        await wait_for(pilot, lambda: not app.snapshot.vehicle.armed, 5.0, "disarmed")
        kinds = [e.text for e in app.snapshot.events if e.kind == "ack"]
        assert any("COMPONENT_ARM_DISARM: ACCEPTED" in k for k in kinds)


@pytest.mark.serial  # off board in the console's process: its loop timing needs a quiet machine
@sync
async def test_card_runs_to_the_end_with_results_and_figure(
    sitl: SitlProcess, tmp_path: Path
) -> None:
    async with console(sitl, tmp_path, card_path=None, figures=True) as (_engine, app, pilot):
        await pilot.press("2")
        options = app.screen.query_one("#card-list")
        names = [options.get_option_at_index(i).prompt for i in range(options.option_count)]  # type: ignore[attr-defined]
        options.highlighted = names.index(CARD.stem)  # type: ignore[attr-defined]
        await pilot.press("enter")
        await wait_for(pilot, lambda: app.snapshot.card.name == CARD.stem, UI_WAIT_S, "the card")
        assert len(app.snapshot.card.timeline) > 0  # the timeline exists before the start
        await pilot.press("s")
        assert isinstance(app.screen, ConfirmScreen)
        await pilot.press("y")
        await wait_for(pilot, lambda: app.snapshot.card.phase == "running", 15.0, "running")
        await wait_for(pilot, lambda: app.snapshot.card.phase == "done", 15.0, "the end")
        card = app.snapshot.card
        assert card.outcome == "completed", card.reason
        assert all(c.ok for c in card.checks)
        assert [r.label for r in card.steps] == ["roll[0] step", "roll[1] step"]
        assert card.steps[0].rise_time_s is not None and card.steps[0].rise_time_s < 1.0
        assert abs(card.steps[0].size_deg - 8.0) < 1e-9
        assert app.snapshot.controller.sent > 40  # 20 Hz for about 3.5 s
        await wait_for(pilot, lambda: bool(app.snapshot.card.figure_paths), 30.0, "Figure 9")
        paths = [Path(p) for p in app.snapshot.card.figure_paths]
        assert any(p.suffix == ".png" and p.stat().st_size > 10_000 for p in paths)
        await wait_for(pilot, lambda: "figure" in text_of(app, "#card-info"), UI_WAIT_S, "draw")
        assert "COMPLETED" in text_of(app, "#card-info")


@sync
async def test_failed_preflight_blocks_the_start_and_says_why(
    sitl: SitlProcess, tmp_path: Path
) -> None:
    async with console(sitl, tmp_path) as (engine, app, pilot):
        await asyncio.to_thread(engine.refresh_params().result, 20.0)
        # The vehicle's torque limit no longer matches the ground station's airframe.
        await asyncio.to_thread(engine.upload_params({"AF_TLIM_R": 3.0}).result, 20.0)
        assert engine.params.row("AF_TLIM_R").value == 3.0  # type: ignore[union-attr]
        armed_seen = False

        def over() -> bool:
            nonlocal armed_seen
            armed_seen = armed_seen or app.snapshot.vehicle.armed
            return app.snapshot.card.phase == "done"

        await pilot.press("2", "s", "y")
        await wait_for(pilot, over, 20.0, "the preflight verdict")
        card = app.snapshot.card
        assert card.outcome == "preflight_failed"
        failed = [c for c in card.checks if c.ok is False]
        assert [c.name for c in failed] == ["parameters_verified"]
        assert "AF_TLIM_R is 3" in failed[0].detail
        assert not armed_seen and not app.snapshot.vehicle.armed
        await wait_for(
            pilot,
            lambda: "AF_TLIM_R is 3" in text_of(app, "#card-checks"),
            UI_WAIT_S,
            "the reason drawn",
        )
        await asyncio.to_thread(engine.upload_params({"AF_TLIM_R": 4.0}).result, 20.0)
        assert engine.params.row("AF_TLIM_R").value == 4.0  # type: ignore[union-attr]


async def _start_card(pilot: Any, app: ConsoleApp) -> None:
    # Each key once the screen it is meant for is shown (a key sent before the card screen is
    # mounted reaches the flight screen, which has no "s").
    await pilot.press("2")
    await wait_for(pilot, lambda: isinstance(app.screen, CardScreen), UI_WAIT_S, "the card screen")
    for attempt in range(3):
        await pilot.press("s")
        await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), UI_WAIT_S, "question")
        await pilot.press("y")
        if attempt:  # the panel still shows the refused run until the new one begins
            await wait_for(pilot, lambda: app.snapshot.card.phase != "done", UI_WAIT_S, "restart")
        try:
            await wait_for(
                pilot,
                lambda: app.snapshot.card.phase in FLYING or _refused_for_load(app),
                20.0,
                "the card in flight",
            )
        except AssertionError as exc:  # say why (a failed preflight check names its reason)
            c = app.snapshot.card
            failed = [f"{k.name}: {k.detail}" for k in c.checks if k.ok is False]
            why = f"phase {c.phase}, {c.outcome}: {c.reason}; {failed}"
            raise AssertionError(f"{exc}; {why}") from None
        if not _refused_for_load(app):
            return
        # An off-board card's loop_timing preflight refused a machine too loaded to close the
        # loop in time (seen alone on a VM losing a quarter of its CPU to steal): right, and not
        # what these tests are about. Nothing was sent to the vehicle; fly again.
    raise AssertionError(f"loop_timing refused the card three times: {app.snapshot.card.reason}")


FLYING = ("settling", "running")


def _refused_for_load(app: ConsoleApp) -> bool:
    c = app.snapshot.card
    return (
        c.phase == "done"
        and c.outcome == "preflight_failed"
        and any(k.name == "loop_timing" and k.ok is False for k in c.checks)
    )


@pytest.mark.parametrize("where", ["1", "3", "4", "question_mark", "A"])
@sync
async def test_abort_mid_card(sitl: SitlProcess, tmp_path: Path, where: str) -> None:
    """Ctrl+X from the flight, params and log screens, the help screen and a dialog (an
    on-board card: the keys are the subject, and an off-board card's loop_timing preflight
    rightly refuses a machine too loaded to close its loop)."""
    card_path = onboard_card(tmp_path, "abort-keys")
    async with console(sitl, tmp_path, card_path=card_path) as (_engine, app, pilot):
        await _start_card(pilot, app)
        await pilot.press(where)
        if where == "question_mark":
            assert isinstance(app.screen, HelpScreen)
        if where == "A":
            assert isinstance(app.screen, ConfirmScreen)
        await pilot.press("ctrl+x")
        await wait_for(pilot, lambda: app.snapshot.card.phase == "done", 5.0, "the abort")
        card = app.snapshot.card
        log = [f"{e.unix_s % 100:.2f} {e.kind} {e.text}" for e in app.snapshot.events]
        assert card.outcome == "aborted", log
        assert "operator abort" in card.reason, log
        # The vehicle's own heartbeat (1 Hz) shows it: an abort 0.3 s after arming can come
        # before any heartbeat reported the arming, so "not armed" alone may be the old state.
        await wait_for(
            pilot, lambda: (v := app.snapshot.vehicle).mode == "HOLD" and not v.armed, 5.0, "HOLD"
        )
        texts = [e.text for e in app.snapshot.events]
        assert any(t.startswith("vehicle confirmed HOLD + disarmed") for t in texts), texts
        assert any(e.kind == "abort" for e in app.snapshot.events)


@sync
async def test_abort_from_the_card_screen(sitl: SitlProcess, tmp_path: Path) -> None:
    card_path = onboard_card(tmp_path, "abort-keys")  # as test_abort_mid_card
    async with console(sitl, tmp_path, card_path=card_path) as (_engine, app, pilot):
        await _start_card(pilot, app)
        await pilot.press("ctrl+x")  # still on the card screen
        await wait_for(pilot, lambda: app.snapshot.card.phase == "done", 5.0, "the abort")
        assert app.snapshot.card.outcome == "aborted"
        await wait_for(pilot, lambda: not app.snapshot.vehicle.armed, 5.0, "disarm")


@sync
async def test_edit_and_upload_a_parameter(sitl: SitlProcess, tmp_path: Path) -> None:
    async with console(sitl, tmp_path) as (engine, app, pilot):
        await pilot.press("3", "r")
        await wait_for(pilot, lambda: len(app.snapshot.params.rows) > 100, 20.0, "table")
        screen = app.screen
        assert isinstance(screen, ParamsScreen)
        # Typed only once "/" has moved the focus to the search box: a key that comes before
        # that reaches the screen and the app ("A" is arm, and its dialog took the rest).
        await pilot.press("slash")
        await wait_for(pilot, lambda: app.focused is screen.search, UI_WAIT_S, "the search box")
        await pilot.press(*"ARM_LEVEL", "enter")
        await wait_for(pilot, lambda: screen.table.row_count == 1, UI_WAIT_S, "the filter")
        await pilot.press("e")
        assert isinstance(app.screen, PromptScreen)
        box = app.screen.query_one("#answer")
        box.value = "500"  # type: ignore[attr-defined]
        await pilot.press("enter")
        assert isinstance(app.screen, PromptScreen)  # refused: the dialog stays
        # Drawn by the dialog's next refresh, which a loaded machine may not have run yet.
        await wait_for(
            pilot, lambda: "out of range [0.5, 90]" in text_of(app, "#error"), 5.0, "the refusal"
        )
        box.value = "7.5"  # type: ignore[attr-defined]
        await pilot.press("enter")
        assert isinstance(app.screen, ParamsScreen)
        # staged by the dialog's result callback, which runs after the dialog is gone
        await wait_for(pilot, lambda: bool(screen.staged), UI_WAIT_S, "the staged value")
        assert screen.staged == {"ARM_LEVEL_DEG": 7.5}
        await pilot.press("u")

        def verified() -> bool:
            return any(r.name == "ARM_LEVEL_DEG" and r.ok for r in app.snapshot.params.results)

        await wait_for(pilot, verified, 10.0, "the upload result")
        assert "read back 7.5: verified" in text_of(app, "#param-results")
        assert engine.link is not None
        value = await asyncio.to_thread(engine.link.read_param, "ARM_LEVEL_DEG", 5.0)
        assert value.value == 7.5  # what the vehicle holds now
        # A value refused here is never sent; the result says why.
        engine.upload_params({"ARM_LEVEL_DEG": 5.0, "DIST_MODE": 9.0}).result(15.0)
        results = {r.name: r for r in engine.snapshot().params.results}
        assert results["ARM_LEVEL_DEG"].ok
        assert not results["DIST_MODE"].ok and "out of range" in results["DIST_MODE"].reason
        value = await asyncio.to_thread(engine.link.read_param, "DIST_MODE", 5.0)
        assert value.value == 0.0


@sync
async def test_250hz_telemetry_recorded_without_drops(sitl: SitlProcess, tmp_path: Path) -> None:
    engine = make_engine(sitl, tmp_path, telemetry_hz=250.0)
    seen: list[int] = []
    try:
        app = ConsoleApp(engine, redraw_hz=30.0)
        async with app.run_test(size=SIZE) as pilot:
            await connected(pilot, app)
            await wait_for(
                pilot,
                lambda: app.snapshot.link.rates_hz.get("ATTITUDE", 0) > 225,
                10.0,
                "ATTITUDE at 250 Hz",
            )
            assert engine.link is not None
            engine.link.add_listener(
                lambda msg, _ns: (
                    seen.append(msg.time_boot_ms) if msg.get_type() == "ATTITUDE" else None
                )
            )
            redraws = [app.redraws]
            for key in ("2", "3", "4", "1") * 2:  # the UI busy redrawing meanwhile
                await pilot.press(key)
                await pilot.pause(0.4)
                redraws.append(app.redraws)
    finally:
        engine.close()
    assert engine.recorder is not None
    stats = engine.recorder.stats()
    assert stats.dropped == 0
    recorded = {
        round(rec["vehicle_time_s"] * 1000)
        for _topic, _t, rec in read_messages(engine.recorder.path, ATTITUDE.topic)
    }
    # 250 Hz on the vehicle's clock, over at least 2 s of it
    assert len(seen) > 500
    assert (len(seen) - 1) / ((seen[-1] - seen[0]) / 1e3) == pytest.approx(250.0, rel=0.05)
    missing = [t for t in seen if t not in recorded]
    assert missing == []
    # The UI kept redrawing on every screen meanwhile (its rate is load, not the subject)
    assert all(b > a for a, b in itertools.pairwise(redraws)), redraws


# ---------------------------------------------------------------- console safety (issue 10, 7)


def notices(app: ConsoleApp) -> list[str]:
    """The notifications shown so far (Textual keeps them on the app)."""
    return [n.message for n in app._notifications]


async def press_for(pilot: Any, app: ConsoleApp, key: str, screen: type) -> None:
    """Press ``key`` and wait until ``screen`` is on top (a loaded machine is slow to switch)."""
    await pilot.press(key)
    await wait_for(pilot, lambda: isinstance(app.screen, screen), 5.0, f"{screen.__name__}")


async def arm(pilot: Any, app: ConsoleApp) -> None:
    await press_for(pilot, app, "A", ConfirmScreen)
    await pilot.press("y")
    await wait_for(pilot, lambda: app.snapshot.vehicle.armed, 5.0, "armed")


async def disarm(pilot: Any, app: ConsoleApp) -> None:
    await press_for(pilot, app, "D", ConfirmScreen)  # (e): disarming asks
    await pilot.press("y")
    await wait_for(pilot, lambda: not app.snapshot.vehicle.armed, 5.0, "disarmed")


@sync
async def test_quit_from_the_palette_or_ctrl_q_asks_while_armed_and_disarm_asks(
    sitl: SitlProcess, tmp_path: Path
) -> None:
    async with console(sitl, tmp_path) as (_engine, app, pilot):
        await arm(pilot, app)
        palette_quit = [c for c in app.get_system_commands(app.screen) if c.title == "Quit"]
        assert len(palette_quit) == 1  # Textual's own Quit is replaced, not listed twice
        palette_quit[0].callback()
        # (a): it asks instead of quitting
        await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), 5.0, "the question")
        await pilot.press("n")
        await wait_for(pilot, lambda: not isinstance(app.screen, ConfirmScreen), 5.0, "closed")
        await press_for(pilot, app, "ctrl+q", ConfirmScreen)
        await pilot.press("n")
        await wait_for(pilot, lambda: not isinstance(app.screen, ConfirmScreen), 5.0, "closed")
        assert app.return_code is None and app.is_running
        # (e) D asks; "n" keeps the vehicle armed
        await press_for(pilot, app, "D", ConfirmScreen)
        await pilot.press("n")
        redraws = app.redraws
        await wait_for(pilot, lambda: app.redraws > redraws + 10, 5.0, "snapshots")
        assert app.snapshot.vehicle.armed
        await disarm(pilot, app)


@sync
async def test_quit_while_armed_sends_the_safe_state_and_waits_for_the_vehicle(
    sitl: SitlProcess, tmp_path: Path
) -> None:
    """(b): "q", "y" with no card running: HOLD + DISARM until the vehicle confirms, then
    the console ends (before, nothing was sent and the vehicle stayed armed)."""
    engine = make_engine(sitl, tmp_path, abort_action="disarm")
    try:
        app = ConsoleApp(engine)
        async with app.run_test(size=SIZE) as pilot:
            await connected(pilot, app)
            await arm(pilot, app)
            await press_for(pilot, app, "q", ConfirmScreen)
            await pilot.press("y")
            deadline = time.monotonic() + 10.0
            while app.return_code is None and time.monotonic() < deadline:
                await asyncio.sleep(0.05)
            assert app.return_code == 0
        # the vehicle's own heartbeat (1 Hz) shows it safe
        deadline = time.monotonic() + 5.0
        while engine.telemetry.vehicle.armed and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        assert not engine.telemetry.vehicle.armed and engine.telemetry.vehicle.mode == "HOLD"
        # and the console quit only once the vehicle had confirmed it
        safing = engine.safing
        assert safing is not None and safing.safing.confirmed, engine.safing_view()
        assert safing.safing.summary.startswith("vehicle confirmed HOLD + disarmed at +")
        texts = [e.text for e in engine.snapshot().events if e.kind == "safing"]
        assert texts[-1] == safing.safing.summary
    finally:
        engine.close()


@sync
async def test_a_card_on_an_armed_vehicle_is_refused_before_anything_is_sent(
    sitl: SitlProcess, tmp_path: Path
) -> None:
    """(c): an on-board card would upload the gains and switch the controller first; armed,
    nothing may change on the vehicle (its parameter file is written on every change)."""
    onboard = CARD.parent / "maneuvers.toml"
    assert sitl.params_file is not None
    store = Path(sitl.params_file)
    async with console(sitl, tmp_path, card_path=onboard) as (engine, app, pilot):
        await arm(pilot, app)
        before = store.read_text()
        await press_for(pilot, app, "2", CardScreen)
        await press_for(pilot, app, "s", ConfirmScreen)
        await pilot.press("y")
        await wait_for(
            pilot, lambda: any("already armed" in n for n in notices(app)), UI_WAIT_S, "no"
        )
        assert engine.run is None  # no preflight, no gain upload, no controller switch
        assert "nothing was sent" in next(n for n in notices(app) if "already armed" in n)
        redraws = app.redraws
        await wait_for(pilot, lambda: app.redraws > redraws + 10, 5.0, "snapshots")
        assert store.read_text() == before
        await disarm(pilot, app)


@sync
async def test_ctrl_x_closes_every_dialog_and_voids_its_confirmation(
    sitl: SitlProcess, tmp_path: Path
) -> None:
    """(d): after Ctrl+X a "y" must not start the card (nor arm)."""
    async with console(sitl, tmp_path) as (engine, app, pilot):
        await press_for(pilot, app, "2", CardScreen)
        await press_for(pilot, app, "s", ConfirmScreen)
        await pilot.press("ctrl+x")
        assert not isinstance(app.screen, ModalScreen)
        await pilot.press("y")
        await press_for(pilot, app, "A", ConfirmScreen)
        await pilot.press("ctrl+x")
        assert not isinstance(app.screen, ModalScreen)
        await pilot.press("y")
        redraws = app.redraws
        await wait_for(pilot, lambda: app.redraws > redraws + 10, 5.0, "snapshots")
        assert engine.run is None and app.snapshot.card.phase == "idle"
        assert not app.snapshot.vehicle.armed
        # the parameter editor too
        await press_for(pilot, app, "3", ParamsScreen)
        await pilot.press("r")
        await wait_for(pilot, lambda: len(app.snapshot.params.rows) > 100, 20.0, "table")
        await press_for(pilot, app, "e", PromptScreen)
        await pilot.press("ctrl+x")
        assert not isinstance(app.screen, ModalScreen)


@pytest.mark.e2e  # starts the SITL / binds a UDP socket
@sync
async def test_ctrl_x_with_no_vehicle_says_nothing_was_sent(tmp_path: Path) -> None:
    """(f): before, it said "ABORT sent ... safe state" with nobody to send it to."""
    from coaxgcs.sitl.launcher import free_udp_port

    silent = f"udpin:127.0.0.1:{free_udp_port()}"
    engine = Engine(EngineOptions(connect=silent, card_path=CARD, log_dir=tmp_path)).start()
    try:
        app = ConsoleApp(engine)
        async with app.run_test(size=SIZE) as pilot:
            await pilot.press("ctrl+x")
            want = f"ABORT: nothing sent: no vehicle heard yet on {silent}"
            await wait_for(pilot, lambda: want in notices(app), UI_WAIT_S, "the abort notice")
            assert not any("safe state" in n for n in notices(app))
            assert want in [e.text for e in engine.snapshot().events]
    finally:
        engine.close()


@sync
async def test_link_lost_and_restored(sitl: SitlProcess, tmp_path: Path) -> None:
    async with console(sitl, tmp_path, link_timeout_s=2.0) as (_engine, app, pilot):
        sitl.kill()
        await wait_for(pilot, lambda: app.snapshot.link.state == "lost", 5.0, "link lost")
        banner = app.screen.query_one("#link-banner")
        await wait_for(pilot, lambda: banner.has_class("lost"), 2.0, "the lost banner")
        assert "LINK LOST" in str(banner.render())
        # The values on screen are the last ones heard: marked so (issue 14 item 7).
        await wait_for(pilot, lambda: "STALE" in text_of(app, "#vehicle-panel"), 2.0, "stale")
        assert "STALE" in text_of(app, "#status-text")
        sitl.start()
        await wait_for(pilot, lambda: app.snapshot.link.state == "up", 20.0, "link back")
        await wait_for(pilot, lambda: banner.has_class("back"), 2.0, "the back banner")
        assert "LINK BACK" in str(banner.render())
        await wait_for(pilot, lambda: "STALE" not in text_of(app, "#vehicle-panel"), 2.0, "fresh")
        assert "STALE" not in text_of(app, "#status-text")
        assert app.snapshot.link.outages == 1
        kinds = [e.kind for e in app.snapshot.events]
        assert "link_lost" in kinds and "link_regained" in kinds
