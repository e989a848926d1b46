"""A telemetry log that spans a reboot of the vehicle: one time axis for its boot sessions.

A ``.tlog`` dates the vehicle's messages by its boot clock (``time_boot_ms``), which restarts
from zero when the vehicle reboots while the ground station keeps logging. Sorted as they
are, the second session's samples would fall among the first's. Each record also carries the
ground's receive time, which runs on through the reboot: each later session is placed after
the one before it by as much as the ground waited between the two (the last sample of one, the
first of the next), so the joined axis is the vehicle's clock within each session and the
ground's across a reboot. Pure numerics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from replay.flightlog import FloatArray

#: A step back of the boot clock by more than this is a reboot, not a reordered sample.
REBOOT_STEP_BACK_S = 1.0


@dataclass(frozen=True)
class BootSessions:
    """Where the sessions start (receive time of their first sample) and their offsets."""

    starts_receive_s: FloatArray  # first sample of each session, on the receive clock
    offsets_s: FloatArray  # added to a session's boot-clock times
    #: Per reboot: (boot time before, boot time after, receive time after, from the first).
    reboots: tuple[tuple[float, float, float], ...]

    def join(self, vehicle_s: FloatArray, receive_s: FloatArray) -> FloatArray:
        """Boot-clock times of any message type (in the order logged) onto the joined axis.

        A type's own sessions are where its boot clock steps back (a message sent just after
        the reboot may arrive before the first ATTITUDE of the new session); its n-th session
        takes the n-th offset. A type that has as many steps back as the attitude has reboots
        is matched that way; otherwise each message by the session its receive time falls in.
        """
        back = _step_backs(vehicle_s)
        if back.size == self.offsets_s.size - 1:
            k = np.searchsorted(back, np.arange(vehicle_s.size), side="right")
        else:
            k = np.searchsorted(self.starts_receive_s, receive_s, side="right") - 1
        out: FloatArray = vehicle_s + self.offsets_s[np.clip(k, 0, None)]
        return out


def _step_backs(vehicle_s: FloatArray) -> npt.NDArray[np.intp]:
    """The indices where the boot clock steps back by more than a reordered sample would."""
    return np.flatnonzero(np.diff(vehicle_s) < -REBOOT_STEP_BACK_S) + 1


def boot_sessions(vehicle_s: FloatArray, receive_s: FloatArray) -> BootSessions:
    """The sessions of a sequence of samples (in the order logged) carrying both clocks."""
    back = _step_backs(vehicle_s)
    starts = np.concatenate(([0], back)).astype(np.intp)
    offsets = np.zeros(starts.size)
    reboots = []
    for j in range(1, starts.size):
        last, first = starts[j] - 1, starts[j]
        joined_last = vehicle_s[last] + offsets[j - 1]
        waited = max(0.0, float(receive_s[first] - receive_s[last]))
        offsets[j] = joined_last + waited - vehicle_s[first]
        reboots.append(
            (
                float(vehicle_s[last]),
                float(vehicle_s[first]),
                float(receive_s[first] - receive_s[0]),
            )
        )
    return BootSessions(receive_s[starts].astype(np.float64), offsets, tuple(reboots))
