"""A real terminal for the console's tests: a detached tmux session on a private server.

Keys go in with ``tmux send-keys``, the screen comes out with ``tmux capture-pane -p``; every
wait is for text on the screen (polled, with a deadline), none a fixed sleep.
"""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
#: Generous: the console starts its link, downloads a parameter table and flies a card on a
#: loaded machine (load 3 to 8).
DEADLINE_S = 60.0


def console_command(folder: Path, *args: str) -> str:
    """A shell command running ``coaxgcs ARGS`` from this checkout in ``folder``; the shell
    stays after the console ends and prints ``console-exited-<status>``."""
    program = "import sys; from coaxgcs.cli import main; sys.argv[0] = 'coaxgcs'; sys.exit(main())"
    console = [sys.executable, "-c", program, *args]
    env = f"PYTHONPATH={shlex.quote(str(REPO))} TERM=xterm-256color"
    return (
        f"cd {shlex.quote(str(folder))} && env {env} {shlex.join(console)}; "
        "echo console-exited-$?; sleep 600"
    )


def private_server(tag: str) -> str:
    """A tmux server name of this test process's own."""
    return f"coaxgcs-{tag}-{os.getpid()}"


class Terminal:
    """A detached tmux session of a fixed size on its own server (``-L``)."""

    def __init__(self, server: str, command: str, size: tuple[int, int] = (80, 24)) -> None:
        self.server = server
        self.width, self.height = size
        self._tmux(
            "new-session", "-d", "-s", "console", "-x", str(self.width), "-y", str(self.height),
            command,
        )  # fmt: skip
        # The window keeps its size whatever client attaches (none will).
        self._tmux("set-option", "-t", "console", "window-size", "manual")

    def _tmux(self, *args: str) -> str:
        out = subprocess.run(
            ["tmux", "-L", self.server, *args], capture_output=True, text=True, timeout=10
        )
        if out.returncode != 0:
            raise AssertionError(f"tmux {args[0]}: {out.stderr.strip()}")
        return out.stdout

    def keys(self, *keys: str) -> None:
        """Press ``keys`` (tmux key names: "2", "S", "y", "C-x", "Escape")."""
        for key in keys:
            self._tmux("send-keys", "-t", "console", key)

    def lines(self) -> list[str]:
        """The screen now, one string per row (tmux drops trailing blanks)."""
        return self._tmux("capture-pane", "-p", "-t", "console").split("\n")[: self.height]

    def size(self) -> tuple[int, int]:
        w, h = self._tmux(
            "display-message", "-p", "-t", "console", "#{pane_width} #{pane_height}"
        ).split()
        return int(w), int(h)

    def wait_for(self, what: str, ok: Callable[[str], bool], timeout: float = DEADLINE_S) -> str:
        """Poll the screen until ``ok(text)``; the text then (the last screen in the error)."""
        end = time.monotonic() + timeout
        text = ""
        while time.monotonic() < end:
            text = "\n".join(self.lines())
            if ok(text):
                return text
            time.sleep(0.1)  # a polling period, not a wait for something
        raise AssertionError(f"{what}: not on screen within {timeout:.0f} s; last screen:\n{text}")

    def close(self) -> None:
        subprocess.run(["tmux", "-L", self.server, "kill-server"], capture_output=True, timeout=10)

    def value(self, fmt: str) -> str:
        """A tmux format of the pane, e.g. ``#{pane_pid}`` or ``#{alternate_on}``."""
        return self._tmux("display-message", "-p", "-t", "console", fmt).strip()
