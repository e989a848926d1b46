"""ArduPilot's own SITL (``arducopter``) as a child process, for the ``ardupilot`` tests.

``COAXGCS_ARDUPILOT_SITL`` names the binary (``ARDUPILOT/build/sitl/bin/arducopter``); the coax
frame's defaults are ``Tools/autotest/default_params/copter-single.parm`` and ``copter-coax.parm``
of the same tree (``COAXGCS_ARDUPILOT_DEFAULTS``, comma-separated, overrides them). Instance N
serves MAVLink on TCP 5760 + 10 N; the binary exits when its parent exits, and is stopped here
at the end in any case.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import tempfile
import time
from pathlib import Path

ENV_BINARY = "COAXGCS_ARDUPILOT_SITL"
ENV_DEFAULTS = "COAXGCS_ARDUPILOT_DEFAULTS"
DEFAULT_PARAMS = ("copter-single.parm", "copter-coax.parm")
#: Canberra model airfield, as ArduPilot's autotest starts the copter.
HOME = "-35.363261,149.165230,584,353"


def binary() -> Path | None:
    """The arducopter binary the environment names, if it exists."""
    value = os.environ.get(ENV_BINARY)
    if not value:
        return None
    path = Path(value).expanduser()
    return path if path.is_file() and os.access(path, os.X_OK) else None


def skip_reason() -> str:
    """Why the ardupilot tests cannot run here."""
    value = os.environ.get(ENV_BINARY)
    if not value:
        return f"{ENV_BINARY} is not set (README: Flying ArduPilot and PX4)"
    return f"{ENV_BINARY}={value}: not an executable file"


def default_params(exe: Path) -> list[Path]:
    """The coax frame's default parameter files (ENV_DEFAULTS, else beside the source tree)."""
    given = os.environ.get(ENV_DEFAULTS)
    if given:
        return [Path(p).expanduser() for p in given.split(",") if p]
    root = exe.resolve().parents[3]  # ROOT/build/sitl/bin/arducopter
    return [root / "Tools" / "autotest" / "default_params" / name for name in DEFAULT_PARAMS]


def _port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_instance() -> int:
    """An instance number whose MAVLink (5760 + 10 N) and simulator ports are free."""
    for n in range(1, 40):
        if all(_port_free(p + 10 * n) for p in (5760, 5762, 5763, 5501)):
            return n
    raise RuntimeError("no free ArduPilot SITL instance between 1 and 39")


class ArduPilotSitl:
    """``arducopter --model coaxcopter`` in a scratch directory (a context manager)."""

    def __init__(
        self, exe: Path, speedup: float = 1.0, params: dict[str, float] | None = None
    ) -> None:
        self.exe = exe
        #: Parameters set over the frame's defaults (a last defaults file), e.g. LOG_BITMASK.
        self.params = dict(params or {})
        self.instance = free_instance()
        self.port = 5760 + 10 * self.instance
        self.workdir = Path(tempfile.mkdtemp(prefix="coaxgcs-ardupilot-"))
        self.speedup = speedup
        self.proc: subprocess.Popen[bytes] | None = None

    @property
    def link(self) -> str:
        """The connection string of its first MAVLink port."""
        return f"tcp:127.0.0.1:{self.port}"

    def __enter__(self) -> ArduPilotSitl:
        files = default_params(self.exe)
        if self.params:
            extra = self.workdir / "coaxgcs-extra.parm"
            extra.write_text("".join(f"{k} {v:g}\n" for k, v in self.params.items()))
            files.append(extra)
        defaults = ",".join(str(p) for p in files)
        cmd = [str(self.exe), "--model", "coaxcopter", "--speedup", f"{self.speedup:g}",
               "-I", str(self.instance), "--home", HOME, "--defaults", defaults, "-w"]  # fmt: skip
        log = (self.workdir / "arducopter.log").open("wb")
        self.proc = subprocess.Popen(cmd, cwd=self.workdir, stdout=log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"arducopter exited with {self.proc.returncode}: {self.tail()}")
            # It says so once SERIAL0 listens (a probe connection would be taken as its client).
            if "Waiting for connection" in self.tail():
                break
            time.sleep(0.2)
        else:
            self.__exit__()
            raise RuntimeError(f"arducopter did not listen on {self.port}: {self.tail()}")
        return self

    def tail(self) -> str:
        """The end of its output, for error messages."""
        path = self.workdir / "arducopter.log"
        return path.read_text(errors="replace")[-600:] if path.exists() else ""

    def __exit__(self, *exc: object) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        shutil.rmtree(self.workdir, ignore_errors=True)


def wait_until_armable(link: str, timeout_s: float = 180.0) -> float:
    """Connect to ``link``, wait until the vehicle's own pre-arm checks pass (SYS_STATUS
    health bit MAV_SYS_STATUS_PREARM_CHECK: EKF settled, GPS locked) and disconnect (its TCP
    port serves one client). Returns the vehicle's boot time (s) it took; RuntimeError if not
    within ``timeout_s`` of wall time (a loaded machine boots slowly)."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(link, source_system=254)
    try:
        deadline = time.monotonic() + timeout_s
        prearm = mavutil.mavlink.MAV_SYS_STATUS_PREARM_CHECK
        boot_s = 0.0
        next_ask = 0.0
        while time.monotonic() < deadline:
            if time.monotonic() >= next_ask:  # SYS_STATUS and SYSTEM_TIME at 2 Hz, asked again
                next_ask = time.monotonic() + 2.0
                for msg_id in (mavutil.mavlink.MAVLINK_MSG_ID_SYS_STATUS,
                               mavutil.mavlink.MAVLINK_MSG_ID_SYSTEM_TIME):  # fmt: skip
                    conn.mav.command_long_send(
                        1, 1, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                        msg_id, 500_000, 0, 0, 0, 0, 0,
                    )  # fmt: skip
            msg = conn.recv_match(type=["SYS_STATUS", "SYSTEM_TIME"], blocking=True, timeout=1.0)
            if msg is None:
                continue
            if msg.get_type() == "SYSTEM_TIME":
                boot_s = msg.time_boot_ms / 1000.0
            elif msg.onboard_control_sensors_health & prearm:
                return boot_s
        raise RuntimeError(f"ArduPilot's pre-arm checks did not pass within {timeout_s:g} s")
    finally:
        conn.close()


#: DataFlash logging of a flight for replay: the attitude at the loop rate (LOG_BITMASK bit 0,
#: ATTITUDE_FAST, over ArduCopter's default 176126), RATE and RCOU included.
FAST_ATTITUDE_LOGGING = {"LOG_BITMASK": 176127.0}


def dataflash_logs(workdir: Path) -> list[Path]:
    """The DataFlash ``.BIN`` logs the SITL wrote under its working directory, oldest first."""
    return sorted((workdir / "logs").glob("*.BIN"))
