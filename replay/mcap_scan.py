"""The top-level records of an MCAP file, read past damage, and the checks of a chunk's content.

A flipped byte can corrupt a chunk's compressed records (caught by its CRC or by the
decompressor) or a record's length (after which a naive reader walks into garbage and stops).
:class:`RecordScanner` accepts a record only when it is plausible: a known opcode, a length that
fits the file and, for the records whose layout allows it (Chunk, Message Index, Data End,
Footer), a body whose own length fields agree with the record's. When a record fails, the
scanner notes the damaged byte range and resynchronises at the next plausible Chunk (or Data
End) record, so every intact chunk after the damage is still read. :func:`open_chunk`
decompresses a chunk and checks its CRC; the scanner checks the data section's CRC.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, BinaryIO

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_METADATA, OP_DATA_END = 7, 8, 0x0C, 0x0F
KNOWN_OPS = frozenset(range(0x01, 0x11))
COMPRESSIONS = ("", "zstd", "lz4")
REC_HEAD = struct.Struct("<BQ")
# Chunk record body: start, end, uncompressed size, uncompressed crc, compression length.
CHUNK_HEAD = struct.Struct("<QQQII")
BLOCK_BYTES = 8 << 20
_DATA_END_HEAD = REC_HEAD.pack(0x0F, 4)
#: A chunk's uncompressed size above this is taken as a corrupt length (the recorder's are KB).
MAX_CHUNK_BYTES = 1 << 31
_RUNS_PAST = "runs past the end"
#: Records up to this length are read whole before their head is judged (one window look-up).
PROBE_WHOLE = 1 << 20


@dataclass(frozen=True)
class Damage:
    """Bytes ``[offset, end)`` of the file that held no readable record."""

    offset: int
    end: int
    problem: str

    def describe(self) -> str:
        """One line: where, how many bytes, why."""
        return f"bytes {self.offset}..{self.end} ({self.end - self.offset} B) unreadable: " + (
            self.problem
        )


@dataclass(frozen=True)
class ChunkHead:
    """The fields of a Chunk record's body before its records."""

    start_ns: int
    end_ns: int
    uncompressed_size: int
    uncompressed_crc: int
    compression: str
    records_at: int  # offset of the compressed records in the body
    records_length: int


def chunk_head(body: bytes | memoryview) -> ChunkHead | None:
    """A Chunk body's header, or None when its fields disagree with its length (corrupt)."""
    n = len(body)
    if n < CHUNK_HEAD.size + 8:
        return None
    start, end, usize, crc, clen = CHUNK_HEAD.unpack_from(body, 0)
    if clen > 8 or n < CHUNK_HEAD.size + clen + 8:
        return None
    pos = CHUNK_HEAD.size
    try:
        compression = bytes(body[pos : pos + clen]).decode("ascii")
    except UnicodeDecodeError:
        return None
    pos += clen
    (rlen,) = struct.unpack_from("<Q", body, pos)
    pos += 8
    if compression not in COMPRESSIONS or pos + rlen != n or start > end:
        return None
    if usize > MAX_CHUNK_BYTES or (compression == "" and usize != rlen):
        return None
    return ChunkHead(start, end, usize, crc, compression, pos, rlen)


def _plausible_head(op: int, length: int, head: bytes | memoryview) -> bool:
    """What can be judged of a record from its opcode, length and first body bytes."""
    if op not in KNOWN_OPS:
        return False
    if op == OP_DATA_END:
        return length == 4
    if op == OP_FOOTER:
        return length == 20
    if op == OP_MESSAGE_INDEX:
        if length < 6 or len(head) < 6:
            return False
        (entries_len,) = struct.unpack_from("<I", head, 2)
        return entries_len == length - 6 and entries_len % 16 == 0
    return True


class ChunkError(Exception):
    """A chunk that cannot be trusted: the message says why (CRC, size, decompression)."""


