"""What crosses the MAVLink link, pure (no sockets, no threads, no clocks).

:mod:`.codec` (the only pymavlink importer, through ``replay.mavlink``), :mod:`.samples` (typed
telemetry, decoded once) and :mod:`.events` (what the link reports). It sits below
:mod:`coaxgcs.link`, :mod:`coaxgcs.params` and :mod:`coaxgcs.recorder`, which all import it, so
the link runner can use the parameter client and the recorder without an import cycle.
"""
