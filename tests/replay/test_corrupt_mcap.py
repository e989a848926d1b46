"""Replay of damaged MCAP logs: corrupt chunks are named, skipped, and never change the data.

Issue 13 items 2 and 3 on the replay side: a CRC mismatch warns and skips the chunk (the other
samples are exactly those recorded); 20 flipped bytes give warnings, not a traceback.
"""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest

from coaxgcs.cli import main
from replay import load
from tests.replay.mcap_damage import chunks, silent_flip
from tests.replay.mcap_fixtures import write_flight


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("corrupt") / "flight.mcap"
    write_flight(path, hold_s=6.0)
    return path


def test_crc_mismatch_warns_skips_the_chunk_and_keeps_the_rest_exact(
    flight: Path, tmp_path: Path
) -> None:
    bad = tmp_path / "flipped.mcap"
    chunk_at, _ = silent_flip(flight, bad)
    good, damaged = load(flight), load(bad)
    named = [w for w in damaged.warnings if f"corrupt chunk at byte {chunk_at}" in w]
    assert len(named) == 1 and "CRC mismatch" in named[0] and "/vehicle/attitude" in named[0]
    assert 0 < len(damaged) < len(good)
    # Every sample that was read is exactly the recorded one (nothing silently changed).
    keep = np.isin(good.t_s, damaged.t_s)
    assert int(keep.sum()) == len(damaged)
    np.testing.assert_array_equal(damaged.angle_rad, good.angle_rad[keep])


@pytest.mark.parametrize("seed", [4, 5])
def test_twenty_flipped_bytes_give_warnings_not_a_traceback(
    flight: Path, tmp_path: Path, seed: int, capsys: pytest.CaptureFixture[str]
) -> None:
    data = bytearray(flight.read_bytes())
    rng = random.Random(seed)
    end = chunks(flight)[-1][1]
    for k in rng.sample(range(8, end), 20):
        data[k] ^= 1 << rng.randrange(8)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    log = load(bad)
    assert any("corrupt chunk" in w for w in log.warnings)
    assert len(log) > 0.6 * len(load(flight))
    code = main(["replay", str(bad), "--out", str(tmp_path), "--format", "png", "--json"])
    captured = capsys.readouterr()
    assert code == 0 and "corrupt chunk" in captured.err


def test_a_changed_message_index_cannot_move_samples(flight: Path, tmp_path: Path) -> None:
    """Message indexes are outside the chunks' CRC: a flipped log time in one must not reach
    the data (the records' own headers are read instead) and the data CRC says so."""
    _, end, _, _ = chunks(flight)[4]
    data = bytearray(flight.read_bytes())
    # The first index record after the chunk: opcode, length, channel id, entries length,
    # then (log_time, offset) pairs; flip the top byte of the first entry's log time.
    assert data[end] == 0x07
    data[end + 9 + 2 + 4 + 7] ^= 0x01
    bad = tmp_path / "index.mcap"
    bad.write_bytes(bytes(data))
    good, damaged = load(flight), load(bad)
    assert damaged.streams.keys() == good.streams.keys()
    for name, stream in good.streams.items():
        np.testing.assert_array_equal(damaged.streams[name].t_s, stream.t_s, err_msg=name)
    np.testing.assert_array_equal(damaged.angle_rad, good.angle_rad)
    assert any("data section CRC mismatch" in w for w in damaged.warnings)


def test_channels_defined_in_a_corrupt_chunk_come_from_the_summary(
    flight: Path, tmp_path: Path
) -> None:
    """The first chunk holds the channel definitions: with it corrupt, every later message
    would be on an unknown channel; the file's summary repeats the definitions."""
    first = chunks(flight)[0]
    data = bytearray(flight.read_bytes())
    for k in range(first[2] + 10, first[2] + 40):
        data[k] ^= 0xFF
    bad = tmp_path / "first.mcap"
    bad.write_bytes(bytes(data))
    good, damaged = load(flight), load(bad)
    assert any(f"corrupt chunk at byte {first[0]}" in w for w in damaged.warnings)
    assert not any("undefined channel" in w for w in damaged.warnings)
    # Only the first chunk's attitude samples are lost (it holds under half a second).
    assert 0 < len(good) - len(damaged) <= 50
