"""The parameter protocol as a sans-IO state machine: download all, read one, set and verify.

Like :class:`coaxgcs.link.protocol.LinkProtocol`, :class:`ParamClient` takes decoded PARAM_VALUE
messages and the time (``receive``, ``poll``), returns events, and leaves the messages to send in
:meth:`ParamClient.take_outgoing`. Lost requests and lost replies are both handled by timeouts and
retries; nothing here waits.

- Download: PARAM_REQUEST_LIST, then the indices still missing are asked one by one
  (PARAM_REQUEST_READ by index) whenever the stream goes quiet, until ``attempts`` rounds in a
  row bring nothing new.
- Read: PARAM_REQUEST_READ by name, retried on timeout.
- Set: PARAM_SET, then the PARAM_VALUE the vehicle answers with must equal the value sent within
  float32 precision. No answer: sent again, up to ``attempts`` times. Another value: the vehicle
  refused it (it answers with the value it kept); a set is a success only when verified.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from coaxgcs.params import encoding
from coaxgcs.wire.codec import mavlink
from controller.params import InvalidParameter

#: PARAM_VALUE.param_index when the vehicle does not say.
NO_INDEX = 65535


@dataclass(frozen=True)
class ParamConfig:
    """Timeouts (s) and retries of parameter operations."""

    timeout_s: float = 0.5  # for one PARAM_SET or PARAM_REQUEST_READ answer
    list_idle_s: float = 0.75  # a PARAM_REQUEST_LIST stream that is quiet this long is over
    attempts: int = 5
    #: Sends of a value the vehicle answered with another one: the first may have crossed a
    #: late echo of an older value; a second identical answer is a refusal.
    refused_attempts: int = 2
    max_in_flight: int = 8  # sets and reads sent without waiting for the previous answer
    #: PX4 sends integers bytewise; ArduPilot and the coaxial SITL cast them.
    bytewise: bool = False

    def __post_init__(self) -> None:
        if not self.timeout_s > 0:
            raise InvalidParameter("timeout_s", "expected a positive time")
        if not self.list_idle_s > 0:
            raise InvalidParameter("list_idle_s", "expected a positive time")
        if self.attempts < 1:
            raise InvalidParameter("attempts", "expected at least 1")
        if self.refused_attempts < 1:
            raise InvalidParameter("refused_attempts", "expected at least 1")
        if self.max_in_flight < 1:
            raise InvalidParameter("max_in_flight", "expected at least 1")


@dataclass(frozen=True)
class ParamValue:
    """A parameter as the vehicle reported it."""

    name: str
    value: float
    param_type: int
    index: int


@dataclass(frozen=True)
class DownloadProgress:
    """``received`` of ``total`` parameters are in (total 0 while unknown)."""

    received: int
    total: int


@dataclass(frozen=True)
class DownloadDone:
    """The download ended; ``missing`` lists indices never received (empty: complete)."""

    values: dict[str, ParamValue]
    total: int
    missing: tuple[int, ...]

    @property
    def complete(self) -> bool:
        """Every parameter the vehicle announced was received."""
        return not self.missing and self.total > 0


@dataclass(frozen=True)
class ReadDone:
    """The answer to a read; ``value`` None after every attempt timed out."""

    name: str
    value: ParamValue | None


@dataclass(frozen=True)
class SetDone:
    """The outcome of one set. ``ok`` only when the read-back equals ``requested``."""

    name: str
    requested: float
    actual: float | None  # what the vehicle reported last (None: never answered)
    ok: bool
    attempts: int
    reason: str  # "verified", or why not

    def describe(self) -> str:
        """One line naming the parameter and what happened."""
        if self.ok:
            return f"{self.name} = {self.requested:g} verified"
        return f"{self.name}: {self.reason}"


ParamEvent = DownloadProgress | DownloadDone | ReadDone | SetDone


@dataclass
class _Pending:
    kind: str  # "set" or "read"
    name: str
    value: float = 0.0
    param_type: int = mavlink.MAV_PARAM_TYPE_REAL32
    attempts: int = 0
    sent_at: float | None = None
    actual: float | None = None
    mismatches: int = 0


@dataclass
class _Download:
    total: int = 0
    received: dict[int, str] = field(default_factory=dict)
    last_activity: float = 0.0
    rounds: int = 0  # re-request rounds in a row that brought nothing new
    asked_missing_at: float | None = None
    received_before_round: int = 0


class ParamClient:
    """Parameters of one vehicle component, and the operations in progress on them."""

    def __init__(self, target: tuple[int, int], config: ParamConfig | None = None) -> None:
        self.target = target
        self.config = config or ParamConfig()
        #: Every value seen so far (download, reads, set echoes, unsolicited broadcasts).
        self.values: dict[str, ParamValue] = {}
        self.total: int = 0
        self._outgoing: list[Any] = []
        self._queue: list[_Pending] = []  # not yet sent
        self._in_flight: list[_Pending] = []
        self._download: _Download | None = None

    # ------------------------------------------------------------------ requests

    def download(self, now: float) -> None:
        """Start downloading every parameter (a previous download is restarted)."""
        self._download = _Download(last_activity=now)
        self._send(mavlink.MAVLink_param_request_list_message(*self.target))

    def read(self, name: str, now: float) -> None:
        """Ask for one parameter by name; a :class:`ReadDone` follows."""
        self.check_name(name)
        self._queue.append(_Pending("read", name))
        self._pump(now)

    def set(self, name: str, value: float, now: float, param_type: int | None = None) -> None:
        """Set one parameter; a :class:`SetDone` follows. The type defaults to the known one."""
        self.check_name(name)
        known = self.values.get(name)
        if param_type is None:
            param_type = known.param_type if known else mavlink.MAV_PARAM_TYPE_REAL32
        self._queue.append(_Pending("set", name, float(value), param_type))
        self._pump(now)

    @property
    def busy(self) -> bool:
        """Operations are queued or waiting for answers, or a download is running."""
        return bool(self._queue or self._in_flight or self._download)

    def take_outgoing(self) -> list[Any]:
        """Messages to send, in order; the list is handed over."""
        out, self._outgoing = self._outgoing, []
        return out

    # ------------------------------------------------------------------ inputs

    def receive(self, msg: Any, now: float) -> list[ParamEvent]:
        """A decoded message from the vehicle (anything but PARAM_VALUE is ignored)."""
        if msg.get_type() != "PARAM_VALUE":
            return []
        if (msg.get_srcSystem(), msg.get_srcComponent()) != self.target:
            return []
        pv = ParamValue(
            name=msg.param_id,
            value=encoding.decode(msg.param_value, msg.param_type, self.config.bytewise),
            param_type=msg.param_type,
            index=msg.param_index,
        )
        self.values[pv.name] = pv
        if msg.param_count and msg.param_count != NO_INDEX:
            self.total = msg.param_count
        events: list[ParamEvent] = []
        events.extend(self._settle(pv, now))
        dl = self._download
        if dl is not None and pv.index != NO_INDEX:
            dl.total = self.total
            if pv.index not in dl.received:
                dl.received[pv.index] = pv.name
                dl.last_activity = now
                events.append(DownloadProgress(len(dl.received), dl.total))
            if dl.total and len(dl.received) >= dl.total:
                events.append(self._finish_download())
        self._pump(now)
        return events

    def poll(self, now: float) -> list[ParamEvent]:
        """Let time pass: retries, give-ups, the end of a quiet download."""
        events: list[ParamEvent] = []
        for op in list(self._in_flight):
            if op.sent_at is not None and now - op.sent_at >= self.config.timeout_s:
                if op.attempts >= self.config.attempts:
                    self._in_flight.remove(op)
                    events.append(self._give_up(op))
                else:
                    self._transmit(op, now)
        dl = self._download
        if dl is not None:
            quiet_since = max(dl.last_activity, dl.asked_missing_at or dl.last_activity)
            if now - quiet_since >= self.config.list_idle_s:
                missing = self._missing(dl)
                if len(dl.received) > dl.received_before_round:
                    dl.rounds = 0  # the last round brought values: keep going
                dl.received_before_round = len(dl.received)
                if (dl.total and not missing) or dl.rounds >= self.config.attempts:
                    events.append(self._finish_download())
                elif not dl.total:
                    # Not a single answer yet: the request itself may have been lost.
                    dl.rounds += 1
                    dl.asked_missing_at = now
                    self._send(mavlink.MAVLink_param_request_list_message(*self.target))
                else:
                    dl.rounds += 1
                    dl.asked_missing_at = now
                    for index in missing:
                        self._send(
                            mavlink.MAVLink_param_request_read_message(*self.target, b"", index)
                        )
        self._pump(now)
        return events

    # ------------------------------------------------------------------ internals

    @staticmethod
    def check_name(name: str) -> None:
        """Refuse (:class:`InvalidParameter`) what cannot be a MAVLink parameter id."""
        if not name or len(name) > 16 or not name.isascii():
            raise InvalidParameter("name", f"{name!r} is not a MAVLink parameter id (1-16 ASCII)")

    def _send(self, msg: Any) -> None:
        self._outgoing.append(msg)

    def _pump(self, now: float) -> None:
        while self._queue and len(self._in_flight) < self.config.max_in_flight:
            op = self._queue.pop(0)
            # One operation per name at a time: answers carry only the name.
            if any(o.name == op.name for o in self._in_flight):
                self._queue.insert(0, op)
                break
            self._in_flight.append(op)
            self._transmit(op, now)

    def _transmit(self, op: _Pending, now: float) -> None:
        op.attempts += 1
        op.sent_at = now
        if op.kind == "set":
            wire = encoding.encode(op.value, op.param_type, self.config.bytewise)
            self._send(
                mavlink.MAVLink_param_set_message(
                    *self.target, op.name.encode("ascii"), wire, op.param_type
                )
            )
        else:
            self._send(
                mavlink.MAVLink_param_request_read_message(
                    *self.target, op.name.encode("ascii"), -1
                )
            )

    def _settle(self, pv: ParamValue, now: float) -> list[ParamEvent]:
        op = next((o for o in self._in_flight if o.name == pv.name), None)
        if op is None:
            return []
        if op.kind == "read":
            self._in_flight.remove(op)
            return [ReadDone(pv.name, pv)]
        op.actual = pv.value
        if encoding.same_value(op.value, pv.value):
            self._in_flight.remove(op)
            return [SetDone(op.name, op.value, pv.value, True, op.attempts, "verified")]
        # The vehicle answered with another value: it refused ours (or this is a late echo of
        # an older value). Asking again costs little and settles which.
        op.mismatches += 1
        if op.mismatches >= self.config.refused_attempts or op.attempts >= self.config.attempts:
            self._in_flight.remove(op)
            return [self._give_up(op)]
        self._transmit(op, now)
        return []

    def _give_up(self, op: _Pending) -> ParamEvent:
        if op.kind == "read":
            return ReadDone(op.name, None)
        if op.actual is None:
            reason = f"no PARAM_VALUE after {op.attempts} attempts"
        else:
            reason = f"refused: sent {op.value:g}, vehicle reports {op.actual:g}"
        return SetDone(op.name, op.value, op.actual, False, op.attempts, reason)

    def _missing(self, dl: _Download) -> list[int]:
        return [i for i in range(dl.total) if i not in dl.received]

    def _finish_download(self) -> DownloadDone:
        dl = self._download
        assert dl is not None
        self._download = None
        values = {name: self.values[name] for name in dl.received.values() if name in self.values}
        return DownloadDone(values, dl.total, tuple(self._missing(dl)))
