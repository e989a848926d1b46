"""Damage that once hung or crashed the readers: a chunk length running past the end of the
file (resynchronisation must be one linear scan) and a flipped bit in a top-level Metadata
record (a decoder error is damage to skip, not a traceback)."""

from __future__ import annotations

import io
import random
from pathlib import Path

import pytest

from coaxgcs.cli import main
from coaxgcs.recorder.repair import read_messages, repair, summarize
from replay import mcap_scan
from tests.replay.mcap_damage import chunks as _chunks
from tests.replay.mcap_fixtures import write_flight


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("linear") / "flight.mcap"
    write_flight(path, hold_s=6.0)
    return path


def test_a_chunk_length_running_past_the_end_loses_only_that_chunk(
    flight: Path, tmp_path: Path
) -> None:
    chunks = _chunks(flight)
    data = bytearray(flight.read_bytes())
    start = chunks[2][0]
    data[start + 1 + 5] ^= 0x01  # length += 2**40: far past the end of the file
    bad = tmp_path / "past.mcap"
    bad.write_bytes(bytes(data))
    scanner = mcap_scan.RecordScanner(io.BytesIO(bytes(data)), len(data))
    list(scanner)
    assert scanner.candidates_examined <= len(data)
    assert scanner.cut_at is None
    assert scanner.damage and scanner.damage[0].offset == start
    total = sum(c[3] for c in chunks)
    s = summarize(bad)
    assert s.message_count == total - chunks[2][3]
    assert main(["log", "info", str(bad)]) == 0
    report = repair(bad, tmp_path / "fixed.mcap")
    assert report.messages == total - chunks[2][3]
    assert sum(1 for _ in read_messages(bad)) == total - chunks[2][3]
    out = tmp_path / "figures"
    out.mkdir()
    assert main(["replay", str(bad), "--out", str(out), "--format", "png", "--json"]) == 0
    assert list(out.glob("*.png"))


def test_random_bytes_after_the_magic_are_scanned_in_linear_work(tmp_path: Path) -> None:
    rng = random.Random(7)
    # Many 0x06 bytes whose 'length' runs past the end: each once started a full rescan.
    body = bytes(rng.choice((6, 6, 6, rng.randrange(256))) for _ in range(64 * 1024))
    data = mcap_scan.MAGIC + body
    scanner = mcap_scan.RecordScanner(io.BytesIO(data), len(data))
    assert list(scanner) == []
    assert 0 < scanner.candidates_examined <= len(data)
    log = tmp_path / "junk.mcap"
    log.write_bytes(data)
    s = summarize(log)
    assert s.message_count == 0 and not s.intact


def _metadata_offset(path: Path) -> int:
    data = path.read_bytes()
    off = len(mcap_scan.MAGIC)
    while off + 9 <= len(data):
        op, length = mcap_scan.REC_HEAD.unpack_from(data, off)
        if op == mcap_scan.OP_METADATA:
            return off
        off += 9 + length
    raise AssertionError("no top-level Metadata record")


def test_a_flipped_bit_in_a_metadata_record_is_damage_not_a_traceback(
    flight: Path, tmp_path: Path
) -> None:
    data = bytearray(flight.read_bytes())
    at = _metadata_offset(flight)
    # The name's length field (first 4 body bytes): the decoder reads past the body.
    data[at + 9 + 2] ^= 0x40
    bad = tmp_path / "meta.mcap"
    bad.write_bytes(bytes(data))
    total = sum(c[3] for c in _chunks(flight))
    s = summarize(bad)
    assert s.message_count == total
    assert any(d.offset == at and "Metadata" in d.problem for d in s.damage)
    assert main(["log", "info", str(bad)]) == 0
    assert sum(1 for _ in read_messages(bad)) == total


def test_a_flipped_bit_in_a_metadata_string_is_damage_not_a_traceback(
    flight: Path, tmp_path: Path
) -> None:
    data = bytearray(flight.read_bytes())
    at = _metadata_offset(flight)
    data[at + 9 + 4] ^= 0x80  # first byte of the name: no longer UTF-8
    bad = tmp_path / "meta_utf8.mcap"
    bad.write_bytes(bytes(data))
    s = summarize(bad)
    assert any(d.offset == at and "Metadata" in d.problem for d in s.damage)
    assert s.message_count == sum(c[3] for c in _chunks(flight))
