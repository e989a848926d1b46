"""What the console shows of the vehicle, kept by the link thread and copied out by the UI.

:class:`TelemetryStore` is a link listener (called on the link thread for every vehicle message)
that keeps the latest vehicle state and rolling windows of the plotted signals on the vehicle's
own time base. It only appends into preallocated arrays under a short lock, so it costs the
link thread microseconds; :meth:`TelemetryStore.view` copies a consistent snapshot for the UI.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from coaxgcs.contract.modes import MODE_NAMES
from coaxgcs.link.codec import euler_from_quaternion, mavlink

FloatArray = NDArray[np.float64]


class Ring:
    """A fixed-size ring of rows ``(time, v0, v1, ...)``; not thread-safe on its own."""

    def __init__(self, capacity: int, width: int) -> None:
        self._data = np.full((capacity, 1 + width), math.nan)
        self._next = 0
        self._count = 0

    def append(self, t: float, *values: float) -> None:
        """Add one row (overwrites the oldest when full)."""
        row = self._data[self._next]
        row[0] = t
        row[1:] = values
        self._next = (self._next + 1) % len(self._data)
        self._count = min(self._count + 1, len(self._data))

    def clear(self) -> None:
        """Forget every row (a vehicle reboot restarts its clock)."""
        self._next = 0
        self._count = 0

    def since(self, t0: float) -> FloatArray:
        """A copy of the rows with time >= ``t0``, oldest first."""
        n = self._count
        if n == 0:
            return self._data[:0].copy()
        idx = (self._next - n + np.arange(n)) % len(self._data)
        rows = self._data[idx]
        return rows[rows[:, 0] >= t0]

    @property
    def last_time(self) -> float:
        """Time of the newest row (NaN when empty)."""
        return (
            math.nan
            if self._count == 0
            else float(self._data[(self._next - 1) % len(self._data), 0])
        )


@dataclass(frozen=True)
class VehicleView:
    """The vehicle's latest state, with units in the names."""

    armed: bool = False
    mode: str = "-"
    custom_mode: int | None = None
    system_status: int | None = None
    vehicle_time_s: float | None = None
    attitude_deg: tuple[float, float, float] | None = None
    rates_deg_s: tuple[float, float, float] | None = None
    pwm_us: tuple[int, int, int] | None = None
    #: On-board controller internals: the reference it tracks and its plan's body rates.
    target_deg: tuple[float, float, float] | None = None
    target_rates_deg_s: tuple[float, float, float] | None = None
    messages: int = 0


@dataclass(frozen=True)
class PlotWindow:
    """Figure 9's three signals over the last ``window_s`` of vehicle time (arrays copied)."""

    window_s: float
    t_end_s: float  # the newest vehicle time (NaN before any ATTITUDE)
    roll: FloatArray  # rows (t, roll_deg)
    reference: FloatArray  # rows (t, reference_roll_deg)
    rate: FloatArray  # rows (t, p_deg_s)
    pwm: FloatArray  # rows (t, servo1_us, servo2_us, servo3_us)


def _deg3(a: float, b: float, c: float) -> tuple[float, float, float]:
    return math.degrees(a), math.degrees(b), math.degrees(c)


class TelemetryStore:
    """Latest vehicle state and plot windows; see the module docstring."""

    def __init__(self, window_s: float = 10.0, max_rate_hz: float = 1000.0) -> None:
        self.window_s = window_s
        cap = int(window_s * max_rate_hz) + 16
        self._lock = threading.Lock()
        self._attitude = Ring(cap, 2)  # roll_deg, p_deg_s
        self._reference = Ring(cap, 1)
        self._pwm = Ring(cap, 3)
        self._vehicle = VehicleView()
        self._fields: dict[str, Any] = {}
        #: Set while an off-board card runs: the card's reference replaces ATTITUDE_TARGET's.
        self.external_reference = False
        self._messages = 0

    # ------------------------------------------------------------------ link thread

    def on_message(self, msg: Any, _ground_ns: int) -> None:
        """A :meth:`LinkRunner.add_listener` callback (link thread)."""
        kind = msg.get_type()
        f = self._fields
        self._messages += 1
        if kind == "ATTITUDE":
            t = msg.time_boot_ms / 1000.0
            with self._lock:
                if t + 1.0 < self._attitude.last_time:  # the vehicle rebooted
                    self._attitude.clear()
                    self._reference.clear()
                    self._pwm.clear()
                self._attitude.append(t, math.degrees(msg.roll), math.degrees(msg.rollspeed))
            f["vehicle_time_s"] = t
            f["attitude_deg"] = _deg3(msg.roll, msg.pitch, msg.yaw)
            f["rates_deg_s"] = _deg3(msg.rollspeed, msg.pitchspeed, msg.yawspeed)
        elif kind == "SERVO_OUTPUT_RAW":
            pwm = (int(msg.servo1_raw), int(msg.servo2_raw), int(msg.servo3_raw))
            f["pwm_us"] = pwm
            t = self._fields.get("vehicle_time_s")
            if t is not None:
                with self._lock:
                    self._pwm.append(msg.time_usec / 1e6, *pwm)
        elif kind == "ATTITUDE_TARGET":
            try:
                ref = euler_from_quaternion(msg.q)
            except ValueError:
                return
            f["target_deg"] = _deg3(*ref)
            f["target_rates_deg_s"] = _deg3(
                msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate
            )
            if not self.external_reference:
                with self._lock:
                    self._reference.append(msg.time_boot_ms / 1000.0, math.degrees(ref[0]))
        elif kind == "HEARTBEAT":
            f["armed"] = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            f["custom_mode"] = int(msg.custom_mode)
            f["mode"] = MODE_NAMES.get(int(msg.custom_mode), f"custom {msg.custom_mode}")
            f["system_status"] = int(msg.system_status)
        else:
            return
        self._vehicle = VehicleView(**f, messages=self._messages)

    def add_reference(self, vehicle_time_s: float, roll_rad: float) -> None:
        """A reference sample from the card (off-board: the vehicle does not know it)."""
        with self._lock:
            self._reference.append(vehicle_time_s, math.degrees(roll_rad))

    # ------------------------------------------------------------------ any thread

    @property
    def vehicle(self) -> VehicleView:
        """The latest vehicle state (immutable)."""
        return self._vehicle

    def window(self) -> PlotWindow:
        """Copies of the plotted signals over the last ``window_s`` of vehicle time."""
        with self._lock:
            end = self._attitude.last_time
            t0 = (end - self.window_s) if math.isfinite(end) else -math.inf
            att = self._attitude.since(t0)
            ref = self._reference.since(t0)
            pwm = self._pwm.since(t0)
        return PlotWindow(self.window_s, end, att[:, [0, 1]], ref, att[:, [0, 2]], pwm)
