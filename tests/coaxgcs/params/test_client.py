"""The sans-IO parameter client against an in-memory vehicle, with a fake clock and losses."""

from __future__ import annotations

import random
from typing import Any

import pytest

from coaxgcs.params import encoding
from coaxgcs.params.client import (
    DownloadDone,
    DownloadProgress,
    ParamClient,
    ParamConfig,
    ReadDone,
    SetDone,
)
from coaxgcs.wire.codec import mavlink
from controller.params import InvalidParameter
from tests.coaxgcs.link.vehicle_frames import FrameWire

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT32 = mavlink.MAV_PARAM_TYPE_INT32


class ParamVehicle:
    """A vehicle's parameter server: answers list, read and set; refuses out-of-range sets."""

    def __init__(self, n: int = 40, loss: float = 0.0, seed: int = 1) -> None:
        self.wire = FrameWire()
        self.names = [f"P{i:03d}" for i in range(n)]
        self.values = {name: encoding.f32(i * 0.1) for i, name in enumerate(self.names)}
        self.types = {name: REAL32 for name in self.names}
        self.values["MODE"] = 2.0
        self.types["MODE"] = INT32
        self.names.append("MODE")
        self.limit = 1000.0  # |value| above is refused (the old value is echoed)
        self.loss = loss
        self.rng = random.Random(seed)
        self.sets_received = 0

    def _value(self, name: str) -> Any:
        msg = mavlink.MAVLink_param_value_message(
            name.encode(),
            self.values[name],
            self.types[name],
            len(self.names),
            self.names.index(name),
        )
        return self.wire.carry(msg)

    def handle(self, msgs: list[Any]) -> list[Any]:
        out = []
        for m in msgs:
            if self.rng.random() < self.loss:
                continue  # the request is lost
            kind = m.get_type()
            if kind == "PARAM_REQUEST_LIST":
                out += [self._value(n) for n in self.names]
            elif kind == "PARAM_REQUEST_READ":
                name = m.param_id if m.param_index < 0 else self.names[m.param_index]
                if name in self.values:
                    out.append(self._value(name))
            elif kind == "PARAM_SET" and m.param_id in self.values:
                self.sets_received += 1
                if abs(m.param_value) <= self.limit:
                    self.values[m.param_id] = encoding.f32(m.param_value)
                out.append(self._value(m.param_id))
        return [r for r in out if self.rng.random() >= self.loss]  # replies lost too


def _run(client: ParamClient, vehicle: ParamVehicle, until: float, dt: float = 0.02) -> list[Any]:
    events: list[Any] = []
    t = 0.0
    while t < until:
        for reply in vehicle.handle(client.take_outgoing()):
            events += client.receive(reply, t)
        events += client.poll(t)
        if not client.busy and not client._outgoing:
            break
        t += dt
    return events


def test_download_all_with_progress() -> None:
    vehicle = ParamVehicle(n=40)
    client = ParamClient((1, 1))
    client.download(0.0)
    events = _run(client, vehicle, 5.0)
    progress = [e for e in events if isinstance(e, DownloadProgress)]
    assert [p.received for p in progress] == list(range(1, 42))
    (done,) = [e for e in events if isinstance(e, DownloadDone)]
    assert done.complete and done.total == 41
    assert {k: v.value for k, v in done.values.items()} == vehicle.values


def test_download_recovers_lost_values_by_index() -> None:
    vehicle = ParamVehicle(n=200, loss=0.3, seed=7)
    client = ParamClient((1, 1))
    client.download(0.0)
    events = _run(client, vehicle, 60.0)
    (done,) = [e for e in events if isinstance(e, DownloadDone)]
    assert done.complete, done.missing
    assert {k: v.value for k, v in done.values.items()} == vehicle.values


def test_download_of_a_silent_vehicle_ends_incomplete() -> None:
    vehicle = ParamVehicle(loss=1.0)
    client = ParamClient((1, 1), ParamConfig(attempts=3, list_idle_s=0.5))
    client.download(0.0)
    events = _run(client, vehicle, 10.0)
    (done,) = [e for e in events if isinstance(e, DownloadDone)]
    assert not done.complete and done.total == 0


