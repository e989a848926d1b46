"""Trim an ArduPilot DataFlash log (``.BIN``) to what replay reads, over a time window.

    .venv/bin/python tests/data/ardupilot/trim_dataflash.py IN.BIN OUT.BIN START_S END_S

Keeps every format and unit record (FMT, FMTU, UNIT, MULT), every parameter (PARM), mode
change (MODE) and text (MSG), and the attitude, rate and servo records (ATT, ANG, RATE, RCOU)
whose time falls within ``[START_S, END_S]`` of the log's clock: their first field, ``TimeUS``
(µs, ArduPilot 3.3 and later) or ``TimeMS`` (ms, older logs); a record with neither is kept.
The records are copied byte for byte: the result is a valid DataFlash log that pymavlink's
DFReader reads.
"""

from __future__ import annotations

import struct
import sys
from pathlib import Path

HEAD = b"\xa3\x95"
FMT_ID = 128
FMT_LEN = 89
ALWAYS = {"FMT", "FMTU", "UNIT", "MULT", "PARM", "MODE", "MSG"}
WINDOWED = {"ATT", "ANG", "RATE", "RCOU"}
#: The leading time field of a record: its name, struct code and seconds per count.
TIME_FIELDS = {"TimeUS": ("<Q", 1e-6), "TimeMS": ("<I", 1e-3)}


def trim(data: bytes, start_s: float, end_s: float) -> bytes:
    """The records of ``data`` kept (module docstring), in their order."""
    lengths = {FMT_ID: FMT_LEN}
    names = {FMT_ID: "FMT"}
    clocks: dict[int, tuple[str, float]] = {}
    out = bytearray()
    i = 0
    while i + 3 <= len(data):
        if data[i : i + 2] != HEAD:
            i += 1  # a torn record: resynchronise on the next header
            continue
        mtype = data[i + 2]
        n = lengths.get(mtype)
        if n is None or i + n > len(data):
            i += 1
            continue
        rec = data[i : i + n]
        if mtype == FMT_ID:
            ftype, flen = rec[3], rec[4]
            lengths[ftype] = flen
            names[ftype] = rec[5:9].rstrip(b"\0").decode("ascii", "replace")
            first = rec[25:89].rstrip(b"\0").decode("ascii", "replace").split(",")[0]
            if first in TIME_FIELDS:
                clocks[ftype] = TIME_FIELDS[first]
        name = names.get(mtype, "")
        keep = name in ALWAYS
        if name in WINDOWED:
            clock = clocks.get(mtype)
            if clock is None:
                keep = True
            else:
                (count,) = struct.unpack_from(clock[0], rec, 3)
                keep = start_s <= count * clock[1] <= end_s
        if keep:
            out += rec
        i += n
    return bytes(out)


def main(argv: list[str]) -> int:
    if len(argv) != 4:
        print(__doc__, file=sys.stderr)
        return 2
    src, dst, start, end = Path(argv[0]), Path(argv[1]), float(argv[2]), float(argv[3])
    dst.write_bytes(trim(src.read_bytes(), start, end))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
