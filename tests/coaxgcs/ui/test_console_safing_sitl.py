"""The console's safing through a link outage (issue 10, item 3, the console's half).

The real SITL behind :class:`LossyUdpRelay`, which black-holes every datagram both ways while
``loss`` is 1. Before, an abort with no card sent HOLD and DISARM once, into the outage, and
never again: the vehicle stayed armed when the link came back, and the console had said
"ABORT sent ... safe state".
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

import pytest

from coaxgcs.console.engine import Engine, EngineOptions
from coaxgcs.sitl.launcher import SitlProcess
from coaxgcs.ui.app import ConsoleApp
from tests.coaxgcs.link.lossy_relay import LossyUdpRelay
from tests.coaxgcs.ui.fixtures import CARD
from tests.coaxgcs.ui.test_pilot import (
    SIZE,
    UI_WAIT_S,
    arm,
    connected,
    notices,
    quick_keys,  # noqa: F401 - the autouse fixture, for this module too
    sync,
    wait_for,
)

pytestmark = [pytest.mark.slow, pytest.mark.e2e]


@pytest.fixture
def relayed() -> Iterator[tuple[LossyUdpRelay, SitlProcess]]:
    with (
        LossyUdpRelay(loss=0.0) as relay,
        SitlProcess(f"udpout:127.0.0.1:{relay.vehicle_port}") as sitl,
    ):
        yield relay, sitl


def _engine(relay: LossyUdpRelay, tmp: Path, **kw: float) -> Engine:
    options = EngineOptions(
        connect=f"udpout:127.0.0.1:{relay.gcs_port}",
        card_path=CARD,
        log_dir=tmp,
        abort_action="disarm",
        figures=False,
        **kw,  # type: ignore[arg-type]
    )
    return Engine(options).start()


@sync
async def test_an_abort_into_an_outage_is_resent_until_the_vehicle_confirms(
    relayed: tuple[LossyUdpRelay, SitlProcess], tmp_path: Path
) -> None:
    relay, _sitl = relayed
    engine = _engine(relay, tmp_path)
    try:
        app = ConsoleApp(engine)
        async with app.run_test(size=SIZE) as pilot:
            await connected(pilot, app)
            await arm(pilot, app)
            relay.loss = 1.0
            dropped = relay.dropped["to_vehicle"]
            await pilot.press("ctrl+x")
            await wait_for(pilot, lambda: any("re-sent until" in n for n in notices(app)),
                           UI_WAIT_S, "the abort notice")  # fmt: skip
            # it says what went where: into the link, not "the vehicle is safe"
            said = next(n for n in notices(app) if n.startswith("ABORT"))
            assert said.startswith("ABORT: HOLD + DISARM sent to vehicle 1/1 on udpout:")
            # the outage eats several rounds of HOLD + DISARM (re-sent every 0.25 s)
            assert engine.safing is not None
            sent = engine.safing.safing.sent

            def four_rounds_lost() -> bool:
                return sent["hold"] >= 4 and relay.dropped["to_vehicle"] >= dropped + 8

            await wait_for(pilot, four_rounds_lost, 10.0, "re-sends into the outage")
            assert app.snapshot.safing.active and not app.snapshot.safing.confirmed
            relay.loss = 0.0
            await wait_for(pilot, lambda: app.snapshot.safing.confirmed, 10.0, "confirmation")
            summary = app.snapshot.safing.summary
            assert summary.startswith("vehicle confirmed HOLD + disarmed at +")
            # four sends 0.25 s apart went before the link came back
            assert float(summary.split("+")[-1].removesuffix(" s")) >= 0.7
            await wait_for(
                pilot, lambda: f"safe state: {summary}" in notices(app), UI_WAIT_S, "told"
            )
            await wait_for(pilot, lambda: not app.snapshot.vehicle.armed, 5.0, "heartbeat")
            assert app.snapshot.vehicle.mode == "HOLD"
    finally:
        engine.close()


@sync
async def test_a_link_lost_while_armed_is_safed_and_an_unknown_outcome_is_said(
    relayed: tuple[LossyUdpRelay, SitlProcess], tmp_path: Path
) -> None:
    """No key pressed: losing the link while armed between cards starts the safing; when the
    link stays down past the give-up time, the console says the state is unknown."""
    relay, _sitl = relayed
    engine = _engine(relay, tmp_path, link_timeout_s=1.5, safing_give_up_s=2.0)
    try:
        app = ConsoleApp(engine)
        async with app.run_test(size=SIZE) as pilot:
            await connected(pilot, app)
            await arm(pilot, app)
            relay.loss = 1.0
            await wait_for(pilot, lambda: app.snapshot.link.state == "lost", 5.0, "link lost")
            await wait_for(pilot, lambda: app.snapshot.safing.active, UI_WAIT_S, "safing")
            await wait_for(pilot, lambda: not app.snapshot.safing.active, 5.0, "give-up")
            safing = app.snapshot.safing
            assert not safing.confirmed
            # given up at the first look at the clock past 2 s (a loaded machine looks late,
            # but never early)
            given_up = re.fullmatch(
                r"vehicle state unknown: link still down after (\d+\.\d) s", safing.summary
            )
            assert given_up and 2.0 <= float(given_up[1]) < 5.0, safing.summary
            assert f"SAFE STATE NOT CONFIRMED: {safing.summary}" in notices(app)
            relay.loss = 0.0
            await wait_for(pilot, lambda: app.snapshot.link.state == "up", 10.0, "link back")
            # told the truth: nothing confirmed it, and the vehicle is indeed still armed
            assert app.snapshot.vehicle.armed
            await pilot.press("ctrl+x")  # an abort now is heard, and confirmed
            await wait_for(pilot, lambda: app.snapshot.safing.confirmed, 5.0, "confirmation")
    finally:
        engine.close()
