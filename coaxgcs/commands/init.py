"""``coaxgcs init [DIR]``: copy the default configs and step cards out of the package for editing.

Writes ``airframe.toml``, ``controller.toml``, ``sitl.toml``, ``cards/*.toml`` and
``scenarios/*.toml`` (the package data :data:`coaxgcs.config.CONFIG_DIR`) into ``DIR``
(default ``./configs``). An existing file is never overwritten: if any is in the way, nothing is
written and the command says which (exit 1). The copies are what ``--config``, ``--card``,
``--airframe`` and ``--controller`` take; ``sitl.toml`` names its airframe relative to itself,
so the copied folder is self-contained.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from coaxgcs.errors import CoaxgcsError

HELP = "copy the default configs and step cards into DIR (default ./configs) for editing"


def configure(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``coaxgcs init``."""
    parser.add_argument(
        "dir",
        nargs="?",
        type=Path,
        default=Path("configs"),
        metavar="DIR",
        help="folder to write into (default: ./configs); created if missing",
    )


def shipped_files(root: Path) -> list[Path]:
    """The default config files under ``root``, relative to it, sorted (TOML files only)."""
    return sorted(p.relative_to(root) for p in root.rglob("*.toml"))


def copy_defaults(dest: Path) -> list[Path]:
    """Copy every shipped config into ``dest``; the paths written. Refuses to overwrite."""
    from coaxgcs.config import CONFIG_DIR

    files = shipped_files(CONFIG_DIR)
    in_the_way = [dest / rel for rel in files if (dest / rel).exists()]
    if in_the_way:
        shown = ", ".join(str(p) for p in in_the_way[:3])
        more = f" and {len(in_the_way) - 3} more" if len(in_the_way) > 3 else ""
        raise CoaxgcsError(f"{shown}{more}: already exists; nothing written (move it away first)")
    written: list[Path] = []
    try:
        for rel in files:
            target = dest / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(CONFIG_DIR / rel, target)
            written.append(target)
    except OSError as exc:
        raise CoaxgcsError(f"{exc.filename or dest}: cannot write: {exc.strerror}") from None
    return written


def run(args: argparse.Namespace) -> int:
    """Copy the defaults into ``args.dir`` and list what was written."""
    written = copy_defaults(args.dir)
    for p in written:
        print(p)
    print(f"{len(written)} files written; e.g. coaxgcs sitl --config {args.dir / 'sitl.toml'}")
    return 0
