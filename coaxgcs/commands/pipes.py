"""A closed standard output (``coaxgcs ... | head``) ends a command quietly, as for Unix tools."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

#: The exit status of a command whose reader went away (``| head``), as for a Unix tool
#: killed by SIGPIPE (128 + 13).
BROKEN_PIPE_EXIT = 141


def quiet_on_broken_pipe(fn: Callable[[], int]) -> int:
    """Run ``fn``; when stdout's reader has gone (``| head``), stop quietly as Unix tools do.

    Standard output is flushed inside, so a pipe that closed after the last write is caught
    here too rather than in Python's flush at exit.
    """
    try:
        code = fn()
        sys.stdout.flush()
        return code
    except BrokenPipeError:
        # Python would report the failed flush of stdout at exit: point it at /dev/null.
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, sys.stdout.fileno())
        finally:
            os.close(devnull)
        return BROKEN_PIPE_EXIT
