"""How the default ESO gain's pole-to-axis assignment was chosen (README "Reproducing the
paper"): every assignment of the paper's poles to axes (:func:`controller.eso.axis_assigned_gain`)
is flown at hover on the nominal model under a sine disturbance (4 sin t rad/s²) on one axis at
a time; among those whose own-axis oscillation is no worse than the YT gain's, they are ranked
by the worst oscillation they leave on another axis (the cross-axis coupling).

The probe is not the paper's study 1 (no step, one axis disturbed at a time, zero reference):
it measures what the gain is about, how much a disturbance on one axis moves each axis.
Run ``python -m controller.eso_placement`` to print the ranking (a minute or two).
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Iterator

import numpy as np

from controller.disturbance import SineDisturbance
from controller.eso_mpc import EsoMpcController
from controller.model import CoaxialAttitudeModel, FloatArray
from controller.params import PAPER_ESO_POLES, ControllerConfig
from controller.sim import simulate

AXES = ("roll", "pitch", "yaw")
MIXES: tuple[tuple[float, float], ...] = ((1.0, 0.0), (0.0, 1.0), (0.0, -1.0))


def assignments() -> Iterator[tuple[tuple[str, ...], tuple[float, float]]]:
    """Every ``(pole_axes, shared_mix)`` for PAPER_ESO_POLES: one axis takes the real pole and
    a pair, the other two one pair each, and share the last pair."""
    pairs = [(1, 2), (3, 4), (5, 6), (7, 8)]  # indices of the conjugate pairs in the poles
    for ra, with_real, shared in itertools.product(range(3), range(4), range(4)):
        if shared == with_real:
            continue
        others = [a for a in range(3) if a != ra]
        rest = [k for k in range(4) if k not in (with_real, shared)]
        for perm in itertools.permutations(others):
            axes = [""] * 9
            axes[0] = AXES[ra]
            for i in pairs[with_real]:
                axes[i] = AXES[ra]
            for k, a in zip(rest, perm, strict=True):
                for i in pairs[k]:
                    axes[i] = AXES[a]
            for i in pairs[shared]:
                axes[i] = f"{AXES[others[0]]}+{AXES[others[1]]}"
            for mix in MIXES:
                yield tuple(axes), mix


def probe(
    cfg: ControllerConfig,
    model: CoaxialAttitudeModel,
    amplitude: float = 4.0,
    duration_s: float = 8.0,
) -> FloatArray:
    """(3, 3): steady half peak-to-peak on axis ``j`` (second half) under a sine on axis ``i``."""
    out = np.zeros((3, 3))
    for i in range(3):
        amp = np.zeros(3)
        amp[i] = amplitude
        r = simulate(
            model,
            EsoMpcController(model, cfg),
            reference_rad=np.zeros(3),
            duration_s=duration_s,
            disturbance=SineDisturbance(amp, np.ones(3)),
            input_limit_Nm=np.asarray(cfg.mpc.input_limit_Nm),
        )
        tail = r.x[r.t >= duration_s / 2, :3]
        out[i] = 0.5 * (tail.max(axis=0) - tail.min(axis=0)) if np.isfinite(tail).all() else np.inf
    return out


def coupling(m: FloatArray) -> tuple[float, float]:
    """``(worst cross-axis entry, worst own-axis entry)`` of a :func:`probe` matrix."""
    off = np.where(np.eye(3, dtype=bool), 0.0, m)
    return float(off.max()), float(np.diag(m).max())


def rank(
    cfg: ControllerConfig, model: CoaxialAttitudeModel, own_axis_limit: float
) -> list[tuple[float, float, tuple[str, ...], tuple[float, float]]]:
    """Assignments whose own-axis response is within ``own_axis_limit`` (rad), by their worst
    cross-axis response: ``(cross, own, pole_axes, shared_mix)``, best first."""
    scored = []
    for axes, mix in assignments():
        eso = dataclasses.replace(cfg.eso, poles=PAPER_ESO_POLES, pole_axes=axes, shared_mix=mix)
        try:
            cross, own = coupling(probe(dataclasses.replace(cfg, eso=eso), model))
        except ValueError:
            continue
        if own <= own_axis_limit:
            scored.append((cross, own, axes, mix))
    scored.sort(key=lambda s: (s[0], s[1]))
    return scored


if __name__ == "__main__":
    cfg = ControllerConfig()
    model = CoaxialAttitudeModel((0.0768, 0.0775, 0.0361))
    yt = probe(dataclasses.replace(cfg, eso=dataclasses.replace(cfg.eso, placement="yt")), model)
    yt_cross, yt_own = coupling(yt)
    print(f"yt: cross-axis {yt_cross:.4f} rad, own axis {yt_own:.4f} rad\n{np.round(yt, 4)}")
    for cross, own, axes, mix in rank(cfg, model, own_axis_limit=yt_own)[:10]:
        print(f"cross {cross:.4f}  own {own:.4f}  {axes}  mix {mix}")
