"""The console's start as the operator sees it: time to the first paint (the splash), to the
flight screen and to the link being up, in a real pseudo-terminal at 80x24.

Each run starts the console with the built-in SITL in a pty, reads what it draws and notes
when the splash's title, the flight screen's vehicle panel and ``link UP`` first appear (times
from the process's start, so Python's own start and every import count), then quits with
``q``. Two ways to start it:

- ``cli``: ``python -m coaxgcs.cli tui`` as shipped (``commands/tui.py``);
- ``launch``: :func:`coaxgcs.ui.launch.run_console`, which draws the splash before it loads
  the configuration and the engine's modules.

Prints the medians per way and the load average; the last line is JSON::

    {"cli": {"first_paint_ms": ..., "flight_ms": ..., "link_up_ms": ...}, "launch": {...},
     "runs": N, "load": "..."}

Target (issue 14 item 1): first paint within 1 s. Usage:
``python benchmarks/tui_first_paint.py [--runs 5] [--ways cli,launch]``
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import json
import os
import pty
import re
import select
import signal
import statistics
import struct
import sys
import tempfile
import termios
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ESCAPE = re.compile(
    rb"\x1b(\[[0-9;?<>=]*[ -/]*[@-~]|\][^\x07\x1b]*(\x07|\x1b\\)|[PX^_][^\x1b]*\x1b\\|.)"
)
MARKS = {
    "first_paint_ms": b"coaxgcs flight-test console",
    "flight_ms": b"VEHICLE",
    "link_up_ms": b"link UP",
}
LAUNCH = (
    "import argparse, sys; from pathlib import Path; from coaxgcs.ui.launch import run_console; "
    "sys.exit(run_console(argparse.Namespace(connect=None, card=None, signing_key=None, "
    "log_dir=Path(sys.argv[1]), rate=100.0)))"
)


def command(way: str, log_dir: str) -> list[str]:
    """The command line of one way to start the console."""
    if way == "cli":
        return [sys.executable, "-m", "coaxgcs.cli", "tui", "--log-dir", log_dir]
    return [sys.executable, "-c", LAUNCH, log_dir]


def one_run(way: str, timeout_s: float = 60.0) -> dict[str, float]:
    """Start the console in an 80x24 pty; ms from the start to each mark."""
    with tempfile.TemporaryDirectory() as tmp:
        argv = command(way, tmp)
        env = {**os.environ, "TERM": "xterm-256color", "COLUMNS": "80", "LINES": "24"}
        started = time.monotonic()
        pid, fd = pty.fork()
        if pid == 0:  # the child: the console
            os.chdir(REPO)
            os.execve(argv[0], argv, env)
        fcntl.ioctl(fd, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))
        seen: dict[str, float] = {}
        screen = b""
        deadline = started + timeout_s
        try:
            while len(seen) < len(MARKS) and time.monotonic() < deadline:
                ready, _, _ = select.select([fd], [], [], 0.05)
                if not ready:
                    continue
                try:
                    chunk = os.read(fd, 65536)
                except OSError:
                    break
                now = time.monotonic()
                screen = (screen + ESCAPE.sub(b"", chunk))[-20000:]
                for name, mark in MARKS.items():
                    if name not in seen and mark in screen:
                        seen[name] = 1000.0 * (now - started)
            os.write(fd, b"q")
            end = time.monotonic() + 20.0
            while time.monotonic() < end:
                done, _status = os.waitpid(pid, os.WNOHANG)
                if done:
                    break
                if select.select([fd], [], [], 0.1)[0]:
                    with contextlib.suppress(OSError):
                        os.read(fd, 65536)
            else:
                os.kill(pid, signal.SIGTERM)
                os.waitpid(pid, 0)
        finally:
            os.close(fd)
        missing = [n for n in MARKS if n not in seen]
        if missing:
            raise RuntimeError(f"{way}: never drawn: {missing} (screen tail {screen[-300:]!r})")
        return seen


def main() -> None:
    """Run, print the medians, the load and the JSON line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--ways", default="cli,launch")
    args = parser.parse_args()
    out: dict[str, object] = {"runs": args.runs}
    for way in args.ways.split(","):
        runs = [one_run(way) for _ in range(args.runs)]
        med = {n: round(statistics.median(r[n] for r in runs), 1) for n in MARKS}
        out[way] = med
        spread = {n: (round(min(r[n] for r in runs)), round(max(r[n] for r in runs)))
                  for n in MARKS}  # fmt: skip
        print(f"{way:7s} median " + "  ".join(f"{n} {v:.0f}" for n, v in med.items())
              + f"   (min, max) {spread}")  # fmt: skip
    load = Path("/proc/loadavg").read_text().split()[:3]
    out["load"] = " ".join(load)
    print(f"load average {' '.join(load)}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