class Decompressor:
    """One zstd context for a whole file (making one per chunk costs more than the chunk)."""

    def __init__(self) -> None:
        self.zstd: Any = None

    def __call__(self, compression: str, data: bytes | memoryview, size: int) -> bytes:
        """The records of a chunk; raises :class:`ChunkError` when they cannot be had."""
        if compression == "":
            return bytes(data)
        try:
            if compression == "zstd":
                if self.zstd is None:
                    import zstandard

                    self.zstd = zstandard.ZstdDecompressor()
                return bytes(self.zstd.decompress(data, max_output_size=size))
            if compression == "lz4":
                import lz4.frame  # type: ignore[import-untyped]

                return bytes(lz4.frame.decompress(bytes(data)))
        except Exception as exc:  # zstandard.ZstdError, lz4's RuntimeError: a corrupt stream
            raise ChunkError(f"does not decompress ({type(exc).__name__}: {exc})") from None
        raise ChunkError(f"unsupported compression {compression!r}")


def check_records(head: ChunkHead, records: bytes | memoryview) -> None:
    """Raise :class:`ChunkError` unless ``records`` are what the chunk's header promised."""
    if len(records) != head.uncompressed_size:
        raise ChunkError(
            f"decompressed to {len(records)} bytes, its header says {head.uncompressed_size}"
        )
    if head.uncompressed_crc != 0:
        crc = zlib.crc32(records)
        if crc != head.uncompressed_crc:
            raise ChunkError(
                f"CRC mismatch (computed {crc:08x}, stored {head.uncompressed_crc:08x})"
            )


def open_chunk(body: bytes | memoryview, decompress: Decompressor | None = None) -> bytes:
    """The checked, uncompressed records of a Chunk body; raises :class:`ChunkError`."""
    head = chunk_head(body)
    if head is None:
        raise ChunkError("its header fields disagree with its length")
    data = body[head.records_at : head.records_at + head.records_length]
    records = (decompress or Decompressor())(head.compression, data, head.uncompressed_size)
    check_records(head, records)
    return records


def walk_records(buf: bytes | memoryview) -> Iterator[tuple[int, int, int]]:
    """``(opcode, body_start, body_end)`` of each complete record in ``buf`` (a chunk's)."""
    off, size = 0, len(buf)
    while off + 9 <= size:
        op, length = REC_HEAD.unpack_from(buf, off)
        end = off + 9 + length
        if end > size:
            return
        yield op, off + 9, end
        off = end


