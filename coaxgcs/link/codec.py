"""The one place that imports pymavlink.

pymavlink chooses MAVLink 1 or 2 and the dialect from the environment at its first import, and
receiving a MAVLink 2 frame otherwise flips process-global state; so the environment is fixed
here, before the import, and every other module takes ``mavlink`` and ``mavutil`` from here.
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"
os.environ["MAVLINK_DIALECT"] = "common"

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

__all__ = ["mavlink", "mavutil"]
