"""Is the off-board loop's input arriving at the rate the card asked for? Judged on the vehicle's
clock over a short window, so a rate cut (another ground station asking ATTITUDE at 10 Hz) is
seen within a fraction of a second, long before the controller, tuned for the asked rate,
drifts off.

Pure: :meth:`RateGuard.observe` each sample's vehicle time; :meth:`RateGuard.rate_hz` is the
rate over the last ``window_s`` of vehicle time, and :meth:`RateGuard.short` says whether it
is below ``share`` of the asked rate.
"""

from __future__ import annotations

import collections
import math


class RateGuard:
    """Samples per ``window_s`` of vehicle time against ``share`` x ``asked_hz``."""

    def __init__(self, asked_hz: float, share: float, window_s: float = 0.2) -> None:
        self.asked_hz = asked_hz
        self.share = share
        self.window_s = window_s
        self._times: collections.deque[float] = collections.deque()
        self._first_s = math.nan

    @property
    def needed_hz(self) -> float:
        """The least rate that passes."""
        return self.share * self.asked_hz

    def observe(self, vehicle_time_s: float) -> None:
        """One sample, stamped on the vehicle's clock (an older or repeated stamp is ignored)."""
        if self._times and vehicle_time_s <= self._times[-1]:
            if vehicle_time_s < self._times[-1] - 1.0:  # the vehicle's clock restarted
                self._times.clear()
                self._first_s = math.nan
            else:
                return
        if math.isnan(self._first_s):
            self._first_s = vehicle_time_s
        self._times.append(vehicle_time_s)
        while self._times[0] <= vehicle_time_s - self.window_s:
            self._times.popleft()

    def rate_hz(self) -> float | None:
        """Samples per second over the last window (None until a whole window was seen)."""
        if not self._times or self._times[-1] - self._first_s < self.window_s:
            return None
        return len(self._times) / self.window_s

    def short(self) -> bool:
        """The rate over the last whole window is below the needed rate (a 1e-9 allowance for
        the count of a window that holds exactly the needed samples)."""
        rate = self.rate_hz()
        return rate is not None and rate < self.needed_hz - 1e-9
