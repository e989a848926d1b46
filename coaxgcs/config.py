"""TOML files into frozen dataclasses, validated once at the edge.

Every dataclass used as configuration is built through :func:`from_mapping`, which

- refuses unknown keys (naming the file and the dotted key),
- checks each value's type against the field's annotation (``float`` accepts integers and
  refuses ``nan`` and ``inf``, ``int`` refuses booleans, fixed-length tuples check their
  length, ``Literal`` checks the choice),
- recurses into nested dataclasses (TOML tables),
- lets the dataclass's own ``__post_init__`` check ranges; a
  :class:`controller.params.InvalidParameter` raised there is reported with its field's key.

Missing keys take the dataclass defaults, so a file only states what differs.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any, TypeVar

from coaxgcs.errors import ConfigError
from controller.params import Airframe, ControllerConfig, InvalidParameter
from controller.scenario import Scenario

T = TypeVar("T")


def _shipped_configs() -> Path:
    """The folder of the default configs: the package data ``coaxgcs.configs``.

    A wheel carries it inside the package; an editable install maps it onto the checkout's
    top-level ``configs/`` (``setup.py``), which is where people edit it.
    """
    try:
        root = resources.files("coaxgcs.configs")
    except ModuleNotFoundError:
        # An editable install made before configs/ became package data: the checkout's folder.
        # (dev.py reinstalls when pyproject.toml changes; then the branch above answers.)
        return Path(__file__).resolve().parent.parent / "configs"
    if not isinstance(root, Path):
        raise ConfigError(None, None, f"coaxgcs must be installed unpacked: configs in {root}")
    return root


#: The default configs (``airframe.toml``, ``controller.toml``, ``sitl.toml``, ``cards/``,
#: ``scenarios/``); ``coaxgcs init DIR`` copies them for editing.
CONFIG_DIR = _shipped_configs()


def read_toml(path: Path | str) -> dict[str, Any]:
    """Read a TOML file, turning I/O and syntax errors into :class:`ConfigError`."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(p, None, "file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(p, None, f"not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(p, None, _not_utf8(exc)) from None
    except OSError as exc:
        raise ConfigError(p, None, f"cannot read: {exc.strerror}") from None


def _not_utf8(exc: UnicodeDecodeError) -> str:
    """Where a file stops being UTF-8, as an editor counts (line and column from 1)."""
    head = bytes(exc.object[: exc.start])
    line = head.count(b"\n") + 1
    column = len(head) - (head.rfind(b"\n") + 1) + 1
    byte = exc.object[exc.start]
    return (
        f"not UTF-8 text: byte 0x{byte:02x} at line {line}, column {column} "
        "(TOML files must be UTF-8; re-save the file as UTF-8)"
    )


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_type_name(args[0])}"
        return f"a list of {len(args)} {_type_name(args[0])}s"
    if origin in (types.UnionType, typing.Union):
        return " or ".join(_type_name(a) for a in typing.get_args(tp))
    if dataclasses.is_dataclass(tp):
        return "a table"
    return {float: "a number", int: "an integer", bool: "true or false", str: "a string"}.get(
        tp, getattr(tp, "__name__", str(tp))
    )


