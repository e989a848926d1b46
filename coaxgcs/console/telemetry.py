"""What the console shows of the vehicle, kept by the link thread and copied out by the UI.

:class:`TelemetryStore` is a link listener (called on the link thread for every vehicle message)
that keeps the latest vehicle state and rolling windows of the plotted signals on the vehicle's
own time base, from the typed samples of :mod:`coaxgcs.wire.samples` (decoded once there). It
only appends into preallocated arrays under a short lock, so it costs the link thread
microseconds; :meth:`TelemetryStore.view` copies a consistent snapshot for the UI.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from coaxgcs.contract.profiles import profile_for_autopilot
from coaxgcs.wire.samples import Attitude, AttitudeTarget, Heartbeat, Sample, ServoOutput, decode

if TYPE_CHECKING:
    from coaxgcs.link.runner import LinkRunner, Listener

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
        """A copy of the rows with time >= ``t0``, oldest first.

        The rows are in time order (the store clears the rings when the vehicle's clock goes
        back), so the first row kept is found by bisection and only the rows kept are copied:
        the ring holds 40 s at 250 Hz for a 10 s window, and copying all of it, under the lock
        the link thread takes for every sample, cost 2.3 ms per snapshot."""
        n = self._count
        data = self._data
        if n == 0:
            return data[:0].copy()
        start = (self._next - n) % len(data)
        if start + n <= len(data):  # one stretch
            part = data[start : start + n]
            return part[int(np.searchsorted(part[:, 0], t0, side="left")) :].copy()
        older, newer = data[start:], data[: self._next]  # wrapped: two stretches
        if t0 > older[-1, 0]:
            return newer[int(np.searchsorted(newer[:, 0], t0, side="left")) :].copy()
        k = int(np.searchsorted(older[:, 0], t0, side="left"))
        return np.concatenate([older[k:], newer])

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

    def listen_to(self, link: LinkRunner) -> Listener:
        """Take ``link``'s vehicle messages from now on (its listener, returned for removal),
        each as the sample the link decoded for every consumer (:attr:`message_sample`)."""

        def on_message(_msg: Any, _ground_ns: int) -> None:
            self._messages += 1
            sample = link.message_sample
            if sample is not None:
                self.on_sample(sample)

        link.add_listener(on_message)
        return on_message

    def on_message(self, msg: Any, _ground_ns: int) -> None:
        """A :meth:`LinkRunner.add_listener` callback (link thread): the message's typed sample
        (:func:`coaxgcs.wire.samples.decode`) goes to :meth:`on_sample`."""
        self._messages += 1
        sample = decode(msg)
        if sample is not None:
            self.on_sample(sample)

    def on_sample(self, sample: Sample) -> None:
        """One decoded sample into the vehicle state and the plot windows (link thread)."""
        f = self._fields
        if isinstance(sample, Attitude):
            t = sample.vehicle_time_s
            with self._lock:
                if t + 1.0 < self._attitude.last_time:  # the vehicle rebooted
                    self._attitude.clear()
                    self._reference.clear()
                    self._pwm.clear()
                self._attitude.append(
                    t, math.degrees(sample.roll_rad), math.degrees(sample.p_rad_s)
                )
            f["vehicle_time_s"] = t
            f["attitude_deg"] = _deg3(*sample.angles_rad)
            f["rates_deg_s"] = _deg3(*sample.rates_rad_s)
        elif isinstance(sample, ServoOutput):
            pwm = (sample.pwm_us[0], sample.pwm_us[1], sample.pwm_us[2])  # servos 1-3
            f["pwm_us"] = pwm
            if f.get("vehicle_time_s") is not None:
                with self._lock:
                    self._pwm.append(sample.vehicle_time_s, *pwm)
        elif isinstance(sample, AttitudeTarget):
            f["target_deg"] = _deg3(*sample.angles_rad)
            f["target_rates_deg_s"] = _deg3(*sample.rates_rad_s)
            if not self.external_reference:
                with self._lock:
                    self._reference.append(sample.vehicle_time_s, math.degrees(sample.roll_rad))
        elif isinstance(sample, Heartbeat):
            f["armed"] = sample.armed
            f["custom_mode"] = sample.custom_mode
            profile = profile_for_autopilot(sample.autopilot)
            f["mode"] = profile.mode_name(sample.custom_mode, sample.type)
            f["system_status"] = sample.system_status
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
