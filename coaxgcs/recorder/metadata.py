"""The ``coaxgcs.recording`` metadata record of a log: one definition for every writer.

The link runner writes it when the vehicle is found, and a console card run when it opens the
card's own log; both call :func:`recording_metadata` so the two logs describe themselves alike.
"""

from __future__ import annotations

import socket
from collections.abc import Mapping
from typing import Protocol

from coaxgcs import __version__


class VehicleIdentity(Protocol):
    """What the record says about the vehicle (the link's ``VehicleFound`` has these)."""

    @property
    def system_id(self) -> int: ...
    @property
    def component_id(self) -> int: ...
    @property
    def mav_type(self) -> int: ...
    @property
    def autopilot(self) -> int: ...


def recording_metadata(
    *,
    connection: str,
    vehicle: VehicleIdentity | None,
    started_unix_ns: int,
    sitl: str = "unknown",
    signed: bool | None = None,
    extra: Mapping[str, object] | None = None,
) -> dict[str, str]:
    """The record's fields, every value a string (MCAP metadata is string to string).

    ``vehicle`` None (not yet found) leaves its four fields empty; ``signed`` None leaves the
    ``signed`` field out (the writer does not know); ``extra`` fields come last and win.
    """
    fields: dict[str, object] = {
        "software_version": __version__,
        "connection": connection,
        "vehicle_system_id": vehicle.system_id if vehicle else "",
        "vehicle_component_id": vehicle.component_id if vehicle else "",
        "vehicle_type": vehicle.mav_type if vehicle else "",
        "vehicle_autopilot": vehicle.autopilot if vehicle else "",
        "sitl": sitl,
        "started_unix_ns": started_unix_ns,
        "host": socket.gethostname(),
    }
    if signed is not None:
        fields["signed"] = "true" if signed else "false"
    fields.update(extra or {})
    return {k: str(v) for k, v in fields.items()}