def test_set_verified_by_read_back() -> None:
    vehicle = ParamVehicle()
    client = ParamClient((1, 1))
    client.set("P001", 12.3456789, 0.0)
    (done,) = [e for e in _run(client, vehicle, 2.0) if isinstance(e, SetDone)]
    assert done.ok and done.attempts == 1 and done.reason == "verified"
    assert done.actual == encoding.f32(12.3456789)
    assert vehicle.values["P001"] == encoding.f32(12.3456789)


def test_refused_set_is_a_failure_by_name_with_the_value_kept() -> None:
    vehicle = ParamVehicle()
    client = ParamClient((1, 1), ParamConfig(attempts=5, refused_attempts=2))
    client.set("P002", 5000.0, 0.0)
    (done,) = [e for e in _run(client, vehicle, 5.0) if isinstance(e, SetDone)]
    assert not done.ok and done.name == "P002"
    assert done.actual == pytest.approx(0.2) and "refused" in done.reason
    # the same other value twice is a refusal: no need to spend every attempt
    assert done.attempts == 2 and vehicle.sets_received == 2
    assert "P002" in done.describe()


def test_set_with_no_reply_retries_on_timeout_then_fails() -> None:
    vehicle = ParamVehicle(loss=1.0)
    client = ParamClient((1, 1), ParamConfig(attempts=4, timeout_s=0.5))
    client.set("P003", 1.0, 0.0)
    events = _run(client, vehicle, 10.0, dt=0.05)
    (done,) = [e for e in events if isinstance(e, SetDone)]
    assert not done.ok and done.actual is None and done.attempts == 4
    assert "no PARAM_VALUE after 4 attempts" in done.reason


def test_many_sets_over_a_lossy_link_all_verified() -> None:
    vehicle = ParamVehicle(n=60, loss=0.25, seed=3)
    client = ParamClient((1, 1), ParamConfig(attempts=10, timeout_s=0.2))
    wanted = {f"P{i:03d}": 100.0 + i / 7 for i in range(60)}
    for name, value in wanted.items():
        client.set(name, value, 0.0)
    events = _run(client, vehicle, 60.0)
    results = {e.name: e for e in events if isinstance(e, SetDone)}
    assert set(results) == set(wanted)
    assert all(r.ok for r in results.values()), [r for r in results.values() if not r.ok]
    assert any(r.attempts > 1 for r in results.values())  # losses did happen and were retried
    assert all(vehicle.values[n] == encoding.f32(v) for n, v in wanted.items())


def test_read_one_and_unknown_name_times_out() -> None:
    vehicle = ParamVehicle()
    client = ParamClient((1, 1), ParamConfig(attempts=2, timeout_s=0.3))
    client.read("MODE", 0.0)
    client.read("NOPE", 0.0)
    events = [e for e in _run(client, vehicle, 5.0) if isinstance(e, ReadDone)]
    by_name = {e.name: e for e in events}
    assert by_name["MODE"].value is not None and by_name["MODE"].value.value == 2.0
    assert by_name["MODE"].value.param_type == INT32
    assert by_name["NOPE"].value is None


def test_replies_from_another_component_are_ignored() -> None:
    client = ParamClient((1, 1))
    client.set("P001", 3.0, 0.0)
    other = FrameWire(system_id=1, component_id=154)
    echo = other.carry(mavlink.MAVLink_param_value_message(b"P001", 3.0, REAL32, 1, 0))
    assert client.receive(echo, 0.1) == []


def test_px4_bytewise_integers_round_trip() -> None:
    wire = encoding.encode(1234567, INT32, bytewise=True)
    assert wire != 1234567.0
    assert encoding.decode(wire, INT32, bytewise=True) == 1234567
    assert encoding.decode(7.0, INT32, bytewise=False) == 7.0


def test_bad_names_refused() -> None:
    client = ParamClient((1, 1))
    with pytest.raises(InvalidParameter, match="parameter id"):
        client.set("A_NAME_LONGER_THAN_16", 1.0, 0.0)
