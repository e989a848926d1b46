"""The one ``coaxgcs.recording`` metadata definition (link runner and console card runs)."""

from __future__ import annotations

import socket

from coaxgcs import __version__
from coaxgcs.recorder.metadata import recording_metadata
from coaxgcs.wire.events import VehicleFound


def test_the_record_names_the_vehicle_link_and_host_as_strings() -> None:
    meta = recording_metadata(
        connection="udpin:127.0.0.1:14550",
        vehicle=VehicleFound(1, 1, 13, 12),
        started_unix_ns=123,
        sitl="true",
        signed=False,
        extra={"operator": "d", "sitl_seed": 7},
    )
    assert meta == {
        "software_version": __version__,
        "connection": "udpin:127.0.0.1:14550",
        "vehicle_system_id": "1",
        "vehicle_component_id": "1",
        "vehicle_type": "13",
        "vehicle_autopilot": "12",
        "sitl": "true",
        "started_unix_ns": "123",
        "host": socket.gethostname(),
        "signed": "false",
        "operator": "d",
        "sitl_seed": "7",
    }
    assert list(meta)[-3:] == ["signed", "operator", "sitl_seed"]  # extra fields come last


def test_no_vehicle_yet_leaves_its_fields_empty_and_unknown_signing_out() -> None:
    meta = recording_metadata(connection="tcp:h:1", vehicle=None, started_unix_ns=5)
    assert meta["vehicle_system_id"] == meta["vehicle_autopilot"] == ""
    assert meta["sitl"] == "unknown" and "signed" not in meta
