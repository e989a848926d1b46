"""Standard output as a pipe: a closed one (``coaxgcs ... | head``) ends a command quietly, as
for Unix tools, and ``--json`` output stays one JSON document whatever native code prints."""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Callable, Iterator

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


@contextlib.contextmanager
def native_stdout_to_stderr() -> Iterator[None]:
    """While the block runs, file descriptor 1 is standard error: what C libraries print there
    (OSQP's ``ERROR in osqp_update_data_mat: ...`` goes to stdout through printf) and what
    processes started meanwhile print (a LocalCluster's workers inherit the descriptor) goes to
    stderr, so the JSON written after the block is alone on stdout. The C library's own stdout
    buffer is flushed before the descriptor comes back: into a pipe printf buffers whole blocks,
    which would otherwise come out on the real stdout, after the JSON, at exit.
    """
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        sys.stdout.flush()
        _flush_c_stdio()
        os.dup2(saved, 1)
        os.close(saved)


def _flush_c_stdio() -> None:
    """``fflush(NULL)``: every C stdio stream, printf's buffer of stdout among them."""
    with contextlib.suppress(OSError, AttributeError):  # no C library to ask (not POSIX)
        ctypes.CDLL(None).fflush(None)
