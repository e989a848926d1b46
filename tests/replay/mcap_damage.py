"""Damage done to real MCAP bytes for the corruption tests: where the chunks are, and a bit
flip that still decompresses (the corruption only a CRC catches)."""

from __future__ import annotations

from pathlib import Path

from mcap.reader import make_reader


def chunks(path: Path) -> list[tuple[int, int, int, int]]:
    """(record offset, record end, compressed data offset, messages) of every chunk, from
    the file's summary (chunk indexes) and the message indexes that follow each chunk."""
    out = []
    with path.open("rb") as fh:
        summary = make_reader(fh).get_summary()
        assert summary is not None
        for ci in summary.chunk_indexes:
            data_at = ci.chunk_start_offset + 9 + 32 + len(ci.compression) + 8
            end = ci.chunk_start_offset + ci.chunk_length
            assert end - data_at == ci.compressed_size
            fh.seek(end)
            index_bytes = fh.read(ci.message_index_length)
            n = pos = 0
            while pos + 9 <= len(index_bytes):
                length = int.from_bytes(index_bytes[pos + 1 : pos + 9], "little")
                n += (length - 6) // 16
                pos += 9 + length
            out.append((ci.chunk_start_offset, end, data_at, n))
    return out


def silent_flip(path: Path, out: Path) -> tuple[int, int]:
    """Flip one bit inside a chunk's compressed records so that it still decompresses, to the
    same size, but to other bytes (the corruption only a CRC catches). Returns (offset of that
    chunk, messages it holds)."""
    import zstandard

    data = bytearray(path.read_bytes())
    dctx = zstandard.ZstdDecompressor()
    for start, end, data_at, n in chunks(path)[3:]:
        original = dctx.decompress(bytes(data[data_at:end]))
        for k in range(data_at + 20, end - 4):
            data[k] ^= 0x04
            try:
                changed = dctx.decompress(bytes(data[data_at:end]), max_output_size=1 << 22)
            except zstandard.ZstdError:
                changed = b""
            if len(changed) == len(original) and changed != original:
                out.write_bytes(bytes(data))
                return start, n
            data[k] ^= 0x04
    raise AssertionError("no silent flip found")
