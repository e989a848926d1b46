"""A pass that read everything waiting goes on to wait for the next frame at once, instead of
running one more pass that reads nothing first (a vehicle sending ATTITUDE ahead of the rest
of its tick made every control cycle two such empty passes). A pass cut short by its bound
does not wait: frames are still waiting."""

from __future__ import annotations

from typing import Any

import pytest

from coaxgcs.link import runner as link_runner
from coaxgcs.link.runner import LinkRunner
from tests.coaxgcs.link.test_tap_hold import _att, link_and_vehicle

pytestmark = pytest.mark.e2e  # real UDP sockets on loopback

__all__ = ["link_and_vehicle"]  # the fixture, shared with test_tap_hold


def _waits_in_one_pass(link: LinkRunner, monkeypatch: pytest.MonkeyPatch) -> list[float]:
    waits: list[float] = []
    real = link._wait_readable

    def wait(timeout_s: float) -> None:
        waits.append(timeout_s)
        real(timeout_s)

    monkeypatch.setattr(link, "_wait_readable", wait)
    link._step()
    return waits


def test_a_drained_pass_waits_for_the_next_frame(
    link_and_vehicle: tuple[LinkRunner, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    link, (sock, wire) = link_and_vehicle
    seen: list[str] = []
    link.add_listener(lambda msg, _ns: seen.append(msg.get_type()))
    sock.send(b"".join(wire._pack(m) for m in [_att(10), _att(20)]))
    link._wait_readable(5.0)
    assert _waits_in_one_pass(link, monkeypatch) == [link.config.idle_wait_s]
    assert seen == ["ATTITUDE", "ATTITUDE"]  # both read and handled in that pass


def test_a_pass_cut_short_by_its_bound_does_not_wait(
    link_and_vehicle: tuple[LinkRunner, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    link, (sock, wire) = link_and_vehicle
    monkeypatch.setattr(link_runner, "MAX_PASS_MESSAGES", 1)
    sock.send(b"".join(wire._pack(m) for m in [_att(10), _att(20)]))
    link._wait_readable(5.0)
    assert _waits_in_one_pass(link, monkeypatch) == []  # one frame still waiting
    assert _waits_in_one_pass(link, monkeypatch) == []  # cut short again (it cannot know)
    assert _waits_in_one_pass(link, monkeypatch) == [link.config.idle_wait_s]  # nothing left
