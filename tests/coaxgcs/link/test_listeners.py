"""Listeners and event subscribers come and go on a live runner (a console runs many cards on
one link): removal is by equality, leaves the others alone, and never costs another listener
its message, even when done from inside a dispatch."""

from __future__ import annotations

import queue
from typing import Any

from coaxgcs.link.protocol import LinkConfig
from coaxgcs.link.runner import LinkRunner
from tests.coaxgcs.link.vehicle_frames import FrameWire


class Counter:
    def __init__(self) -> None:
        self.seen: list[str] = []

    def on_message(self, msg: Any, _ground_ns: int) -> None:
        self.seen.append(msg.get_type())


def _runner() -> LinkRunner:
    # Never started: messages are fed to the link thread's handler directly, from this thread.
    return LinkRunner("udpin:127.0.0.1:14550", link_config=LinkConfig(intervals_hz={}))


def test_bound_method_listener_is_removed_by_equality_and_others_keep_hearing() -> None:
    link, wire = _runner(), FrameWire()
    a, b = Counter(), Counter()
    link.add_listener(a.on_message)
    link.add_listener(b.on_message)
    assert link.listener_count == 2
    link._on_message(wire.heartbeat(), 0.0)
    # a fresh bound-method object, as FlightRunner passes it: equal, not identical
    link.remove_listener(a.on_message)
    link.remove_listener(a.on_message)  # twice: no-op, and b stays
    assert link.listener_count == 1
    link._on_message(wire.attitude(10), 0.01)
    assert a.seen == ["HEARTBEAT"]
    assert b.seen == ["HEARTBEAT", "ATTITUDE"]


def test_a_listener_removing_itself_mid_dispatch_does_not_skip_the_next_one() -> None:
    link, wire = _runner(), FrameWire()
    later = Counter()

    def once(msg: Any, _ns: int) -> None:
        link.remove_listener(once)

    link.add_listener(once)
    link.add_listener(later.on_message)
    link._on_message(wire.heartbeat(), 0.0)
    # with an in-place list.remove the loop would have stepped over ``later`` here
    assert later.seen == ["HEARTBEAT"]
    assert link.listener_count == 1


def test_unsubscribed_queue_gets_nothing_more_and_the_other_queue_everything() -> None:
    link, wire = _runner(), FrameWire()
    gone, kept = link.subscribe(), link.subscribe()
    assert link.subscriber_count == 2
    link._on_message(wire.heartbeat(), 0.0)  # VehicleFound and ModeChanged
    link.unsubscribe(gone)
    link.unsubscribe(gone)
    assert link.subscriber_count == 1
    link._on_message(wire.heartbeat(armed=True), 0.1)  # ModeChanged

    def drain(q: queue.SimpleQueue[Any]) -> list[str]:
        out = []
        while not q.empty():
            out.append(type(q.get_nowait()[1]).__name__)
        return out

    assert drain(gone) == ["VehicleFound", "ModeChanged"]
    assert drain(kept) == ["VehicleFound", "ModeChanged", "ModeChanged"]
