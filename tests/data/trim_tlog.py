"""Keep the start of a MAVLink telemetry log (``.tlog``): its first END_S seconds.

    .venv/bin/python tests/data/trim_tlog.py IN.tlog OUT.tlog END_S

A ``.tlog`` is a run of records, each an 8-byte timestamp (µs, the ground's receive clock)
followed by one MAVLink frame; its start is a valid log. The cut is made just after the last
message pymavlink reads within END_S seconds of the first one's timestamp, so the kept bytes
are the original's first bytes, unchanged (damaged frames included).
"""

from __future__ import annotations

import sys
from pathlib import Path

from pymavlink import mavutil


def cut_offset(path: Path, end_s: float) -> int:
    """Bytes of ``path`` up to the end of the last message within ``end_s`` of the first."""
    mlog = mavutil.mavlogfile(str(path), robust_parsing=True)
    first = None
    cut = 0
    try:
        while (m := mlog.recv_msg()) is not None:
            ts = getattr(m, "_timestamp", None)
            if m.get_type() == "BAD_DATA" or ts is None:
                continue
            first = ts if first is None else first
            if ts - first > end_s:
                break
            cut = mlog.f.tell()
    finally:
        mlog.close()
    return cut


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    src, dst, end_s = Path(argv[0]), Path(argv[1]), float(argv[2])
    dst.write_bytes(src.read_bytes()[: cut_offset(src, end_s)])
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
