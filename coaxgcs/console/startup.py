"""What the console starts, in order, as the splash lists it (no I/O, nothing heavy imported:
the splash is drawn from it before the engine's modules are loaded)."""

from __future__ import annotations

from pathlib import Path

#: The engine's own process (see :mod:`coaxgcs.console.remote`).
ENGINE_PROCESS_STEP = "the console engine in its own process"


def engine_steps(connect: str | None, log_dir: Path | str) -> list[str]:
    """The steps of :meth:`coaxgcs.console.engine.Engine.start`: the built-in SITL (without
    ``connect``), the recorder, the link."""
    steps = [] if connect else ["the built-in SITL on a free loopback port"]
    steps.append(f"the recorder in {log_dir}")
    steps.append(f"the link to {connect or 'the SITL'}")
    return steps
