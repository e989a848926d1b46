"""The paper's Figure 3-8 style pictures of a simulated scenario, as PNG files.

One figure per axis (roll, pitch, yaw), four panels as in Figures 3-5: (a) the angle with its
reference, (b) the tracking error, (c) the body rate, (d) the input; every controller of the
scenario overlaid, in the paper's colours where it gives them. Figures 6-8 show the same signals
for the second study, so the same layout serves both.
"""

from __future__ import annotations

import os
from pathlib import Path

from coaxgcs.errors import CoaxgcsError
from controller.scenario import Scenario
from controller.sim import SimResult

#: The paper's line colours (Section 4.1): green, purple, red, yellow.
COLOURS = {
    "proposed": "tab:green",
    "model_based_mpc": "tab:purple",
    "eso_ltv_mpc": "tab:red",
    "smc": "goldenrod",
}
LABELS = {
    "proposed": "Proposed (ESO + steady-state MPC)",
    "model_based_mpc": "Model-based MPC (no ESO)",
    "eso_ltv_mpc": "ESO-LTV-MPC",
    "smc": "SMC",
}
AXES = (("roll", "phi", "p", "Ux"), ("pitch", "theta", "q", "Uy"), ("yaw", "psi", "r", "Uz"))


def write_figures(scenario: Scenario, results: dict[str, SimResult], out_dir: Path) -> list[Path]:
    """Write ``<scenario>-<axis>.png`` for each axis into ``out_dir`` (created); their paths."""
    os.environ.setdefault("MPLBACKEND", "Agg")
    from matplotlib.figure import Figure  # no pyplot: no GUI backend, no global state

    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CoaxgcsError(
            f"--plot {out_dir}: cannot create the directory: {exc.strerror}"
        ) from None
    paths: list[Path] = []
    for i, (axis, angle, rate, inp) in enumerate(AXES):
        fig = Figure(figsize=(11, 7), layout="constrained")
        ax = fig.subplots(2, 2, sharex=True)
        first = next(iter(results.values()))
        ax[0, 0].plot(first.t, first.reference_rad[:, i], "k--", lw=1.0, label="reference")
        for name, r in results.items():
            style = {"color": COLOURS.get(name), "label": LABELS.get(name, name), "lw": 1.3}
            ax[0, 0].plot(r.t, r.x[:, i], **style)
            ax[0, 1].plot(r.t, r.error_rad[:, i], **style)
            ax[1, 0].plot(r.t, r.x[:, 3 + i], **style)
            ax[1, 1].step(r.t_u, r.u[:, i], where="post", **style)
        ax[0, 0].set_ylabel(f"{angle} (rad)")
        ax[0, 0].set_title(f"(a) {axis} angle")
        ax[0, 1].set_ylabel(f"{angle} - {angle}_ref (rad)")
        ax[0, 1].set_title(f"(b) {axis} tracking error")
        ax[1, 0].set_ylabel(f"{rate} (rad/s)")
        ax[1, 0].set_title(f"(c) {axis} body rate")
        ax[1, 1].set_ylabel(f"{inp} (N·m)")
        ax[1, 1].set_title(f"(d) {axis} input")
        for a in ax.flat:
            a.grid(True, alpha=0.3)
        for a in ax[1]:
            a.set_xlabel("time (s)")
        ax[0, 0].legend(loc="best", fontsize=8)
        fig.suptitle(
            f"{scenario.name}: {axis} (Ts = {scenario.dt_s} s, disturbance in "
            f"{scenario.disturbance.units})"
        )
        path = out_dir / f"{scenario.name}-{axis}.png"
        fig.savefig(path, dpi=110)
        paths.append(path)
    return paths
