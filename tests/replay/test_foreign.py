"""A .tlog, a DataFlash .bin and a PX4 .ulg of the same flight load into the same columns."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from replay import FlightLog, load
from replay.errors import LogReadError
from replay.metrics import analyze
from tests.replay.foreign_fixtures import flight, write_dataflash, write_tlog, write_ulog

FLIGHT = flight()


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, FlightLog]:
    d = tmp_path_factory.mktemp("foreign")
    out = {}
    for ext, writer in ((".tlog", write_tlog), (".bin", write_dataflash), (".ulg", write_ulog)):
        p = d / f"flight{ext}"
        writer(p, FLIGHT)
        out[ext] = load(p)
    return out


@pytest.mark.parametrize("ext", [".tlog", ".bin", ".ulg"])
def test_same_columns_from_every_format(logs: dict[str, FlightLog], ext: str) -> None:
    log = logs[ext]
    assert log.source == {".tlog": "tlog", ".bin": "dataflash", ".ulg": "ulog"}[ext]
    assert len(log) == FLIGHT["t"].size
    np.testing.assert_allclose(log.t_s, FLIGHT["t"] - FLIGHT["t"][0], atol=1e-6)
    # float32 on the wire (and degrees in DataFlash): agree to float precision.
    np.testing.assert_allclose(log.angle_rad[:, 0], FLIGHT["roll"], atol=1e-6)
    np.testing.assert_allclose(log.rate_rad_s[:, 0], FLIGHT["rate"], atol=1e-6)
    np.testing.assert_allclose(log.pwm_us[:, 0], FLIGHT["pwm"], atol=1e-3)
    np.testing.assert_allclose(log.pwm_us[:, 1], 1540.0)
    steps_from, _ = log.step_reference("roll")
    np.testing.assert_allclose(steps_from, FLIGHT["ref"], atol=1e-6)
    assert log.rate_hz == pytest.approx(50.0)


def test_the_ground_reference_is_put_on_the_vehicle_clock(logs: dict[str, FlightLog]) -> None:
    log = logs[".tlog"]
    # SET_ATTITUDE_TARGET is the reference; ATTITUDE_TARGET the vehicle's target.
    np.testing.assert_allclose(log.reference_rad[:, 0], FLIGHT["ref"], atol=1e-6)
    np.testing.assert_allclose(log.target_rad[:, 0], FLIGHT["ref"], atol=1e-6)
    assert log.step_reference("roll")[1] == "reference"
    assert logs[".bin"].step_reference("roll")[1] == "attitude target"


@pytest.mark.parametrize("ext", [".tlog", ".bin", ".ulg"])
def test_same_steps_and_metrics_from_every_format(logs: dict[str, FlightLog], ext: str) -> None:
    ms = analyze(logs[ext], "roll")
    assert [round(m.step.size_rad, 5) for m in ms] == [0.1, -0.2, 0.3]
    analytic = 100 * math.exp(-math.pi * 0.5 / math.sqrt(0.75))
    for m in ms:
        assert m.reason is None
        assert m.values["overshoot_pct"] == pytest.approx(analytic, abs=0.5)
    mcap_like = analyze(logs[".ulg"], "roll")
    for a, b in zip(ms, mcap_like, strict=True):
        assert a.values["rise_time_s"] == pytest.approx(b.values["rise_time_s"], abs=1e-5)


def test_a_path_with_bin_in_it_is_read_never_executed(tmp_path: Path) -> None:
    # mavutil.mavlink_connection would run a file under a /bin/ folder as a program.
    folder = tmp_path / "bin"
    folder.mkdir()
    trap = folder / "flight.tlog"
    marker = tmp_path / "executed"
    trap.write_text(f"#!/bin/sh\ntouch {marker}\n")
    trap.chmod(0o755)
    with pytest.raises(LogReadError, match="no ATTITUDE messages"):
        load(trap)
    assert not marker.exists()


def test_garbage_is_refused_with_the_file_named(tmp_path: Path) -> None:
    for name in ("x.bin", "x.ulg"):
        p = tmp_path / name
        p.write_bytes(b"\x00garbage" * 10)
        with pytest.raises(LogReadError, match=name):
            load(p)
