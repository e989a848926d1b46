"""Campaign files (``configs/campaigns/*.toml``) into :class:`controller.campaign.Campaign`.

Layout::

    name = "robustness"              # default: the file's stem
    description = "..."
    scenario = "../scenarios/paper-disturbance.toml"   # relative to this file
    controllers = ["proposed", "eso_ltv_mpc/riccati"]
    runs = 1000                      # random runs, or runs per grid point
    seed = 15

    [base]                           # optional: keys of the scenario to override
    duration_s = 10.0

    [vary.inertia_scale]             # random: uniform (low, high), normal (mean, std[, low,
    dist = "uniform"                 #   high]) or choice (values), per axis independently
    low = 0.7
    high = 1.3
    axes = ["roll", "pitch", "yaw"]  # default: all three (per-axis parameters only)

    [grid.x0_angle_rad]              # grid: values = [...] or linspace = [start, stop, n]
    axes = ["roll"]
    linspace = [-1.0, 1.0, 21]

    [criteria]                       # controller.campaign.Criteria
    settling_5pct_s_max = 2.0

Every error names the file and the dotted key and says what was expected.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from coaxgcs.config import from_mapping, load_scenario, merged_tables, read_toml
from coaxgcs.errors import ConfigError
from controller.campaign import (
    Campaign,
    Criteria,
    GridParameter,
    RandomParameter,
)
from controller.params import InvalidParameter
from controller.scenario import Scenario

_TOP_KEYS = {
    "name",
    "description",
    "scenario",
    "controllers",
    "runs",
    "seed",
    "base",
    "vary",
    "grid",
    "criteria",
}
_RANDOM_KEYS = {"dist", "low", "high", "mean", "std", "values", "axes"}
_GRID_KEYS = {"values", "linspace", "axes"}


def _number(path: Path, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(path, key, f"expected a number, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(path, key, f"expected a finite number, got {value!r}")
    return float(value)


def _numbers(path: Path, key: str, value: Any) -> tuple[float, ...]:
    if not isinstance(value, list):
        raise ConfigError(path, key, f"expected a list of numbers, got {value!r}")
    return tuple(_number(path, f"{key}[{i}]", v) for i, v in enumerate(value))


def _axes(path: Path, key: str, table: Mapping[str, Any]) -> dict[str, Any]:
    if "axes" not in table:
        return {}
    axes = table["axes"]
    if not isinstance(axes, list) or not all(isinstance(a, str) for a in axes):
        raise ConfigError(path, f"{key}.axes", f"expected a list of axis names, got {axes!r}")
    return {"axes": tuple(axes)}


def _table(path: Path, key: str, value: Any) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ConfigError(path, key, f"expected a table, got {value!r}")
    return value


def _unknown(path: Path, key: str, table: Mapping[str, Any], known: set[str]) -> None:
    for k in table:
        if k not in known:
            where = f"{key}.{k}" if key else k
            raise ConfigError(
                path, where, f"unknown key (expected one of: {', '.join(sorted(known))})"
            )


def _random(path: Path, name: str, table: Mapping[str, Any]) -> RandomParameter:
    key = f"vary.{name}"
    _unknown(path, key, table, _RANDOM_KEYS)
    dist = table.get("dist")
    if dist not in ("uniform", "normal", "choice"):
        raise ConfigError(path, f"{key}.dist", f"expected uniform, normal or choice, got {dist!r}")
    kw: dict[str, Any] = {"name": name, "dist": dist, **_axes(path, key, table)}
    for k in ("low", "high", "mean", "std"):
        if k in table:
            kw[k] = _number(path, f"{key}.{k}", table[k])
    if "values" in table:
        kw["values"] = _numbers(path, f"{key}.values", table["values"])
    return RandomParameter(**kw)


def _grid(path: Path, name: str, table: Mapping[str, Any]) -> GridParameter:
    key = f"grid.{name}"
    _unknown(path, key, table, _GRID_KEYS)
    if ("values" in table) == ("linspace" in table):
        raise ConfigError(path, key, "expected exactly one of values or linspace")
    if "values" in table:
        values = _numbers(path, f"{key}.values", table["values"])
    else:
        ls = _numbers(path, f"{key}.linspace", table["linspace"])
        if len(ls) != 3 or ls[2] != int(ls[2]) or ls[2] < 1:
            raise ConfigError(
                path, f"{key}.linspace", f"expected [start, stop, n] with n >= 1, got {list(ls)}"
            )
        n = int(ls[2])
        # Rounded to 12 digits: 0.2 stays 0.2, so a zero step is exactly zero.
        values = (
            tuple(round(ls[0] + (ls[1] - ls[0]) * i / (n - 1), 12) for i in range(n))
            if n > 1
            else (ls[0],)
        )
    return GridParameter(name=name, values=values, **_axes(path, key, table))


def _base_scenario(path: Path, data: Mapping[str, Any]) -> Scenario:
    if "scenario" not in data or not isinstance(data["scenario"], str):
        raise ConfigError(path, "scenario", "expected the path of a scenario TOML file")
    scenario_path = (path.parent / data["scenario"]).resolve()
    if not scenario_path.is_file():
        raise ConfigError(path, "scenario", f"no such scenario file: {scenario_path}")
    base = load_scenario(scenario_path)
    overrides = _table(path, "base", data.get("base", {}))
    if overrides:
        merged = merged_tables(dataclasses.asdict(base), overrides)
        base = from_mapping(Scenario, merged, path=path, prefix="base")
    return base


def load_campaign(path: Path | str) -> Campaign:
    """Read and validate a campaign file (and its base scenario) before anything runs."""
    p = Path(path)
    data = read_toml(p)
    _unknown(p, "", data, _TOP_KEYS)
    base = _base_scenario(p, data)
    controllers = data.get("controllers", list(base.controllers))
    if not isinstance(controllers, list) or not all(isinstance(c, str) for c in controllers):
        raise ConfigError(p, "controllers", f"expected a list of names, got {controllers!r}")
    for k in ("runs", "seed"):
        if k in data and (isinstance(data[k], bool) or not isinstance(data[k], int)):
            raise ConfigError(p, k, f"expected an integer, got {data[k]!r}")
    vary = _table(p, "vary", data.get("vary", {}))
    grid = _table(p, "grid", data.get("grid", {}))
    try:
        randoms = tuple(_random(p, n, _table(p, f"vary.{n}", t)) for n, t in vary.items())
        grids = tuple(_grid(p, n, _table(p, f"grid.{n}", t)) for n, t in grid.items())
        criteria = from_mapping(
            Criteria, _table(p, "criteria", data.get("criteria", {})), path=p, prefix="criteria"
        )
        for c in ("name", "description"):
            if c in data and not isinstance(data[c], str):
                raise ConfigError(p, c, f"expected a string, got {data[c]!r}")
        return Campaign(
            name=data.get("name", p.stem),
            description=data.get("description", ""),
            base=base,
            controllers=tuple(controllers),
            runs=data.get("runs", 1),
            seed=data.get("seed", 0),
            random=randoms,
            grid=grids,
            criteria=criteria,
        )
    except InvalidParameter as exc:
        raise ConfigError(p, exc.field, exc.problem) from None
