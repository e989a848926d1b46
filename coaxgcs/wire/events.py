"""What the link protocol reports to whoever drives it (the runner, a session, the TUI)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class VehicleFound:
    """The first heartbeat of the vehicle this link talks to."""

    system_id: int
    component_id: int
    mav_type: int
    autopilot: int


@dataclass(frozen=True)
class LinkLost:
    """No heartbeat from the vehicle for ``silence_s``."""

    silence_s: float


@dataclass(frozen=True)
class LinkRegained:
    """The vehicle's heartbeat is back after a loss (``outage_s`` long)."""

    outage_s: float


@dataclass(frozen=True)
class IntervalRequestResult:
    """The vehicle's answer to SET_MESSAGE_INTERVAL for ``message`` (result None: no answer)."""

    message: str
    rate_hz: float
    accepted: bool
    result: int | None


@dataclass(frozen=True)
class RateShortfall:
    """A requested message arrives slower than asked (``achieved_hz`` < tolerance * wanted)."""

    message: str
    achieved_hz: float
    requested_hz: float


@dataclass(frozen=True)
class StatusText:
    """A STATUSTEXT from the vehicle."""

    severity: int
    text: str


@dataclass(frozen=True)
class ModeChanged:
    """The vehicle's armed state or custom mode changed (seen in its heartbeat)."""

    armed: bool
    custom_mode: int
    base_mode: int


LinkEvent = (
    VehicleFound
    | LinkLost
    | LinkRegained
    | IntervalRequestResult
    | RateShortfall
    | StatusText
    | ModeChanged
)
