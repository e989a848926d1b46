"""The reader sizes its columns from the file's Statistics record, and reads the same without."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coaxgcs.recorder import Recorder
from replay.mcap_reader import _expected_counts, read_mcap
from replay.schema import ATTITUDE, RATES


def _write(path: Path, n: int) -> None:
    with Recorder(path) as rec:
        for k in range(n):
            vt = 30.0 + k * 0.01
            rec.write(ATTITUDE.topic, k, {"vehicle_time_s": vt, "roll_rad": 0.001 * k,
                                          "pitch_rad": 0.0, "yaw_rad": 0.0})  # fmt: skip
            if k % 2 == 0:
                rec.write(RATES.topic, k, {"vehicle_time_s": vt, "p_rad_s": 0.5})


def test_counts_come_from_the_statistics_and_a_cut_file_has_none(tmp_path: Path) -> None:
    path = tmp_path / "full.mcap"
    _write(path, 3000)
    with path.open("rb") as f:
        counts = _expected_counts(f, path.stat().st_size)
        assert f.tell() == 8  # back after the magic, where the walk starts
    content = read_mcap(path)
    by_topic = {
        content.topics[t].name: len(content.topics[t]) for t in (ATTITUDE.topic, RATES.topic)
    }
    assert sorted(counts.values()) == sorted([3000, 1500])
    assert by_topic == {ATTITUDE.topic: 3000, RATES.topic: 1500}

    cut = tmp_path / "cut.mcap"
    data = path.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with cut.open("rb") as f:
        assert _expected_counts(f, cut.stat().st_size) == {}
    part = read_mcap(cut)
    assert part.truncated
    att = part.topics[ATTITUDE.topic]
    assert 0 < len(att) < 3000
    # what the cut file holds reads the same as the start of the full one
    np.testing.assert_array_equal(
        att.columns["roll_rad"], content.topics[ATTITUDE.topic].columns["roll_rad"][: len(att)]
    )
