"""The SITL's flight modes: defined by the vehicle contract (:mod:`coaxgcs.contract.modes`),
re-exported here for code that still imports them from the SITL."""

from __future__ import annotations

from coaxgcs.contract.modes import (
    CONTROLLED_MODES,
    FORCE_ARM_MAGIC,
    MODE_HOLD,
    MODE_NAMES,
    MODE_NEUTRAL,
    MODE_OFFBOARD,
    MODE_ONBOARD_ATTITUDE,
)

__all__ = [
    "CONTROLLED_MODES",
    "FORCE_ARM_MAGIC",
    "MODE_HOLD",
    "MODE_NAMES",
    "MODE_NEUTRAL",
    "MODE_OFFBOARD",
    "MODE_ONBOARD_ATTITUDE",
]
