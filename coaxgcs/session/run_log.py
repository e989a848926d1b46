"""What a flight-test session writes to its log, beside the link's own topics.

The session topics (:mod:`coaxgcs.session.topics`): the reference as sent, every off-board
control cycle, and the session's marks on the shared ``/events`` topic (step marks with their
axis and levels). Every record is stamped on the ground station's wall clock and, where the
vehicle has been heard, with the vehicle's time.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from coaxgcs.recorder.writer import Recorder
from coaxgcs.session.events import Mark
from coaxgcs.session.offboard import CycleRecord
from coaxgcs.session.topics import OFFBOARD_CYCLE, REFERENCE, SESSION_TOPICS
from replay.schema import EVENTS, REFERENCE_ANGLE_FIELDS, STEP_TARGET_FIELD, STEP_TARGET_FIELD_OLD


def mark_record(mark: Mark, vehicle_time_s: float | None) -> dict[str, Any]:
    """The ``/events`` record of a session mark (step marks carry axis and levels)."""
    rec: dict[str, Any] = {"kind": mark.kind, "text": mark.text, "severity": mark.severity}
    if vehicle_time_s is not None:
        rec["vehicle_time_s"] = vehicle_time_s
    for key, value in mark.data.items():
        rec[STEP_TARGET_FIELD if key == STEP_TARGET_FIELD_OLD else key] = value
    return rec


class SessionLog:
    """The session's records in ``recorder`` (nothing without one); ``vehicle_time`` maps a
    monotonic time to the vehicle's (None before the vehicle is heard)."""

    def __init__(
        self, recorder: Recorder | None, vehicle_time: Callable[[float], float | None]
    ) -> None:
        self.recorder = recorder
        self._vehicle_time = vehicle_time
        self._unix_minus_mono = time.time() - time.monotonic()
        if recorder is not None:
            for spec in SESSION_TOPICS:
                recorder.register_topic(spec)

    def reference(self, ref: Any, run_time_s: float, now: float) -> None:
        """The reference angles at ``run_time_s``."""
        if self.recorder is None:
            return
        rec: dict[str, Any] = {"vehicle_time_s": self._vehicle_time(now), "run_time_s": run_time_s}
        for i, name in enumerate(REFERENCE_ANGLE_FIELDS):
            rec[name] = float(ref[i])
        self.recorder.write(REFERENCE.topic, self._unix_ns(now), rec)

    def cycle(self, record: CycleRecord, now: float) -> None:
        """One off-board control cycle."""
        if self.recorder is not None:
            self.recorder.write(OFFBOARD_CYCLE.topic, self._unix_ns(now), record.to_record())

    def mark(self, mark: Mark) -> None:
        """A session mark (a STATUSTEXT is already on ``/events``: the link records it)."""
        if self.recorder is not None and mark.kind != "statustext":
            record = mark_record(mark, self._vehicle_time(mark.now_s))
            self.recorder.write(EVENTS.topic, self._unix_ns(mark.now_s), record)

    def _unix_ns(self, mono_s: float) -> int:
        return int((mono_s + self._unix_minus_mono) * 1e9)
