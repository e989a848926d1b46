"""``log repair`` never destroys its input; CRCs are checked; reading resynchronises past damage.

Issue 13 items 1-3 and 10 (broken pipe), issue 10 item 10 (a file holding only the magic).
Every log here is written by the project's own recorder; damage is done to real bytes.
"""

from __future__ import annotations

import random
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

from coaxgcs.cli import main
from coaxgcs.errors import LogError
from coaxgcs.recorder.repair import repair, summarize
from tests.replay.mcap_damage import chunks as _chunks
from tests.replay.mcap_damage import silent_flip as _silent_flip
from tests.replay.mcap_fixtures import write_flight

MAGIC = b"\x89MCAP0\r\n"


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("damage") / "flight.mcap"
    write_flight(path, hold_s=6.0)
    return path


def _copy(src: Path, dst: Path, cut: int | None = None) -> Path:
    data = src.read_bytes()
    dst.write_bytes(data if cut is None else data[:cut])
    return dst


# ------------------------------------------------------------------ item 1: never destroy


@pytest.mark.parametrize("truncate", [False, True])
def test_repair_out_equal_to_input_is_refused_and_the_input_kept(
    flight: Path, tmp_path: Path, truncate: bool, capsys: pytest.CaptureFixture[str]
) -> None:
    size = flight.stat().st_size
    log = _copy(flight, tmp_path / "f.mcap", cut=size - 5000 if truncate else None)
    before = log.read_bytes()
    assert main(["log", "repair", str(log), "--out", str(log)]) == 2
    assert "--in-place" in capsys.readouterr().err
    assert log.read_bytes() == before
    # The same file through another name is the input too.
    assert main(["log", "repair", str(log), "--out", str(tmp_path / "." / "f.mcap")]) == 2
    assert log.read_bytes() == before


def test_in_place_keeps_a_backup_and_writes_a_valid_file(flight: Path, tmp_path: Path) -> None:
    log = _copy(flight, tmp_path / "f.mcap", cut=flight.stat().st_size - 5000)
    before = log.read_bytes()
    n = summarize(log).message_count
    assert main(["log", "repair", str(log), "--in-place"]) == 0
    assert (tmp_path / "f.mcap.bak").read_bytes() == before
    with log.open("rb") as fh:
        assert sum(1 for _ in make_reader(fh).iter_messages()) == n
    # A second in-place repair keeps the first backup.
    assert main(["log", "repair", str(log), "--in-place"]) == 0
    assert (tmp_path / "f.mcap.bak").read_bytes() == before
    assert (tmp_path / "f.mcap.bak.1").exists()


def test_repair_of_junk_leaves_no_output_behind(tmp_path: Path) -> None:
    junk = tmp_path / "junk.bin"
    junk.write_bytes(b"this is not a log" * 100)
    out = tmp_path / "x.mcap"
    with pytest.raises(LogError, match="not an MCAP"):
        repair(junk, out)
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["junk.bin"]  # no temporary left


def test_default_output_is_beside_the_input_never_over_it(flight: Path, tmp_path: Path) -> None:
    log = _copy(flight, tmp_path / "f.mcap")
    before = log.read_bytes()
    report = repair(log)
    assert report.output == tmp_path / "f.repaired.mcap" and log.read_bytes() == before


def test_magic_only_file_is_not_said_to_be_repairable(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "magic.mcap"
    log.write_bytes(MAGIC)
    assert main(["log", "info", str(log)]) == 0
    out = capsys.readouterr().out
    assert "repair" in out and "nothing to read or repair" in out and "fixes" not in out
    with pytest.raises(LogError, match="no readable MCAP records"):
        repair(log, tmp_path / "out.mcap")
    assert not (tmp_path / "out.mcap").exists()


# ------------------------------------------------------------------ item 2: CRCs


def test_a_flip_that_still_decompresses_is_caught_by_the_crc(
    flight: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "flipped.mcap"
    chunk_at, held = _silent_flip(flight, bad)
    total = summarize(flight).message_count
    s = summarize(bad)
    assert s.message_count == total - held
    assert not s.intact
    assert [b.offset for b in s.bad_chunks] == [chunk_at]
    assert "CRC mismatch" in s.bad_chunks[0].problem
    assert s.bad_chunks[0].messages == held > 0
    # log info names the chunk, its offset and what it held.
    assert main(["log", "info", str(bad)]) == 0
    out = capsys.readouterr().out
    assert "DAMAGED" in out and f"corrupt chunk at byte {chunk_at}" in out
    assert "/vehicle/attitude" in out.splitlines()[1]
    # repair drops it and says how many messages were lost.
    assert main(["log", "repair", str(bad), "--out", str(tmp_path / "r.mcap")]) == 0
    captured = capsys.readouterr()
    assert f"{held} messages lost" in captured.out
    assert f"corrupt chunk at byte {chunk_at}" in captured.err
    with (tmp_path / "r.mcap").open("rb") as fh:
        assert sum(1 for _ in make_reader(fh, validate_crcs=True).iter_messages()) == total - held


# ------------------------------------------------------------------ item 3: resynchronise


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_twenty_flipped_bytes_lose_only_the_damaged_chunks(
    flight: Path, tmp_path: Path, seed: int
) -> None:
    chunks = _chunks(flight)
    data = bytearray(flight.read_bytes())
    rng = random.Random(seed)
    data_end = chunks[-1][1]
    hit: set[int] = set()
    flips = rng.sample(range(len(MAGIC), data_end), 20)
    for k in flips:
        data[k] ^= 1 << rng.randrange(8)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    # A chunk is intact when none of its bytes (nor its record head) was touched.
    for start, end, _, _ in chunks:
        if any(start <= k < end for k in flips):
            hit.add(start)
    intact = sum(n for start, _, _, n in chunks if start not in hit)
    report = repair(bad, tmp_path / "out.mcap")
    assert report.messages >= intact, (report.messages, intact, report.bad_chunks)
    assert len(report.bad_chunks) <= len(hit)
    with (tmp_path / "out.mcap").open("rb") as fh:
        got = sum(1 for _ in make_reader(fh, validate_crcs=True).iter_messages())
    assert got == report.messages


def test_a_corrupt_chunk_length_is_skipped_and_reading_resumes(
    flight: Path, tmp_path: Path
) -> None:
    chunks = _chunks(flight)
    data = bytearray(flight.read_bytes())
    start = chunks[5][0]
    data[start + 3] ^= 0x10  # the record's length field: the naive walk lands in garbage
    bad = tmp_path / "len.mcap"
    bad.write_bytes(bytes(data))
    s = summarize(bad)
    total = sum(c[3] for c in chunks)
    assert s.message_count == total - chunks[5][3]
    assert s.damage and s.damage[0].offset == start


# ------------------------------------------------------------------ item 10: broken pipe


@pytest.mark.e2e
def test_log_info_into_a_closed_pipe_exits_quietly(flight: Path) -> None:
    proc = subprocess.run(
        f"{sys.executable} -m coaxgcs.cli log info --params {flight} | head -c 10",
        shell=True, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr, proc.stderr
