"""Run a SITL as a subprocess: for tests, ``coaxgcs demo`` and the TUI.

::

    with SitlProcess("udpin:127.0.0.1:0", speedup=5) as sitl:
        conn = mavutil.mavlink_connection(sitl.gcs_link)   # "udpout:127.0.0.1:<port>"
        ...

The process is ``python -m coaxgcs.cli sitl ...`` with this interpreter; :meth:`SitlProcess.start`
returns once it printed ``SITL READY <link>``. Port 0 in ``udpin``/``tcpin`` lets the SITL pick a
free port (no race); :attr:`SitlProcess.link` is the resolved one, and :meth:`restart` keeps it.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import IO

from coaxgcs.errors import LinkError


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port that was free a moment ago (prefer port 0 in the link where possible)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        port: int = s.getsockname()[1]
        return port


def free_tcp_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        port: int = s.getsockname()[1]
        return port


def gcs_side(link: str, serial_device: str | None = None, baud: int = 115200) -> str:
    """The pymavlink connection string a ground station uses to reach a SITL on ``link``."""
    if link == "pty":
        if serial_device is None:
            raise LinkError("pty link: the serial device is not known yet")
        return f"{serial_device},{baud}"
    scheme, _, rest = link.partition(":")
    mirror = {"udpin": "udpout", "udpout": "udpin", "tcpin": "tcp"}
    if scheme not in mirror:
        raise LinkError(f"link {link!r}: expected udpin:, udpout:, tcpin: or pty")
    return f"{mirror[scheme]}:{rest}"


class SitlProcess:
    """A SITL subprocess; a context manager (starts on enter, stops on exit)."""

    def __init__(
        self,
        link: str = "udpin:127.0.0.1:0",
        *,
        config: Path | str | None = None,
        speedup: float = 1.0,
        seed: int = 0,
        sysid: int | None = None,
        compid: int | None = None,
        signing_key: Path | str | None = None,
        params_file: Path | str | None = None,
        extra_args: Sequence[str] = (),
        ready_timeout_s: float = 30.0,
        env: dict[str, str] | None = None,
    ) -> None:
        self.requested_link = link
        self.link = link
        self.config = config
        self.speedup = speedup
        self.seed = seed
        self.sysid = sysid
        self.compid = compid
        self.signing_key = signing_key
        self.params_file = params_file
        self.extra_args = list(extra_args)
        self.ready_timeout_s = ready_timeout_s
        self.env = env
        self.serial_device: str | None = None
        self.lines: list[str] = []  # everything the SITL printed on stdout
        self._proc: subprocess.Popen[str] | None = None
        self._stderr: IO[bytes] | None = None
        self._ready = threading.Event()
        self._got_ready = False
        self._reader: threading.Thread | None = None

    # ------------------------------------------------------------------

    def command(self) -> list[str]:
        """The command line that :meth:`start` runs."""
        cmd = [sys.executable, "-m", "coaxgcs.cli", "sitl", "--link", self.link]
        cmd += ["--speedup", repr(float(self.speedup)), "--seed", str(self.seed)]
        if self.config is not None:
            cmd += ["--config", str(self.config)]
        if self.sysid is not None:
            cmd += ["--sysid", str(self.sysid)]
        if self.compid is not None:
            cmd += ["--compid", str(self.compid)]
        if self.signing_key is not None:
            cmd += ["--signing-key", str(self.signing_key)]
        if self.params_file is not None:
            cmd += ["--params-file", str(self.params_file)]
        return cmd + self.extra_args

    def _read_stdout(self, stream: IO[str]) -> None:
        for raw in stream:
            line = raw.rstrip("\n")
            self.lines.append(line)
            if line.startswith("SERIAL "):
                self.serial_device = line.split(" ", 1)[1]
            elif line.startswith("SITL READY "):
                self.link = line.split(" ", 2)[2]
                self._got_ready = True
                self._ready.set()
        self._ready.set()  # EOF: the process ended; start() looks at why

    def start(self) -> SitlProcess:
        """Start the SITL and wait for ``SITL READY``; :class:`LinkError` if it does not come."""
        if self.alive:
            return self
        env = dict(os.environ if self.env is None else self.env)
        env.setdefault("OPENBLAS_NUM_THREADS", "1")
        env.setdefault("OMP_NUM_THREADS", "1")
        self._ready.clear()
        self._got_ready = False
        if self._stderr is not None:
            self._stderr.close()
        self._stderr = tempfile.TemporaryFile()  # noqa: SIM115 - lives as long as the process
        self._proc = subprocess.Popen(
            self.command(),
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            stdin=subprocess.DEVNULL,
            text=True,
            env=env,
        )
        assert self._proc.stdout is not None
        self._reader = threading.Thread(
            target=self._read_stdout, args=(self._proc.stdout,), daemon=True
        )
        self._reader.start()
        self._ready.wait(self.ready_timeout_s)
        if not self._got_ready or self._proc.poll() is not None:
            if not self._got_ready:
                # stdout closed: let it finish writing stderr and exit
                with contextlib.suppress(subprocess.TimeoutExpired):
                    self._proc.wait(5.0)
            err = self.stderr_text()
            self.kill()
            raise LinkError(
                f"SITL did not become ready within {self.ready_timeout_s:g} s: "
                + (err.strip().splitlines()[-1] if err.strip() else "no output")
            )
        return self

    def stderr_text(self) -> str:
        """What the SITL wrote to stderr so far."""
        if self._stderr is None:
            return ""
        self._stderr.seek(0)
        return self._stderr.read().decode(errors="replace")

    @property
    def pid(self) -> int | None:
        """Process id (None before start)."""
        return self._proc.pid if self._proc is not None else None

    @property
    def alive(self) -> bool:
        """True while the process runs."""
        return self._proc is not None and self._proc.poll() is None

    @property
    def returncode(self) -> int | None:
        """Exit code once it ended."""
        return self._proc.poll() if self._proc is not None else None

    @property
    def gcs_link(self) -> str:
        """The connection string a ground station uses for this SITL (see :func:`gcs_side`)."""
        return gcs_side(self.link, self.serial_device)

    def kill(self) -> None:
        """SIGKILL: the vehicle vanishes without a word (link-loss tests)."""
        if self._proc is not None and self._proc.poll() is None:
            self._proc.send_signal(signal.SIGKILL)
            self._proc.wait()
        self._join()

    def stop(self, timeout_s: float = 5.0) -> None:
        """SIGTERM and wait; SIGKILL if it does not end in ``timeout_s``."""
        if self._proc is not None and self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        self._join()

    def _join(self) -> None:
        if self._reader is not None:
            self._reader.join(timeout=2.0)
            self._reader = None
        if self._proc is not None and self._proc.stdout is not None:
            self._proc.stdout.close()

    def restart(self) -> SitlProcess:
        """Stop and start again on the same (resolved) link; a pty gets a new device."""
        self.stop()
        self.serial_device = None
        return self.start()

    def __enter__(self) -> SitlProcess:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None


class SitlThread:
    """A SITL in a background thread of this process: no subprocess start-up, shares the GIL.

    For tools and tests that want a vehicle cheaply; :class:`SitlProcess` is the faithful one
    (own process, killable). ``signing_key`` is the 32-byte key itself.
    """

    def __init__(
        self,
        link: str = "udpin:127.0.0.1:0",
        *,
        config: Path | str | None = None,
        speedup: float = 1.0,
        seed: int = 0,
        signing_key: bytes | None = None,
        params_file: Path | str | None = None,
    ) -> None:
        from coaxgcs.sitl.config import load_sitl
        from coaxgcs.sitl.links import open_link
        from coaxgcs.sitl.server import SitlServer
        from coaxgcs.sitl.vehicle import Vehicle

        setup = load_sitl(config)
        store = Path(params_file) if params_file is not None else None
        self.vehicle = Vehicle(setup, seed=seed, params_file=store, signing=signing_key is not None)
        self._link = open_link(link)
        self.link = self._link.description
        self.serial_device: str | None = getattr(self._link, "device", None)
        self.server = SitlServer(self.vehicle, self._link, speedup=speedup, signing_key=signing_key)
        self._thread = threading.Thread(target=self.server.run, name="sitl", daemon=True)

    @property
    def gcs_link(self) -> str:
        """The connection string a ground station uses for this SITL."""
        return gcs_side(self.link, self.serial_device)

    def start(self) -> SitlThread:
        """Start serving in the background."""
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the loop and close the link."""
        self.server.stop()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self.server.close()

    def __enter__(self) -> SitlThread:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()