class RecordScanner:
    """Every plausible top-level record after the magic, in file order, past damage.

    Iterating yields ``(opcode, body, offset)`` (``body`` a memoryview of the record's body,
    ``offset`` the record's position in the file). Afterwards ``damage`` lists the skipped
    byte ranges, ``cut_at`` is where an incomplete last record starts (None when the file
    ends on a record boundary), and ``footer`` is True when the Footer record was read.
    """

    def __init__(self, f: BinaryIO, size: int, start: int = len(MAGIC)) -> None:
        self.f = f
        self.size = size
        self.start = start
        self.buf = b""
        self.view = memoryview(self.buf)
        self.buf_len = 0
        self.base = start
        self.damage: list[Damage] = []
        self.cut_at: int | None = None
        self.footer = False
        #: Why the data section's CRC does not match (None when it does or none is stored).
        self.data_crc_problem: str | None = None
        self._crc = zlib.crc32(MAGIC) if start == len(MAGIC) else None
        #: Offsets checked as a possible resynchronisation point (linear in the file size).
        self.candidates_examined = 0
        #: The header of the last Chunk record yielded (valid while the caller holds it).
        self.last_chunk: ChunkHead | None = None

    def _get(self, off: int, n: int) -> memoryview | None:
        """Bytes ``[off, off + n)`` of the file, or None past its end."""
        rel = off - self.base
        if rel >= 0 and rel + n <= self.buf_len:
            return self.view[rel : rel + n]
        if off + n > self.size:
            return None
        keep = self.buf[rel:] if 0 <= rel < self.buf_len else b""
        self.f.seek(off + len(keep))
        self.buf = keep + self.f.read(max(BLOCK_BYTES, n - len(keep)))
        self.view = memoryview(self.buf)
        self.buf_len = len(self.buf)
        self.base = off
        return self.view[0:n]

    def _record_at(self, off: int) -> tuple[int, memoryview] | str:
        """``(opcode, record)`` of a plausible record at ``off`` (``record`` its bytes, head
        included), or why there is none (``"cut"`` when the file ends inside it)."""
        head = self._get(off, 9)
        if head is None:
            return "cut"
        op, length = REC_HEAD.unpack_from(head, 0)
        if op not in KNOWN_OPS:
            return f"unknown opcode 0x{op:02x}"
        end = off + 9 + length
        if end > self.size:
            # A cut file, or a corrupt length field: only the caller, which scans on once,
            # can tell (judging it here by scanning on would rescan for every such byte).
            return f"length {length} {_RUNS_PAST}"
        # A plausible length is read whole at once; a huge one is judged on its first bytes.
        probe = self._get(off, 9 + length if length <= PROBE_WHOLE else 73)
        assert probe is not None  # it fits: checked above
        if not _plausible_head(op, length, probe[9:73]):
            return f"opcode 0x{op:02x} with implausible length {length}"
        record = probe if length <= PROBE_WHOLE else self._get(off, 9 + length)
        assert record is not None
        if op == OP_CHUNK:
            chunk = chunk_head(record[9:])
            if chunk is None:
                return "chunk whose header fields disagree with its length"
            self.last_chunk = chunk
        return op, record

    def _resync(self, off: int) -> int | None:
        """The offset of the next plausible Chunk or Data End record at or after ``off``."""
        pos = off
        while pos + 9 <= self.size:
            view = self._get(pos, min(BLOCK_BYTES, self.size - pos))
            if view is None:
                return None
            hay = bytes(view)  # a copy: checking a candidate may move the read window
            k = 0
            while k < len(hay):
                hits = [h for h in (hay.find(b"\x06", k), hay.find(_DATA_END_HEAD, k)) if h >= 0]
                if not hits:
                    break
                c = min(hits)
                if self._candidate(pos + c):
                    return pos + c
                k = c + 1
            if pos + len(hay) >= self.size:
                return None
            pos += len(hay) - 8  # overlap: a record head may straddle two windows
        return None

    def _candidate(self, off: int) -> bool:
        """True when a plausible Chunk or Data End record starts at ``off``.

        Never scans on: a candidate whose length runs past the end is simply not one, so
        finding the next record is one linear pass over the file.
        """
        self.candidates_examined += 1
        got = self._record_at(off)
        if not isinstance(got, tuple):
            return False
        op, _ = got
        if op == OP_DATA_END:
            nxt = self._get(off + 13, 1)
            return nxt is None or nxt[0] in KNOWN_OPS
        return True

    def __iter__(self) -> Iterator[tuple[int, memoryview, int]]:
        off = self.start
        while off < self.size:
            got = self._record_at(off)
            if isinstance(got, str):
                nxt = None if got == "cut" else self._resync(off + 1)
                if nxt is None and (got == "cut" or got.endswith(_RUNS_PAST)):
                    # Nothing plausible after a record running past the end: the file was cut.
                    self.cut_at = off
                    return
                end = nxt if nxt is not None else self.size
                self.damage.append(Damage(off, end, got))
                self._crc = None  # the data section is damaged: its CRC can only disagree
                if nxt is None:
                    return
                off = nxt
                continue
            op, record = got
            body = record[9:]
            if op == OP_DATA_END:
                self._check_data_crc(body)
            elif self._crc is not None:
                self._crc = zlib.crc32(record, self._crc)
            yield op, body, off
            off += len(record)
            if op == OP_FOOTER:
                self.footer = True
                return

    def _check_data_crc(self, body: memoryview) -> None:
        (stored,) = struct.unpack_from("<I", body, 0)
        if stored != 0 and self._crc is not None and stored != self._crc:
            self.data_crc_problem = (
                f"data section CRC mismatch (computed {self._crc:08x}, stored {stored:08x})"
            )
        self._crc = None
