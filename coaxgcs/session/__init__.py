"""Flight tests: step cards, the session state machine, the off-board loop and their runner.

Pure parts (no sockets, no clocks): :mod:`.card` (cards as validated frozen dataclasses),
:mod:`.timeline` (the reference as a function of time), :mod:`.events` and :mod:`.machine`
(the sans-IO session), :mod:`.offboard` (one ATTITUDE in, one guarded command out). The shell:
:mod:`.runner` (drives both over a :class:`coaxgcs.link.runner.LinkRunner`), :mod:`.checks`
(preflight checks with parameter traffic), :mod:`.flight` (a whole flight from config),
:mod:`.topics` (the session's MCAP topics).
"""
