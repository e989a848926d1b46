"""``coaxgcs card show FILE [--plot FILE.png]``: validate a step card and print its timeline."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

HELP = "validate a flight-test step card and print (or draw) its timeline"


def configure(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``coaxgcs card``."""
    sub = parser.add_subparsers(dest="card_command", metavar="ACTION", required=True)
    show = sub.add_parser("show", help="validate FILE and print its timeline")
    show.add_argument("file", type=Path, help="the card (TOML), e.g. configs/cards/figure9.toml")
    show.add_argument("--plot", type=Path, metavar="FILE.png", help="also draw the timeline")


def describe(path: Path) -> str:
    """The card at ``path`` as text: settings, limits, disturbance and every maneuver."""
    from coaxgcs.session.card import load_card
    from coaxgcs.session.timeline import StepSequence

    card = load_card(path)
    seq = StepSequence(card)
    lines = [
        f"card {card.name!r} ({path})",
        f"  {card.description}" if card.description else "",
        f"  mode {card.mode}, references at {card.reference_rate_hz:g} Hz, "
        f"telemetry at {card.telemetry_rate_hz:g} Hz, on abort: {card.on_abort}",
        f"  settle 0.00-{seq.settle_end_s:.2f} s (level within {card.settle_tolerance_deg:g} deg),"
        f" end at {seq.end_s:.2f} s",
        f"  limits: {card.limits.describe()}",
    ]
    if card.disturbance.kind != "none":
        d = card.disturbance
        gust = (
            f", gusts on roll std {d.gust_std_rad_s2:g} rad/s² up to {d.gust_bandwidth_hz:g} Hz"
            if d.kind == "fan"
            else ""
        )
        lines.append(
            f"  disturbance (SITL only): {d.kind}, constant {list(d.constant_rad_s2)} rad/s²{gust}"
        )
    lines.append("")
    lines.append(
        f"  {'#':>2}  {'maneuver':<18} {'start_s':>8} {'end_s':>8} {'from_deg':>9} {'to_deg':>8}"
    )
    for n, m in enumerate(seq.maneuvers, start=1):
        lines.append(
            f"  {n:>2}  {m.label:<18} {m.start_s:>8.2f} {m.end_s:>8.2f} "
            f"{math.degrees(m.from_rad):>9.2f} {math.degrees(m.to_rad):>8.2f}"
        )
    return "\n".join(line for line in lines if line != "")


def plot(path: Path, out: Path) -> None:
    """Draw the card's reference per moving axis against time, with the maneuvers marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from coaxgcs.errors import CoaxgcsError
    from coaxgcs.session.card import AXES, load_card
    from coaxgcs.session.timeline import StepSequence

    card = load_card(path)
    seq = StepSequence(card)
    axes_idx = seq.moving_axes()
    t = np.arange(0.0, seq.end_s + 0.5, 1.0 / card.reference_rate_hz)
    ref = np.degrees(seq.sample(t))
    fig, axs = plt.subplots(len(axes_idx), 1, sharex=True, figsize=(8, 2.2 * len(axes_idx) + 0.6))
    axs = np.atleast_1d(axs)
    for ax, k in zip(axs, axes_idx, strict=True):
        ax.step(t, ref[:, k], where="post", color="tab:blue", label=f"{AXES[k]} reference")
        ax.axvspan(0, seq.settle_end_s, color="0.9", label="settle")
        for m in seq.maneuvers:
            if m.axis == AXES[k]:
                ax.axvline(m.start_s, color="tab:green", lw=0.8, ls="--")
        ax.set_ylabel(f"{AXES[k]} (deg)")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axs[-1].set_xlabel("time since armed (s)")
    axs[0].set_title(f"card {card.name}: {card.mode}")
    fig.tight_layout()
    try:
        fig.savefig(out, dpi=150)
    except OSError as exc:
        raise CoaxgcsError(f"{out}: cannot write the plot: {exc.strerror}") from None
    finally:
        plt.close(fig)


def run(args: argparse.Namespace) -> int:
    """Print the card's timeline (and draw it with ``--plot``)."""
    print(describe(args.file))
    if args.plot is not None:
        plot(args.file, args.plot)
        print(f"plot written to {args.plot}")
    return 0
