"""Bode plots (magnitude, phase, coherence; measured and fitted), the time-domain check, and
the measured response as CSV. Matplotlib's object API (no pyplot), as :mod:`replay.figures`."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from replay.errors import LogWriteError
from replay.figures import ACTUAL_COLOR, EXPECTED_COLOR
from replay.sysid.identify import AxisIdentification
from replay.sysid.model import response
from replay.sysid.response import COHERENCE_MIN

#: PNG resolution: enough to read, and a 12-panel time check stays quick to write.
DPI = 200
#: The time-domain check shows at most this many segments (the non-chirp ones first: they are
#: the inputs least like what the fit saw most of); the VAF of every segment is in the JSON.
MAX_TIME_PANELS = 4
_UNITS = {"torque": "(rad/s)/(N·m)", "rate": "(rad/s)/(rad/s)"}


def _save(fig: Figure, stem: Path, formats: Sequence[str]) -> list[Path]:
    out = []
    for fmt in formats:
        path = stem.with_suffix(f".{fmt}")
        try:
            fig.savefig(path, dpi=DPI if fmt == "png" else "figure")
        except OSError as exc:
            raise LogWriteError(path, exc.strerror or str(exc)) from None
        out.append(path)
    return out


def bode_figure(res: AxisIdentification) -> Figure:
    """Magnitude (dB), phase (deg) and coherence against frequency; the fitted band shaded."""
    fr, fit = res.response, res.fit
    # up to three times the fitted band's top: beyond, the estimate is noise and hides the fit
    keep = (fr.f_hz > 0) & (fr.f_hz <= 3.0 * fit.band_hz[1])
    f, h, coh = fr.f_hz[keep], fr.h[keep], fr.coherence[keep]
    model = response(fit.kind, fit.params, f, res.period_s)
    fig = Figure(figsize=(7.0, 7.5))
    # fixed margins: the constrained layout engine cost 40 % of writing a PNG
    fig.subplots_adjust(left=0.13, right=0.97, top=0.95, bottom=0.07, hspace=0.12)
    ax_m, ax_p, ax_c = fig.subplots(3, 1, sharex=True)
    ax_m.semilogx(f, 20 * np.log10(np.abs(h)), ".", color=ACTUAL_COLOR, ms=3, label="measured")
    ax_m.semilogx(f, 20 * np.log10(np.abs(model)), "--", color=EXPECTED_COLOR, label="fitted")
    ax_p.semilogx(f, np.degrees(np.unwrap(np.angle(h))), ".", color=ACTUAL_COLOR, ms=3)
    ax_p.semilogx(f, np.degrees(np.unwrap(np.angle(model))), "--", color=EXPECTED_COLOR)
    ax_c.semilogx(f, coh, ".-", color=ACTUAL_COLOR, ms=3, lw=0.5)
    ax_c.axhline(COHERENCE_MIN, color="grey", ls=":", lw=1)
    lo, hi = fit.band_hz
    for ax in (ax_m, ax_p, ax_c):
        ax.axvspan(lo, hi, color="0.9", zorder=0)
        ax.grid(True, which="both", lw=0.3)
    g, lag, delay = fit.params
    gain = f"J = {g:.4g} kg·m²" if fit.kind == "torque" else f"K = {g:.3g}"
    ax_m.set_title(
        f"{res.axis}: {gain}, T = {lag * 1e3:.1f} ms, τ = {delay * 1e3:.1f} ms "
        f"(cost {fit.cost:.1f}, VAF {res.vaf_pct:.1f} %)",
        fontsize=9,
    )
    ax_m.set_ylabel(f"|H| dB {_UNITS[fit.kind]}")
    ax_p.set_ylabel("phase (deg)")
    ax_c.set_ylabel("coherence")
    ax_c.set_ylim(0, 1.05)
    ax_c.set_xlabel("frequency (Hz); shaded: fitted band")
    ax_m.legend(loc="lower left", fontsize=8)
    return fig


def time_figure(res: AxisIdentification) -> Figure:
    """Segments' measured rate against the fitted model driven by the logged input (at most
    :data:`MAX_TIME_PANELS`, the non-chirp segments first)."""
    order = sorted(range(len(res.checks)), key=lambda k: (res.segments[k].kind == "chirp", k))[
        :MAX_TIME_PANELS
    ]
    shown = [res.checks[k] for k in sorted(order)]
    n = len(shown)
    height = 1.9 * n + 0.6
    fig = Figure(figsize=(7.0, height))
    fig.subplots_adjust(
        left=0.13, right=0.97, top=1 - 0.35 / height, bottom=0.5 / height, hspace=0.45
    )
    axes = np.atleast_1d(fig.subplots(n, 1))
    for ax, chk in zip(axes, shown, strict=True):
        ax.plot(chk.t_s, chk.measured, color=ACTUAL_COLOR, lw=0.8, label="measured")
        ax.plot(chk.t_s, chk.simulated, "--", color=EXPECTED_COLOR, lw=0.8, label="model")
        ax.set_title(f"{chk.segment}: VAF {chk.vaf_pct:.1f} %", fontsize=9)
        ax.set_ylabel("rate (rad/s)")
        ax.grid(True, lw=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (s, log axis)")
    return fig


def write_figures(
    res: AxisIdentification, out_dir: Path | str, stem: str, formats: Sequence[str]
) -> list[Path]:
    """``<stem>_sysid_<axis>_bode.*`` and ``_time.*`` in ``out_dir``; returns the paths."""
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LogWriteError(out, exc.strerror or str(exc)) from None
    base = out / f"{stem}_sysid_{res.axis}"
    paths = _save(bode_figure(res), base.with_name(base.name + "_bode"), formats)
    paths += _save(time_figure(res), base.with_name(base.name + "_time"), formats)
    return paths


def write_response_csv(res: AxisIdentification, path: Path | str) -> Path:
    """The measured and fitted response per frequency, with coherence and the band flag."""
    p = Path(path)
    fr, fit = res.response, res.fit
    model = response(fit.kind, fit.params, fr.f_hz, res.period_s)
    try:
        with p.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(
                ["f_hz", "magnitude_db", "phase_deg", "coherence", "in_band",
                 "model_magnitude_db", "model_phase_deg"]
            )  # fmt: skip
            with np.errstate(divide="ignore", invalid="ignore"):
                for k in range(1, fr.f_hz.size):
                    w.writerow(
                        [f"{fr.f_hz[k]:.6g}", f"{20 * np.log10(abs(fr.h[k])):.6g}",
                         f"{np.degrees(np.angle(fr.h[k])):.6g}", f"{fr.coherence[k]:.6g}",
                         int(fr.band[k]), f"{20 * np.log10(abs(model[k])):.6g}",
                         f"{np.degrees(np.angle(model[k])):.6g}"]
                    )  # fmt: skip
    except OSError as exc:
        raise LogWriteError(p, exc.strerror or str(exc)) from None
    return p
