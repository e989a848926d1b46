"""``.parm`` files: one ``NAME VALUE`` per line, as MAVProxy and Mission Planner write them.

Comments start with ``#``; a comma may separate name and value (Mission Planner's variant).
Values are written with the fewest digits that survive the float32 round trip, so a file
pulled from a vehicle and pushed back sets exactly the same values.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from coaxgcs.errors import ConfigError
from coaxgcs.params.encoding import f32, same_value


def format_value(value: float) -> str:
    """The shortest decimal text whose float32 is ``value``'s float32."""
    if value == int(value) and abs(value) < 2**53:
        return str(int(value))
    target = f32(value)
    for digits in range(1, 18):
        text = f"{value:.{digits}g}"
        if f32(float(text)) == target:
            return text
    return repr(value)


def load(path: Path | str) -> dict[str, float]:
    """Name -> value of a ``.parm`` file, in file order; refuses the whole file on a bad line."""
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise ConfigError(p, None, "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(p, None, f"cannot read: {exc}") from None
    values: dict[str, float] = {}
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.replace(",", " ").replace("\t", " ").split()
        if len(parts) != 2:
            raise ConfigError(p, f"line {lineno}", f"expected 'NAME VALUE', got {raw.strip()!r}")
        name, text_value = parts
        if len(name) > 16 or not name.isascii():
            raise ConfigError(p, f"line {lineno}", f"{name!r} is not a parameter id (1-16 ASCII)")
        try:
            value = float(text_value)
        except ValueError:
            raise ConfigError(
                p, f"line {lineno}", f"{name}: expected a number, got {text_value!r}"
            ) from None
        if not math.isfinite(value):
            raise ConfigError(p, f"line {lineno}", f"{name}: expected a finite number")
        if name in values:
            raise ConfigError(p, f"line {lineno}", f"{name} appears twice")
        values[name] = value
    return values


def save(path: Path | str, values: Mapping[str, float], header: str = "") -> None:
    """Write ``values`` sorted by name (atomically: a temporary file, then a rename)."""
    p = Path(path)
    lines = [f"# {h}\n" for h in header.splitlines()] if header else []
    lines += [f"{name} {format_value(values[name])}\n" for name in sorted(values)]
    tmp = p.with_name(p.name + ".tmp")
    try:
        tmp.write_text("".join(lines))
        tmp.replace(p)
    except OSError as exc:
        raise ConfigError(p, None, f"cannot write: {exc.strerror}") from None


@dataclass(frozen=True)
class ParamDiff:
    """What differs from ``old`` to ``new``: names only in one, and changed values."""

    added: dict[str, float]  # in new only
    removed: dict[str, float]  # in old only
    changed: dict[str, tuple[float, float]]  # name -> (old, new)

    @property
    def empty(self) -> bool:
        """Nothing differs."""
        return not (self.added or self.removed or self.changed)

    def lines(
        self,
        old_label: str = "vehicle",
        new_label: str = "file",
        notes: Mapping[str, str] | None = None,
    ) -> list[str]:
        """A human-readable listing, one parameter per line, sorted by name; ``notes`` adds
        `` (NOTE)`` to the lines of the names it has."""
        notes = notes or {}

        def noted(name: str, line: str) -> str:
            return f"{line} ({notes[name]})" if name in notes else line

        out = []
        for name in sorted(self.changed):
            a, b = self.changed[name]
            out.append(noted(name, f"~ {name} {format_value(a)} -> {format_value(b)}"))
        for name in sorted(self.added):
            line = f"+ {name} {format_value(self.added[name])} (only in {new_label})"
            out.append(noted(name, line))
        for name in sorted(self.removed):
            line = f"- {name} {format_value(self.removed[name])} (only in {old_label})"
            out.append(noted(name, line))
        return out


def diff(old: Mapping[str, float], new: Mapping[str, float]) -> ParamDiff:
    """Compare two parameter sets; values equal within float32 precision are the same."""
    return ParamDiff(
        added={k: v for k, v in new.items() if k not in old},
        removed={k: v for k, v in old.items() if k not in new},
        changed={k: (old[k], v) for k, v in new.items() if k in old and not same_value(old[k], v)},
    )
