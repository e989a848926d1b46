"""Recording as a tap on the link: every frame, vehicle message, event and health snapshot of
a :class:`~coaxgcs.link.runner.LinkRunner` written to a :class:`~coaxgcs.recorder.writer.Recorder`.

The link knows nothing of recording; whoever records attaches a :class:`LinkRecording` to it
before starting it (``fly``, ``record``, the console). The topics are registered at attach
time, so the link thread never meets a refusal; the writer queues and never blocks it.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from coaxgcs.link.runner import AnyEvent, LinkTap, is_sitl
from coaxgcs.params.client import DownloadDone, SetDone
from coaxgcs.recorder.metadata import recording_metadata
from coaxgcs.recorder.topics import (
    bad_frame_record,
    param_change_record,
    raw_frame_record,
    telemetry_records,
)
from coaxgcs.wire.events import (
    IntervalRequestResult,
    LinkLost,
    LinkRegained,
    ModeChanged,
    RateShortfall,
    StatusText,
    VehicleFound,
)
from replay.schema import EVENTS, LINK_HEALTH, META_PARAMS, META_RECORDING, TOPICS

if TYPE_CHECKING:
    from coaxgcs.link.health import LinkHealth
    from coaxgcs.link.runner import LinkRunner
    from coaxgcs.recorder.writer import Recorder
    from coaxgcs.wire.samples import Sample


def event_record(event: AnyEvent) -> dict[str, Any] | None:
    """The ``/events`` record for an event worth keeping (None for progress ticks)."""
    match event:
        case VehicleFound(sysid, compid, mav_type, autopilot):
            text = f"vehicle {sysid}/{compid} type {mav_type} autopilot {autopilot}"
            return {"kind": "vehicle_found", "text": text, "severity": 6}
        case LinkLost(silence):
            return {"kind": "link_lost", "text": f"no heartbeat for {silence:.1f} s", "severity": 4}
        case LinkRegained(outage):
            return {"kind": "link_regained", "text": f"after {outage:.1f} s", "severity": 5}
        case IntervalRequestResult(msg, hz, accepted, result):
            state = "accepted" if accepted else f"not accepted (result {result})"
            return {"kind": "interval_request", "text": f"{msg} at {hz:g} Hz {state}",
                    "severity": 6 if accepted else 4}  # fmt: skip
        case RateShortfall(msg, got, want):
            text = f"{msg} at {got:.1f} Hz, asked {want:g} Hz"
            return {"kind": "rate_shortfall", "text": text, "severity": 4}
        case StatusText(severity, text):
            return {"kind": "statustext", "text": text, "severity": severity}
        case ModeChanged(armed, custom_mode, _):
            text = f"{'armed' if armed else 'disarmed'}, custom_mode {custom_mode}"
            return {"kind": "mode", "text": text, "severity": 5}
        case SetDone() as done:
            return {"kind": "param_set", "text": done.describe(), "severity": 6 if done.ok else 4}
        case DownloadDone(_, total, missing):
            text = f"{total - len(missing)}/{total} parameters"
            return {"kind": "param_download", "text": text, "severity": 6 if not missing else 4}
    return None


class LinkRecording(LinkTap):
    """Writes what a link sees to ``recorder``: ``/mavlink/raw`` (every frame both ways, when
    ``record_raw``), the decoded telemetry topics, ``/params/changes``, ``/events``,
    ``/link/health``, and the ``coaxgcs.recording`` and parameter-snapshot metadata.

    ``sitl`` is what the recording metadata says of the vehicle ("true", "false" or "unknown":
    then a complete parameter download decides it); ``metadata`` goes into that record too.
    """

    def __init__(
        self,
        recorder: Recorder,
        *,
        sitl: str = "unknown",
        metadata: Mapping[str, str] | None = None,
        record_raw: bool = True,
    ) -> None:
        self.recorder = recorder
        for spec in TOPICS.values():  # idempotent; the link thread must never hit a refusal
            recorder.register_topic(spec)
        self.record_raw = record_raw
        self._sitl = sitl
        self._extra = dict(metadata or {})
        self._link: LinkRunner | None = None
        self._metadata: dict[str, str] | None = None
        #: ``previous_value`` of the PARAM_VALUE being handled: the link's parameter client's
        #: value, taken when the frame was read (before the client handled it).
        self._previous: float | None = None

    def attach(self, link: LinkRunner) -> LinkRecording:
        """Tap ``link``: before it starts, to miss nothing; or later (a console card's own log,
        from the link thread), when the recording metadata is written at once for the vehicle
        the link already found. Attached again after :meth:`detach`, it goes on where it was."""
        self._link = link
        link.add_tap(self)
        if link.vehicle is not None:
            self.describe(link)
        return self

    def describe(self, link: LinkRunner) -> None:
        """Write the recording metadata now, for ``link`` and the vehicle it has found (empty
        vehicle fields when none yet); once: later calls, and the vehicle's arrival, keep it."""
        self._link = link
        self._write_metadata(link.vehicle, time.time_ns())

    def detach(self) -> None:
        """Stop recording the link (unknown or detached: no-op)."""
        if self._link is not None:
            self._link.remove_tap(self)

    def on_frame(self, direction: str, msg: Any, ground_ns: int) -> None:
        if direction == "rx" and msg.get_type() == "PARAM_VALUE":
            # What the link knew before this frame (decoded: a bytewise autopilot's integer),
            # whenever this log joined: the previous value of the change it reports.
            params = self._link.params if self._link is not None else None
            known = params.values.get(msg.param_id) if params is not None else None
            self._previous = None if known is None else float(known.value)
        if not self.record_raw:
            return
        topic, record = (
            bad_frame_record(msg) if direction == "bad" else raw_frame_record(direction, msg)
        )
        self.recorder.write(topic, ground_ns, record)

    def on_message(self, msg: Any, sample: Sample | None, ground_ns: int) -> None:
        rec = self.recorder
        for topic, record in telemetry_records(msg, sample):
            rec.write(topic, ground_ns, record)
        if msg.get_type() == "PARAM_VALUE":
            topic, record = param_change_record(msg, self._previous)
            rec.write(topic, ground_ns, record)

    def on_event(self, event: AnyEvent, ground_ns: int) -> None:
        if isinstance(event, VehicleFound):
            self._write_metadata(event, ground_ns)
        if isinstance(event, DownloadDone):
            snapshot = {name: repr(v.value) for name, v in sorted(event.values.items())}
            self.recorder.add_metadata(META_PARAMS, snapshot)
            meta = self._metadata
            if meta is not None and meta.get("sitl") == "unknown" and event.complete:
                # Now known: write the record again (readers keep the last one of a name).
                meta["sitl"] = "true" if is_sitl(event.values) else "false"
                self.recorder.add_metadata(META_RECORDING, meta)
        record = event_record(event)
        if record is not None:
            self.recorder.write(EVENTS.topic, ground_ns, record)

    def on_health(self, health: LinkHealth, ground_ns: int) -> None:
        self.recorder.write(LINK_HEALTH.topic, ground_ns, health.to_record(self.recorder.dropped))

    def _write_metadata(self, vehicle: VehicleFound | None, ground_ns: int) -> None:
        if self._metadata is not None or self._link is None:
            return
        self._metadata = recording_metadata(
            connection=str(self._link.endpoint),
            vehicle=vehicle,
            started_unix_ns=ground_ns,
            sitl=self._sitl,
            signed=self._link.signing_key is not None,
            extra=self._extra,
        )
        self.recorder.add_metadata(META_RECORDING, self._metadata)


def record_link(
    link: LinkRunner,
    recorder: Recorder,
    *,
    sitl: str = "unknown",
    metadata: Mapping[str, str] | None = None,
) -> LinkRecording:
    """Attach a :class:`LinkRecording` of ``link`` into ``recorder`` (see there)."""
    return LinkRecording(recorder, sitl=sitl, metadata=metadata).attach(link)
