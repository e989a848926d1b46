"""System identification from flight logs: inertia, actuator lag and delay per axis.

::

    import replay
    from replay.sysid import identify
    result = identify(replay.load("sysid.mcap"), "roll")
    J, T, tau = result.fit.params      # kg·m², s, s (torque input)
    result.fit.std, result.vaf_pct     # one-sigma uncertainties, time-domain check

Modules, in the order the data flows: :mod:`.segments` (which stretches of the log),
:mod:`.signals` (input and rate on one grid), :mod:`.response` (Welch frequency response and
coherence), :mod:`.model` and :mod:`.fit` (the low-order models and their weighted least
squares), :mod:`.identify` (the whole chain and the time-domain check), :mod:`.figures`
(Bode and time plots, CSV).
"""

from replay.sysid.errors import SysidError
from replay.sysid.fit import ModelFit
from replay.sysid.identify import AxisIdentification, TimeCheck, identify
from replay.sysid.response import FrequencyResponse
from replay.sysid.segments import Segment, find_segments
from replay.sysid.signals import PwmMap

__all__ = [
    "AxisIdentification",
    "FrequencyResponse",
    "ModelFit",
    "PwmMap",
    "Segment",
    "SysidError",
    "TimeCheck",
    "find_segments",
    "identify",
]
