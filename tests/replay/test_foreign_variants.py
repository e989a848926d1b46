"""Foreign logs as autopilots really write them (issue 13 items 5 and 13): logger jitter is
not a drop; the field variants of older logs are read; a panel without data says so."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from replay import load
from tests.replay.foreign_fixtures import flight, write_ulog


def _subset(f: dict[str, np.ndarray], keep: np.ndarray) -> dict[str, np.ndarray]:
    return {k: v[keep] for k, v in f.items()}


def test_logger_jitter_is_not_counted_as_dropped_samples(tmp_path: Path) -> None:
    f = flight(rate_hz=100.0)
    n = f["t"].size
    # PX4's logger takes a topic as it is published: now and then one interval is doubled.
    keep = np.ones(n, bool)
    keep[::7] = False
    keep[0] = True
    write_ulog(tmp_path / "jitter.ulg", _subset(f, keep))
    log = load(tmp_path / "jitter.ulg")
    assert log.dropped_samples == 0
    # A real hole (0.5 s without samples) still counts, about 49 samples.
    hole = keep & ~((f["t"] > 23.0) & (f["t"] < 23.5))
    write_ulog(tmp_path / "hole.ulg", _subset(f, hole))
    assert 45 <= load(tmp_path / "hole.ulg").dropped_samples <= 52


def test_older_px4_rates_in_vehicle_attitude_are_read(tmp_path: Path) -> None:
    f = flight()
    write_ulog(tmp_path / "old.ulg", f, old_rates=True)
    log = load(tmp_path / "old.ulg")
    np.testing.assert_allclose(log.rate_rad_s[:, 0], f["rate"], atol=1e-6)
    assert not any("body rates" in w for w in log.warnings)


def _strip_rcou(src: Path, dst: Path) -> None:
    """The same DataFlash log without its RCOU messages (type 0x42 in the fixture)."""
    data = src.read_bytes()
    out = bytearray()
    k = 0
    sizes = {0x80: 89, 0x40: 3 + 8 + 24, 0x41: 3 + 8 + 24, 0x42: 3 + 8 + 28}
    while k < len(data):
        kind = data[k + 2]
        n = sizes[kind]
        if kind != 0x42:
            out += data[k : k + n]
        k += n
    dst.write_bytes(bytes(out))


def test_a_bin_without_rcou_warns_once_for_its_empty_panel(tmp_path: Path) -> None:
    from tests.replay.foreign_fixtures import write_dataflash

    write_dataflash(tmp_path / "full.bin", flight())
    _strip_rcou(tmp_path / "full.bin", tmp_path / "no_rcou.bin")
    log = load(tmp_path / "no_rcou.bin")
    panel = [w for w in log.warnings if "panel (c)" in w]
    assert len(panel) == 1 and "RCOU" in panel[0]
    assert not [w for w in load(tmp_path / "full.bin").warnings if "panel" in w]


def test_the_neutral_line_only_where_the_log_gives_it(tmp_path: Path) -> None:
    from replay.figures import figure9
    from tests.replay.foreign_fixtures import write_dataflash

    write_dataflash(tmp_path / "a.bin", flight())
    log = load(tmp_path / "a.bin")  # no PARM messages: the vehicle's neutral is unknown
    assert log.pwm_neutral_source is None
    legend = figure9(log).axes[2].get_legend()
    assert legend is not None
    labels = [t.get_text() for t in legend.get_texts()]
    assert not any(lb.startswith("neutral") for lb in labels)