def _convert(tp: Any, value: Any, path: Path | None, key: str) -> Any:
    origin = typing.get_origin(tp)
    if origin in (types.UnionType, typing.Union):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(arg, value, path, key)
            except ConfigError as exc:
                errors.append(exc)
        raise ConfigError(path, key, f"expected {_type_name(tp)}, got {value!r}")
    if origin is typing.Literal:
        if value not in typing.get_args(tp):
            raise ConfigError(path, key, f"expected {_type_name(tp)}, got {value!r}")
        return value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(path, key, f"expected {_type_name(tp)}, got {value!r}")
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            item_types = [args[0]] * len(value)
        else:
            if len(value) != len(args):
                raise ConfigError(path, key, f"expected {_type_name(tp)}, got {len(value)} values")
            item_types = list(args)
        return tuple(
            _convert(t, v, path, f"{key}[{i}]")
            for i, (t, v) in enumerate(zip(item_types, value, strict=True))
        )
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if not isinstance(value, Mapping):
            raise ConfigError(path, key, f"expected a table, got {value!r}")
        return from_mapping(tp, value, path=path, prefix=key)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(path, key, f"expected a number, got {value!r}")
        # TOML spells nan and inf; no setting means either (and 1e400 reads as inf).
        if not math.isfinite(value):
            raise ConfigError(path, key, f"expected a finite number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(path, key, f"expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(path, key, f"expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(path, key, f"expected a string, got {value!r}")
        return value
    raise TypeError(f"config field {key}: unsupported annotation {tp!r}")  # a bug, not bad input


def from_mapping(
    cls: type[T], data: Mapping[str, Any], *, path: Path | str | None = None, prefix: str = ""
) -> T:
    """Build the frozen dataclass ``cls`` from ``data`` (a parsed TOML table).

    Raises :class:`ConfigError` naming ``path`` and the dotted key for unknown keys, wrong
    types and values the dataclass's own validation refuses.
    """
    p = Path(path) if path is not None else None
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        key = f"{prefix}.{name}" if prefix else name
        if name not in fields:
            known = ", ".join(sorted(fields))
            raise ConfigError(p, key, f"unknown key (expected one of: {known})")
        kwargs[name] = _convert(hints[name], value, p, key)
    try:
        return cls(**kwargs)
    except InvalidParameter as exc:
        key = f"{prefix}.{exc.field}" if prefix else exc.field
        raise ConfigError(p, key, exc.problem) from None


def load(cls: type[T], path: Path | str, *, table: str | None = None) -> T:
    """Load ``cls`` from the TOML file ``path`` (or from its ``table`` sub-table)."""
    data: Any = read_toml(path)
    if table is not None:
        data = data.get(table, {})
    return from_mapping(cls, data, path=path, prefix=table or "")


def load_airframe(path: Path | str = CONFIG_DIR / "airframe.toml") -> Airframe:
    """The airframe (Table 1 plus actuators and PWM mapping) from ``configs/airframe.toml``."""
    return load(Airframe, path)


def load_controller(path: Path | str = CONFIG_DIR / "controller.toml") -> ControllerConfig:
    """The ESO + MPC (+ baselines) configuration from ``configs/controller.toml``."""
    return load(ControllerConfig, path)


def merged_tables(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``override``'s keys replacing it, sub-tables merged key by key."""
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merged_tables(out[key], value)
        else:
            out[key] = value
    return out


def load_scenario(
    path: Path | str,
    *,
    airframe_path: Path | str = CONFIG_DIR / "airframe.toml",
    controller_path: Path | str = CONFIG_DIR / "controller.toml",
) -> Scenario:
    """A simulation scenario (``configs/scenarios/*.toml``) as a ``controller.scenario.Scenario``.

    The scenario's optional ``[airframe]`` and ``[controller]`` tables override, key by key, the
    defaults read from ``airframe_path`` and ``controller_path``. ``dt_s`` is the controllers'
    sample period, so ``[controller] sample_time_s`` is refused. ``name`` defaults to the file's
    stem. Errors name the file (the scenario's, for anything it states) and the dotted key.
    """
    p = Path(path)
    data = read_toml(p)
    airframe_base = read_toml(airframe_path)
    controller_base = read_toml(controller_path)
    from_mapping(Airframe, airframe_base, path=airframe_path)
    from_mapping(ControllerConfig, controller_base, path=controller_path)
    for table in ("airframe", "controller"):
        if table in data and not isinstance(data[table], Mapping):
            raise ConfigError(p, table, f"expected a table, got {data[table]!r}")
    if "sample_time_s" in data.get("controller", {}):
        raise ConfigError(p, "controller.sample_time_s", "set the sample period with dt_s instead")
    merged = dict(data)
    merged["airframe"] = merged_tables(airframe_base, data.get("airframe", {}))
    merged["controller"] = merged_tables(controller_base, data.get("controller", {}))
    merged["controller"].pop("sample_time_s", None)  # dt_s sets it
    merged.setdefault("name", p.stem)
    return from_mapping(Scenario, merged, path=p)
