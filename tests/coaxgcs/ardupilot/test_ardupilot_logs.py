"""Replay of real ArduPilot logs kept in tests/data/ardupilot (no ArduPilot binary needed).

One on-board flight of ``configs/cards/figure9-ardupilot.toml`` on ArduCopter's coax SITL
(tests/data/ardupilot/README.md): this tool's MCAP and ArduPilot's own DataFlash ``.BIN`` of
the same flight; and the MCAP of an off-board flight of the card (the rate-level ESO+MPC).
The on-board pair must give exactly the card's five roll steps with the same default
detection (the ``.BIN``'s reference is ArduPilot's shaped attitude target, ANG.DesRoll: replay
allows it the shaped rise and dwell of :class:`replay.steps.StepDetection` by itself), and the
step metrics of the two within 10 % of each other.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from replay import load
from replay.metrics import step_metrics
from replay.steps import find_steps, no_steps_reason

DATA = Path(__file__).resolve().parents[2] / "data" / "ardupilot"
MCAP = DATA / "figure9-onboard.mcap"
BIN = DATA / "figure9-onboard.BIN"
OFFBOARD = DATA / "figure9-offboard.mcap"
#: figure9-ardupilot.toml's roll steps (deg): hold 0, +10, 0, -10, +5, 0.
CARD_STEPS_DEG = (10.0, -10.0, -10.0, 15.0, -5.0)
#: Relative agreement asked of the two logs' metrics (issue 12's acceptance).
AGREE = 0.10


def _steps(path: Path) -> list:
    log = load(path)
    steps = find_steps(log, "roll")
    assert steps, no_steps_reason(log, "roll")
    return [step_metrics(log, s) for s in steps]


@pytest.fixture(scope="module")
def both() -> tuple[list, list]:
    return _steps(MCAP), _steps(BIN)


def test_the_logs_are_small_enough_to_keep() -> None:
    assert MCAP.stat().st_size + BIN.stat().st_size + OFFBOARD.stat().st_size < 4_500_000


@pytest.mark.parametrize("which", [0, 1], ids=["mcap", "bin"])
def test_each_log_gives_exactly_the_cards_five_steps(both: tuple[list, list], which: int) -> None:
    ms = both[which]
    sizes = [math.degrees(m.step.size_rad) for m in ms]
    assert len(sizes) == len(CARD_STEPS_DEG), sizes
    for got, want in zip(sizes, CARD_STEPS_DEG, strict=True):
        assert got == pytest.approx(want, abs=0.3)
    # The .BIN's steps come from the attitude target, the MCAP's from the sent reference.
    source = {m.step.source for m in ms}
    assert source == ({"reference"} if which == 0 else {"attitude target"})


def test_mcap_and_bin_agree_on_every_steps_metrics(both: tuple[list, list]) -> None:
    mcap, bin_ = both
    # The same steps of the flight: the MCAP's times are the card's, the .BIN's the vehicle's
    # boot clock, so the steps' times after the first one must agree (within 50 ms).
    t0_mcap, t0_bin = mcap[0].step.start_s, bin_[0].step.start_s
    for a, b in zip(mcap, bin_, strict=True):
        assert abs((a.step.start_s - t0_mcap) - (b.step.start_s - t0_bin)) < 0.05, (a, b)
        for name in ("rise_time_s", "overshoot_pct", "settling_5pct_s"):
            va, vb = a.values[name], b.values[name]
            assert va is not None and vb is not None, (name, a.reasons, b.reasons)
            assert abs(va - vb) <= AGREE * max(abs(va), abs(vb)), (a.step.start_s, name, va, vb)
        # The steady-state error is tenths of a degree: judged against the step's size (a
        # relative difference of two near-zero numbers says nothing about either log).
        ea, eb = a.values["steady_state_error_rad"], b.values["steady_state_error_rad"]
        assert ea is not None and eb is not None
        assert abs(ea - eb) <= AGREE * abs(a.step.size_rad), (a.step.start_s, ea, eb)


def test_the_clean_links_loss_count_is_zero() -> None:
    # ArduPilot's own messages (AHRS, SIMSTATE, ...) decoded with its dialect and sequence gaps
    # counted from every frame's header: nothing lost on the SITL's loopback TCP link.
    import json

    from mcap.reader import make_reader

    with MCAP.open("rb") as f:
        health = [
            json.loads(m.data) for _s, _c, m in make_reader(f).iter_messages(["/link/health"])
        ]
    assert len(health) > 10
    last = health[-1]
    assert last["seq_lost_total"] == 0 and last["seq_loss_percent"] == 0.0
    assert last["bad_crc_total"] == 0 and last["recorder_drops_total"] == 0


def test_the_offboard_rate_level_flight_replays_with_its_five_steps_and_sent_rates() -> None:
    import json

    from mcap.reader import make_reader

    from coaxgcs.contract.profiles import ARDUPILOT

    log = load(OFFBOARD)
    steps = find_steps(log, "roll")
    assert [round(math.degrees(s.size_rad)) for s in steps] == [10, -10, -10, 15, -5]
    assert {s.source for s in steps} == {"reference"} and all(s.marked for s in steps)
    # Figure 9's expected rate off-board is what the loop sent (the rate commands).
    _rates, source = log.expected_rate("roll")
    assert source == "MPC predicted rate"
    for m in (step_metrics(log, s) for s in steps):
        rise = m.values["rise_time_s"]
        assert rise is not None and 0.3 < rise < 1.0, (m.step.start_s, m.values, m.reasons)
    with OFFBOARD.open("rb") as f:
        cycles = [
            json.loads(m.data) for _s, _c, m in make_reader(f).iter_messages(["/offboard/cycle"])
        ]
    # 239 control cycles and the one stale sample withheld ("fly": sent 239, stale 1).
    assert len(cycles) == 240 and {c["command_level"] for c in cycles} == {"rate"}
    assert ARDUPILOT.rate_response is not None
    limit = ARDUPILOT.rate_response.rate_limit_rad_s
    sent = [c for c in cycles if c["sent"]]
    assert len(sent) == 239
    for c in sent:  # what went out: finite and within the profile's limits
        for i, axis in enumerate("pqr"):
            value = c[f"expected_{axis}_rad_s"]
            assert math.isfinite(value) and abs(value) <= limit[i] + 1e-9
    ran = [c for c in cycles if not c["status"].startswith("not run")]
    assert len(ran) == 239 and all(c["ok"] for c in ran)  # this flight had no fallback plan
