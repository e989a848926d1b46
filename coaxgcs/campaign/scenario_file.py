"""Write a :class:`~controller.scenario.Scenario` as a complete scenario TOML file, so one run of
a campaign can be re-run alone with ``coaxgcs sim`` (every key stated; ``sample_time_s`` left out
because ``dt_s`` sets it)."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from controller.scenario import Scenario


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def _emit(table: Mapping[str, Any], prefix: str, out: list[str]) -> None:
    subtables = []
    for k, v in table.items():
        if isinstance(v, Mapping):
            subtables.append((k, v))
        else:
            out.append(f"{k} = {_value(v)}")
    for k, v in subtables:
        name = f"{prefix}.{k}" if prefix else k
        out.append("")
        out.append(f"[{name}]")
        _emit(v, name, out)


def scenario_toml(scenario: Scenario) -> str:
    """The TOML text of ``scenario``."""
    data = dataclasses.asdict(scenario)
    data["controller"].pop("sample_time_s", None)
    lines = [f"# Written by coaxgcs campaign --only: the complete scenario of {scenario.name}."]
    _emit(data, "", lines)
    return "\n".join(lines) + "\n"


def write_scenario(scenario: Scenario, path: Path) -> Path:
    """Write :func:`scenario_toml` to ``path``."""
    path.write_text(scenario_toml(scenario))
    return path
