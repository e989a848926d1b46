"""pymavlink, imported once with its process-wide set-up: MAVLink 2 and ArduPilot's dialect.

pymavlink chooses MAVLink 1 or 2 and the dialect from the environment at its first import, and
receiving a MAVLink 2 frame otherwise flips process-global state. Every module that needs
pymavlink takes it from here, so whichever is imported first the process gets the same
pymavlink: the ground station through :mod:`coaxgcs.wire.codec` (coaxgcs may import replay,
replay may not import coaxgcs), the foreign-log readers through :mod:`replay.foreign`. The
layering contracts in ``pyproject.toml`` allow no other importer.

The dialect is ``ardupilotmega``, a superset of common: with common, ArduPilot's own messages
in a ``.tlog`` (AHRS, AHRS2, MEMINFO, SIMSTATE, WIND, EKF_STATUS_REPORT, ...) come out as bad
data and are lost.
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"
os.environ["MAVLINK_DIALECT"] = "ardupilotmega"

from pymavlink import DFReader, mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

__all__ = ["DFReader", "mavlink", "mavutil"]
