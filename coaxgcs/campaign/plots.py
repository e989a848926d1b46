"""The campaign's figures (small PNGs), drawn from ``runs.parquet``.

- ``metrics.png``: the distribution of each metric per controller (all axes pooled);
- ``pass_rate_<column>.png``: the pass rate against each varied value (binned);
- ``map_<x>_<y>[_<z>=<v>].png`` for grid campaigns: the fraction of runs that *converged* (not
  diverged, no error, every axis with a step inside its 5 % band at the end) over the first two grid
  dimensions, one panel per controller, one figure per value of a third grid dimension.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pyarrow.compute as pc  # type: ignore[import-untyped]
import pyarrow.parquet as pq  # type: ignore[import-untyped]

from coaxgcs.campaign.runs import METRICS
from controller.campaign import ZERO_STEP_RAD, Campaign

DPI = 72


def _pyplot():  # type: ignore[no-untyped-def]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def run_outcomes(campaign: Campaign, runs_file: Path) -> dict[str, dict[str, np.ndarray]]:
    """Per controller: one entry per run, ``run_id``, ``passed``, ``converged`` and the varied
    values (numpy arrays, in run order)."""
    cols = [
        "run_id",
        "controller",
        "axis",
        "step_rad",
        "settling_5pct_s",
        "status",
        "passed",
        *campaign.columns,
    ]
    out: dict[str, dict[str, np.ndarray]] = {}
    for name in campaign.controllers:
        t = pq.read_table(runs_file, columns=cols, filters=[("controller", "==", name)])
        t = t.sort_by([("run_id", "ascending"), ("axis", "ascending")])
        n = t.num_rows // 3
        settled = np.array(
            [
                v is not None or (st is not None and abs(st) < ZERO_STEP_RAD)
                for v, st in zip(
                    t["settling_5pct_s"].to_pylist(), t["step_rad"].to_pylist(), strict=True
                )
            ],
            dtype=bool,
        ).reshape(n, 3)
        status = np.array(t["status"].to_pylist(), dtype=object).reshape(n, 3)[:, 0]
        first = t.filter(pc.equal(t["axis"], "pitch"))  # any one axis: one row per run
        d = {
            "run_id": np.asarray(first["run_id"].to_pylist()),
            "passed": np.asarray(first["passed"].to_pylist(), dtype=bool),
            "converged": settled.all(axis=1) & (status == "ok"),
        }
        for c in campaign.columns:
            d[c] = np.asarray(first[c].to_pylist(), dtype=float)
        out[name] = d
    return out


def write_plots(campaign: Campaign, runs_file: Path, out_dir: Path) -> list[Path]:
    """Every figure of the module docstring; returns the paths written."""
    plt = _pyplot()
    paths: list[Path] = []
    paths.append(_metrics_figure(plt, campaign, runs_file, out_dir))
    outcomes = run_outcomes(campaign, runs_file)
    grid_cols = [
        (f"{g.name}.{a}" if len(g.axes) and g.name in _per_axis() else g.name)
        for g in campaign.grid
        for a in (g.axes if g.name in _per_axis() else ("",))
    ]
    for col in campaign.columns:
        if col in grid_cols and len(grid_cols) >= 2:
            continue  # shown on the maps
        paths.append(_pass_rate_figure(plt, campaign, outcomes, col, out_dir))
    if len(grid_cols) >= 2:
        paths.extend(_maps(plt, campaign, outcomes, grid_cols, out_dir))
    return paths


def _per_axis() -> set[str]:
    from controller.campaign import PARAMETERS

    return {k for k, v in PARAMETERS.items() if v}


def _metrics_figure(plt, campaign: Campaign, runs_file: Path, out_dir: Path) -> Path:  # type: ignore[no-untyped-def]
    t = pq.read_table(runs_file, columns=["controller", *METRICS])
    fig, axes = plt.subplots(2, 3, figsize=(9, 5))
    for ax, metric in zip(axes.ravel(), METRICS, strict=True):
        for name in campaign.controllers:
            sel = t.filter(pc.equal(t["controller"], name))[metric].to_pylist()
            v = np.array([x for x in sel if x is not None and math.isfinite(x)], dtype=float)
            if v.size:
                ax.hist(v, bins=30, histtype="step", label=f"{name} ({v.size})")
        ax.set_title(metric, fontsize=8)
        ax.tick_params(labelsize=7)
    axes.ravel()[0].legend(fontsize=6)
    fig.suptitle(
        f"{campaign.name}: metric distributions (all axes; undefined left out)", fontsize=9
    )
    fig.tight_layout()
    path = out_dir / "metrics.png"
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _pass_rate_figure(plt, campaign, outcomes, col: str, out_dir: Path) -> Path:  # type: ignore[no-untyped-def]
    fig, ax = plt.subplots(figsize=(5, 3.2))
    for name, d in outcomes.items():
        x, ok = d[col], d["passed"]
        if x.size == 0:
            continue
        uniq = np.unique(x)
        if uniq.size <= 12:
            centers, rates = uniq, np.array([ok[x == u].mean() for u in uniq])
        else:
            edges = np.linspace(x.min(), x.max(), 11)
            idx = np.clip(np.digitize(x, edges) - 1, 0, 9)
            centers = 0.5 * (edges[:-1] + edges[1:])
            rates = np.array(
                [ok[idx == i].mean() if np.any(idx == i) else np.nan for i in range(10)]
            )
        ax.plot(centers, rates, marker="o", ms=3, label=name)
    ax.set_xlabel(col, fontsize=8)
    ax.set_ylabel("pass rate", fontsize=8)
    ax.set_ylim(-0.02, 1.02)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=6)
    fig.tight_layout()
    path = out_dir / f"pass_rate_{col}.png"
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _maps(plt, campaign, outcomes, grid_cols: list[str], out_dir: Path) -> list[Path]:  # type: ignore[no-untyped-def]
    xc, yc = grid_cols[0], grid_cols[1]
    zc = grid_cols[2] if len(grid_cols) > 2 else None
    any_d = next(iter(outcomes.values()))
    z_values = np.unique(any_d[zc]) if zc is not None else [None]
    paths = []
    for z in z_values:
        n = len(outcomes)
        fig, axes = plt.subplots(1, n, figsize=(2.6 * n + 0.6, 2.8), squeeze=False)
        for ax, (name, d) in zip(axes[0], outcomes.items(), strict=True):
            sel = np.ones(d["run_id"].size, bool) if z is None else d[zc] == z
            xs, ys = np.unique(d[xc][sel]), np.unique(d[yc][sel])
            img = np.full((ys.size, xs.size), np.nan)
            for i, yv in enumerate(ys):
                for j, xv in enumerate(xs):
                    m = sel & (d[xc] == xv) & (d[yc] == yv)
                    if m.any():
                        img[i, j] = d["converged"][m].mean()
            ax.imshow(
                img,
                origin="lower",
                vmin=0,
                vmax=1,
                cmap="RdYlGn",
                aspect="auto",
                extent=(xs.min(), xs.max(), ys.min(), ys.max()),
            )
            frac = float(np.nanmean(d["converged"][sel])) if sel.any() else float("nan")
            ax.set_title(f"{name}\nconverged {frac:.0%}", fontsize=7)
            ax.set_xlabel(xc, fontsize=7)
            ax.tick_params(labelsize=6)
        axes[0][0].set_ylabel(yc, fontsize=7)
        title = f"{campaign.name}" + (f", {zc} = {z:g}" if zc is not None else "")
        fig.suptitle(title, fontsize=8)
        fig.tight_layout()
        suffix = f"_{zc}={z:g}" if zc is not None else ""
        path = out_dir / f"map_{xc}_{yc}{suffix}.png"
        fig.savefig(path, dpi=DPI)
        plt.close(fig)
        paths.append(path)
    return paths
