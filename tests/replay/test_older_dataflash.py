"""Older ArduPilot DataFlash layouts (issue 13 item 5): a real APM:Copter V3.3-dev log whose
records are dated by ``TimeMS`` (ms) instead of ``TimeUS`` and whose servo outputs are
``RCOU.Ch1..Ch4`` instead of ``C1..C14``, read with its true duration, rate and panels.

The log is ``log171.bin`` of dronekit/dronekit-la-testdata (CC BY-SA 3.0), a Pixhawk flown in
LOITER and ACRO, trimmed to what replay reads (``tests/data/README.md``). The expected
counts and times come from pymavlink's own DataFlash reader on the same file.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from replay import FlightLog, load
from replay.foreign_info import describe
from replay.mavlink import DFReader

LOG171 = Path(__file__).resolve().parents[1] / "data" / "dronekit-la-testdata_log171.bin"


def _pymavlink(path: Path) -> dict[str, list[dict[str, float]]]:
    """ATT and RCOU as pymavlink reads them (the reference this reader must agree with)."""
    d = DFReader.DFReader_binary(str(path), zero_time_base=False)
    got: dict[str, list[dict[str, float]]] = {"ATT": [], "RCOU": [], "RATE": []}
    while (m := d.recv_match(type=list(got))) is not None:
        got[m.get_type()].append(m.to_dict())
    return got


def _latest(records: list[dict[str, float]], field: str, at_s: np.ndarray) -> np.ndarray:
    """Each of ``at_s``'s latest ``field`` value at or before it (NaN before the first)."""
    t = np.array([r["TimeMS"] for r in records]) / 1000.0
    v = np.array([r[field] for r in records], dtype=float)
    i = np.searchsorted(t, at_s, side="right") - 1
    return np.where(i >= 0, v[np.maximum(i, 0)], np.nan)


@pytest.fixture(scope="module")
def log() -> FlightLog:
    return load(LOG171)


@pytest.fixture(scope="module")
def reference() -> dict[str, list[dict[str, float]]]:
    return _pymavlink(LOG171)


def test_the_kept_copy_is_small_and_in_the_old_layout() -> None:
    assert LOG171.stat().st_size < 1_000_000
    d = DFReader.DFReader_binary(str(LOG171), zero_time_base=False)
    assert d.formats[d.name_to_id["ATT"]].columns[0] == "TimeMS"
    assert d.formats[d.name_to_id["RCOU"]].columns[:2] == ["TimeMS", "Ch1"]


def test_timems_gives_the_true_duration_and_rate(
    log: FlightLog, reference: dict[str, list[dict[str, float]]]
) -> None:
    att = reference["ATT"]
    assert len(log) == len(att) == 2383
    span = (att[-1]["TimeMS"] - att[0]["TimeMS"]) / 1000.0
    assert log.duration_s == pytest.approx(span, abs=1e-9)  # 242.503 s
    assert log.rate_hz == pytest.approx(10.0, rel=0.02)  # ArduCopter 3.3 logs ATT at 10 Hz
    np.testing.assert_allclose(np.degrees(log.angle_rad[:, 0]), [a["Roll"] for a in att], atol=1e-9)
    np.testing.assert_allclose(
        np.degrees(log.target_rad[:, 0]), [a["DesRoll"] for a in att], atol=1e-9
    )


def test_every_panel_has_its_data_without_a_warning(
    log: FlightLog, reference: dict[str, list[dict[str, float]]]
) -> None:
    assert not [w for w in log.warnings if "panel" in w], log.warnings
    att_t = np.array([a["TimeMS"] for a in reference["ATT"]]) / 1000.0
    # Panel (b): RATE.R held onto the ATT times (the latest at or before each: RATE is logged
    # in the same loop, now and then 1 ms after its ATT). ArduCopter 3.3 logs it in
    # centidegrees/s (gyro x AC_ATTITUDE_CONTROL_DEGX100) and the log has no FMTU to say so.
    rate = _latest(reference["RATE"], "R", att_t) / 100.0
    assert np.isfinite(log.rate_rad_s[:, 0]).sum() == np.isfinite(rate).sum() > 2300
    np.testing.assert_allclose(np.degrees(log.rate_rad_s[:, 0]), rate, rtol=1e-6)
    units = [w for w in log.warnings if "centidegrees/s" in w]
    assert len(units) == 1 and "divided by 100" in units[0]
    # Deg/s now agrees with the rate of change of the logged roll (while it is not flipping).
    steady = log.t_s < 215.0
    slope = np.gradient(np.degrees(log.angle_rad[:, 0]), log.t_s)
    fin = steady & np.isfinite(slope) & np.isfinite(rate)
    gain = np.sum(rate[fin] * slope[fin]) / np.sum(slope[fin] ** 2)
    assert 0.5 < gain < 2.0
    # Panel (c): RCOU.Ch1 held onto the ATT times likewise.
    assert np.isfinite(log.pwm_us[:, 0]).all()
    np.testing.assert_array_equal(log.pwm_us[:, 0], _latest(reference["RCOU"], "Ch1", att_t))
    assert log.streams["RCOU"].t_s.size == len(reference["RCOU"]) == 11916


def test_log_info_dates_timems_records_too() -> None:
    s = describe(LOG171)
    assert s.messages["ATT"].count == 2383
    assert s.messages["ATT"].rate_hz == pytest.approx(9.8, abs=0.1)  # 2382 in 242.5 s
    assert s.messages["RCOU"].rate_hz == pytest.approx(49.1, abs=0.2)
    assert math.isfinite(s.duration_s) and 242.0 < s.duration_s < 243.0


def test_copter_31_layout_without_att_times_and_chan_servos(tmp_path: Path) -> None:
    from tests.replay.foreign_fixtures import flight, write_dataflash_copter31

    f = flight()
    write_dataflash_copter31(tmp_path / "old.bin", f)
    log = load(tmp_path / "old.bin")
    # Each ATT is dated by the RCOU (TimeMS) just before it: the flight's own times.
    assert len(log) == f["t"].size
    np.testing.assert_allclose(log.t_s, f["t"] - f["t"][0], atol=1e-6)
    # Centidegrees in int16: 0.01° resolution.
    np.testing.assert_allclose(log.angle_rad[:, 0], f["roll"], atol=math.radians(0.006))
    np.testing.assert_allclose(log.target_rad[:, 0], f["ref"], atol=math.radians(0.006))
    np.testing.assert_array_equal(log.pwm_us[:, 0], f["pwm"])
    clock = [w for w in log.warnings if "pymavlink's clock" in w]
    assert len(clock) == 1 and "0 before any left out" in clock[0]
    assert [w for w in log.warnings if "panel" in w] == [  # a 3.1 log has no RATE record
        f"{tmp_path / 'old.bin'}: no body rates in this log (panel (b) will be empty); "
        "looked for RATE.R/P/Y"
    ]
