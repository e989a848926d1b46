"""The PARAM protocol over loopback UDP: list, read, set, refusals, atomic apply, persistence."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from coaxgcs.sitl.launcher import SitlProcess
from coaxgcs.wire.codec import mavlink
from tests.coaxgcs.sitl.helpers import connect, read_param, set_param, wait_for

pytestmark = pytest.mark.slow

StartSitl = Callable[..., SitlProcess]


def _refused(conn: Any, name: str, value: float) -> tuple[Any, str]:
    """PARAM_SET that must be refused: (the unchanged echo, the STATUSTEXT)."""
    before = read_param(conn, name).param_value
    conn.mav.param_set_send(conn.target_system, conn.target_component, name.encode(), value,
                            mavlink.MAV_PARAM_TYPE_REAL32)  # fmt: skip
    text = wait_for(conn, lambda m: m.get_type() == "STATUSTEXT" and name in m.text)
    echo = wait_for(conn, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name)
    assert echo.param_value == before
    assert read_param(conn, name).param_value == before
    return echo, text.text


def test_list_read_and_set_round_trip(start_sitl: StartSitl) -> None:
    conn = connect(start_sitl(speedup=5))
    conn.mav.param_request_list_send(conn.target_system, conn.target_component)
    first = wait_for(conn, lambda m: m.get_type() == "PARAM_VALUE")
    table = {first.param_index: first}
    while len(table) < first.param_count:
        m = wait_for(conn, lambda m: m.get_type() == "PARAM_VALUE")
        table[m.param_index] = m
    assert sorted(table) == list(range(first.param_count))
    names = {m.param_id for m in table.values()}
    assert len(names) == first.param_count and all(len(n) <= 16 for n in names)
    for needed in ("CTRL_REV", "CTRL_TS", "ESO_L_0_0", "ESO_P1_RE", "MPC_N", "MPC_Q1", "MPC_R1",
                   "MPC_S1", "MPC_UMAX_R", "AF_TLIM_R", "PWM_NEUTRAL_1", "FS_OFFB_TO_MS",
                   "SR_ATTITUDE", "DIST_MODE", "DIST_ROLL", "DIST_GUST"):  # fmt: skip
        assert needed in names
    by_name = {m.param_id: m for m in table.values()}
    assert by_name["FS_OFFB_TO_MS"].param_value == 100
    assert by_name["FS_OFFB_TO_MS"].param_type == mavlink.MAV_PARAM_TYPE_INT32
    assert by_name["PWM_NEUTRAL_1"].param_value == 1540
    # read by index gives the same parameter as the list
    idx = by_name["MPC_Q1"].param_index
    conn.mav.param_request_read_send(conn.target_system, conn.target_component, b"", idx)
    m = wait_for(conn, lambda m: m.get_type() == "PARAM_VALUE" and m.param_index == idx)
    assert m.param_id == "MPC_Q1"
    # set: echoed and read back
    assert set_param(conn, "MPC_Q1", 55.5).param_value == 55.5
    assert read_param(conn, "MPC_Q1").param_value == 55.5
    assert set_param(conn, "MPC_N", 6).param_value == 6


def test_refusals_name_the_parameter_and_change_nothing(start_sitl: StartSitl) -> None:
    conn = connect(start_sitl(speedup=5))
    _, text = _refused(conn, "MPC_N", 200)
    assert "out of range" in text
    _, text = _refused(conn, "MPC_N", 4.5)
    assert "not an integer" in text
    _, text = _refused(conn, "MPC_R1", float("nan"))
    assert "MPC_R1" in text
    _, text = _refused(conn, "PWM_MIN", 1600)  # above the 1540 µs neutral
    assert "PWM" in text
    # in the contract's range, but beyond the vehicle's own actuators (AF_TLIM_R = 4 N·m)
    _, text = _refused(conn, "MPC_UMAX_R", 5.0)
    assert "MPC_UMAX_R=5 > AF_TLIM_R=4" in text
    assert set_param(conn, "MPC_UMAX_R", 3.5).param_value == 3.5
    # unknown: a STATUSTEXT naming it and no PARAM_VALUE at all
    conn.mav.param_set_send(conn.target_system, conn.target_component, b"NO_SUCH_PARAM", 1.0,
                            mavlink.MAV_PARAM_TYPE_REAL32)  # fmt: skip
    text_msg = wait_for(conn, lambda m: m.get_type() == "STATUSTEXT")
    assert "NO_SUCH_PARAM" in text_msg.text and "unknown" in text_msg.text
    deadline = time.monotonic() + 0.5
    while time.monotonic() < deadline:
        m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.1)
        assert m is None or m.param_id != "NO_SUCH_PARAM"


def test_controller_apply_is_atomic_and_refused_when_staged_values_are_bad(
    start_sitl: StartSitl,
) -> None:
    conn = connect(start_sitl(speedup=5))
    rev0 = read_param(conn, "CTRL_REV").param_value
    # a lone imaginary part breaks the conjugate pair: each value is in range, the set is not
    assert set_param(conn, "ESO_P2_IM", 5.0).param_value == 5.0
    conn.mav.param_set_send(conn.target_system, conn.target_component, b"CTRL_REV", rev0 + 1,
                            mavlink.MAV_PARAM_TYPE_INT32)  # fmt: skip
    text = wait_for(conn, lambda m: m.get_type() == "STATUSTEXT" and "CTRL_REV" in m.text)
    assert "ESO_P" in text.text
    echo = wait_for(conn, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "CTRL_REV")
    assert echo.param_value == rev0  # the old controller stays
    set_param(conn, "ESO_P2_IM", 20.0)
    conn.mav.param_set_send(conn.target_system, conn.target_component, b"CTRL_REV", rev0 + 1,
                            mavlink.MAV_PARAM_TYPE_INT32)  # fmt: skip
    applied = wait_for(conn, lambda m: m.get_type() == "STATUSTEXT" and "applied" in m.text)
    echo = wait_for(conn, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "CTRL_REV")
    assert echo.param_value == rev0 + 1
    assert f"rev {int(rev0) + 1}" in applied.text


def test_parameters_persist_across_a_restart(start_sitl: StartSitl, tmp_path: Path) -> None:
    store = tmp_path / "vehicle.params"
    sitl = start_sitl(speedup=5, params_file=store)
    conn = connect(sitl)
    assert set_param(conn, "FS_OFFB_TO_MS", 250).param_value == 250
    assert "FS_OFFB_TO_MS 250" in store.read_text()
    sitl.restart()
    conn = connect(sitl)
    assert read_param(conn, "FS_OFFB_TO_MS").param_value == 250


def test_a_bad_params_file_is_refused_before_the_vehicle_starts(tmp_path: Path) -> None:
    store = tmp_path / "bad.params"
    store.write_text("MPC_N 500\n")
    sitl = SitlProcess(speedup=5, params_file=store, ready_timeout_s=20)
    with pytest.raises(Exception, match="MPC_N"):
        sitl.start()
    assert sitl.returncode == 1
