"""The pure parts of issue 14 items 1, 4 and 7: the next-step hint per screen and state, the
log's kind filter and search, a process's exit status in words, a diff's range flags."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from coaxgcs.console.params_model import ParamModel
from coaxgcs.console.simulator import exit_status
from coaxgcs.console.state import (
    CardView,
    EventLine,
    LinkView,
    ParamsView,
    SimulatorView,
    Snapshot,
)
from coaxgcs.params.client import DownloadDone, ParamValue
from coaxgcs.ui.hints import hint_text
from coaxgcs.ui.screens.log import KIND_FILTERS, filtered
from coaxgcs.wire.codec import mavlink

UP = Snapshot(link=LinkView(connection="udpout:127.0.0.1:5760", state="up"))
CHOSEN = replace(UP, card=CardView(name="short-roll-step", path="x.toml"))


@pytest.mark.parametrize(
    ("snap", "screen", "want"),
    [
        (UP, "flight", "press 2 to choose a card"),
        (UP, "card", "Up/Down highlight a card, Enter chooses it"),
        (CHOSEN, "flight", "press 2, then S to fly card 'short-roll-step'"),
        (CHOSEN, "card", "S flies 'short-roll-step'"),
        (UP, "parameters", "R downloads the parameter table"),
        (replace(UP, params=ParamsView(received=3, total=10, downloading=True)), "parameters",
         "downloading the parameters 3/10"),
        (UP, "log", "K filters by kind, / searches"),
        (replace(UP, link=LinkView(connection="udpin:0.0.0.0:14550", state="connecting")),
         "card", "waiting for a heartbeat on udpin:0.0.0.0:14550"),
        (replace(UP, simulator=SimulatorView(state="exited")), "log", "R restarts it"),
        (replace(CHOSEN, card=replace(CHOSEN.card, phase="running")), "parameters",
         "Ctrl+X aborts"),
    ],
)  # fmt: skip
def test_every_screen_says_what_to_do_next(snap: Snapshot, screen: str, want: str) -> None:
    assert want in hint_text(snap, screen)


def test_the_log_filters_by_kind_and_searches_kind_and_text() -> None:
    events = [
        EventLine(0.0, "statustext", "Armed in ONBOARD_ATTITUDE"),
        EventLine(1.0, "ack", "COMPONENT_ARM_DISARM: ACCEPTED"),
        EventLine(2.0, "step_start", "start roll[0] step"),
        EventLine(3.0, "abort", "operator abort (Ctrl+X)"),
        EventLine(4.0, "link_lost", "no heartbeat for 3.0 s"),
        EventLine(5.0, "param_diff", "~ ARM_LEVEL_DEG 5 -> 500 (OUT OF RANGE [0.5, 90])"),
    ]
    kinds = dict(KIND_FILTERS)
    assert [e.kind for e in filtered(events, kinds["all"], "")] == [e.kind for e in events]
    for name, kind in [
        ("STATUSTEXT", "statustext"),
        ("acks", "ack"),
        ("steps", "step_start"),
        ("aborts", "abort"),
        ("link", "link_lost"),
        ("params", "param_diff"),
    ]:
        assert [e.kind for e in filtered(events, kinds[name], "")] == [kind], name  # fmt: skip
    assert [e.unix_s for e in filtered(events, kinds["all"], "arm")] == [0.0, 1.0, 5.0]
    assert [e.unix_s for e in filtered(events, kinds["all"], "link_lost")] == [4.0]  # the kind


def test_exit_status_in_words() -> None:
    assert exit_status(-9) == "killed by signal 9 (SIGKILL)"
    assert exit_status(-15) == "killed by signal 15 (SIGTERM)"
    assert exit_status(130) == "exit status 130"
    assert exit_status(0) == "exit status 0"


def test_a_diff_flags_values_the_vehicle_s_parameter_may_not_take() -> None:
    model = ParamModel()
    real, whole = mavlink.MAV_PARAM_TYPE_REAL32, mavlink.MAV_PARAM_TYPE_INT32
    values = {
        "ARM_LEVEL_DEG": ParamValue("ARM_LEVEL_DEG", 5.0, real, 0),
        "MPC_N": ParamValue("MPC_N", 20.0, whole, 1),
    }
    model.downloaded(DownloadDone(values, 2, ()), sitl=True)  # the contract's ranges
    notes = model.range_notes(
        {"ARM_LEVEL_DEG": 500.0, "MPC_N": 20.5, "NO_SUCH": 1.0, "FS_OFFB_TO_MS": math.nan}
    )
    assert notes["ARM_LEVEL_DEG"] == "OUT OF RANGE [0.5, 90]"
    assert notes["MPC_N"].startswith("INVALID: MPC_N=20.5 is not an integer")
    assert "NO_SUCH" not in notes and "FS_OFFB_TO_MS" not in notes  # not on this vehicle
    assert model.range_notes({"ARM_LEVEL_DEG": 7.5, "MPC_N": 30.0}) == {}
