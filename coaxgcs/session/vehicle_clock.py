"""The vehicle's time now, estimated on the ground from its samples' own stamps.

A sample's age must be judged on the vehicle's clock: a sample that waited in a socket buffer
(the ground station descheduled, stopped, or busy) is old however recently it was read. Each
sample gives ``local receive time - vehicle stamp`` = the clocks' offset + that sample's delay;
the smallest of these is the offset plus the least delay seen, so ``local now - that minimum``
is the vehicle's time now (to within the least delay). The minimum may rise by ``drift`` per
second (the two crystals drift apart; 1e-3 is 20 times what a vehicle's clock drifts) and is
restarted when the vehicle's clock jumps back (a reboot).

Pure: the caller passes both times; the loop uses it on every ATTITUDE it is given.
"""

from __future__ import annotations

import math

#: A vehicle stamp this far behind the newest one means the vehicle's clock restarted.
CLOCK_RESET_S = 1.0


class VehicleClock:
    """``now(local_s)``: the vehicle's time at local monotonic time ``local_s`` (see module)."""

    def __init__(self, drift: float = 1e-3) -> None:
        self.drift = drift
        self.reset()

    def reset(self) -> None:
        """Forget every sample (a new run, or the vehicle's clock restarted)."""
        self._offset_s = math.nan  # min over samples of local - vehicle, with drift allowance
        self._at_local_s = math.nan
        self.newest_vehicle_s = -math.inf
        self._newest_local_s = math.nan

    @property
    def known(self) -> bool:
        """At least one sample was observed."""
        return math.isfinite(self._offset_s)

    def observe(self, vehicle_s: float, local_s: float) -> None:
        """A sample stamped ``vehicle_s`` on the vehicle was received at ``local_s``."""
        if not math.isfinite(vehicle_s):
            return
        if vehicle_s < self.newest_vehicle_s - CLOCK_RESET_S:
            self.reset()
        offset = local_s - vehicle_s
        if not self.known:
            self._offset_s, self._at_local_s = offset, local_s
        else:
            allowed = self._offset_s + self.drift * max(0.0, local_s - self._at_local_s)
            self._offset_s, self._at_local_s = min(allowed, offset), local_s
        if vehicle_s > self.newest_vehicle_s:
            self.newest_vehicle_s, self._newest_local_s = vehicle_s, local_s

    def now(self, local_s: float) -> float:
        """The vehicle's time at ``local_s`` (NaN before any sample)."""
        if not self.known:
            return math.nan
        by_offset = local_s - self._offset_s
        by_newest = self.newest_vehicle_s + (local_s - self._newest_local_s)
        return max(by_offset, by_newest)

    def local_time_of(self, vehicle_s: float) -> float:
        """The local time at which a sample stamped ``vehicle_s`` would have been read with the
        least delay seen: its place on the local clock however late it was read (NaN before
        any sample). Samples read in one burst after a stall get their own instants back."""
        return vehicle_s + self._offset_s

    def age(self, vehicle_s: float, local_s: float) -> float:
        """How old, on the vehicle's clock, a sample stamped ``vehicle_s`` is at ``local_s``."""
        return self.now(local_s) - vehicle_s
