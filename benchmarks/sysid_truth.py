"""System identification against a known truth, on the real SITL; and sysid's speed.

    .venv/bin/python benchmarks/sysid_truth.py [--quick] [--closed-loop]

1. Flies ``configs/cards/sysid.toml`` (on board, ``configs/controller-sysid.toml``) against SITLs
   whose plant differs from the airframe file (inertia 0.7x-1.4x, servo lag, sensor delay
   0-30 ms), identifies each log and prints the errors against the truth with the issue's
   targets: inertia within 5 % (roll, pitch) and 10 % (yaw), lag within 20 %, delay within 5 ms.
2. Times ``identify`` on all three axes of a 60 s log (the card's segments repeated) and the
   whole ``coaxgcs sysid`` command (with PNG figures) on it; the goal is 2 s.
3. ``--closed-loop``: the figure9 card (off board) on a mismatched SITL, flown with the nominal
   airframe and with the identified one; per-step error and overshoot side by side.
4. ``--delay-margin`` (in process, no SITL, deterministic): figure9's roll steps on the SITL's
   plant (1.4x inertia, 20 ms servo lag with slew, fan) under the off-board ESO+MPC at 20 Hz,
   each command acting a fixed latency after its sample; the worst overshoot per latency with
   the nominal and the identified (true) inertia, with and without the servo lag as the
   controller's input delay.

Every flight is wall time (the card's clock): the full run takes about 8 minutes.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import statistics
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from coaxgcs.cli import main as cli_main  # noqa: E402
from coaxgcs.config import CONFIG_DIR  # noqa: E402
from coaxgcs.session.flight import fly, load_setup  # noqa: E402
from coaxgcs.sitl.launcher import SitlProcess  # noqa: E402

NOMINAL_J = (0.0768, 0.0775, 0.0361)
AXES = ("roll", "pitch", "yaw")
CARD = CONFIG_DIR / "cards" / "sysid.toml"
CONTROLLER = CONFIG_DIR / "controller-sysid.toml"
# (inertia scale per axis, servo lag s, sensor delay ms)
PLANTS = [
    ((1.0, 1.0, 1.0), 0.02, 0),
    ((0.7, 0.7, 0.7), 0.02, 0),
    ((1.4, 1.4, 1.4), 0.02, 0),
    ((0.7, 1.4, 1.0), 0.025, 15),
    ((1.4, 0.7, 1.2), 0.03, 15),
    ((0.7, 0.7, 0.7), 0.015, 30),
    ((1.4, 1.4, 1.4), 0.03, 30),
    ((1.0, 0.8, 1.3), 0.02, 30),
]
QUICK = [PLANTS[1], PLANTS[6]]


def sitl_config(folder: Path, scale: tuple[float, ...], lag_s: float, delay_ms: int) -> Path:
    """A SITL config with this plant truth (airframe and controller files of configs/)."""
    path = folder / f"sitl-{scale[0]}-{scale[1]}-{scale[2]}-{lag_s}-{delay_ms}.toml"
    path.write_text(
        f'airframe = "{CONFIG_DIR / "airframe.toml"}"\n'
        f"[plant]\ninertia_scale = {list(scale)}\nactuator_time_constant_s = {lag_s}\n"
        f"[sensors]\ndelay_ms = {delay_ms}\n"
        f'[controller]\nconfig = "{CONFIG_DIR / "controller.toml"}"\n'
    )
    return path


def fly_card(
    card: Path, sitl_cfg: Path, log: Path, *, controller: Path | None, airframe: Path | None
) -> object:
    """Fly ``card`` against a SITL of ``sitl_cfg``; returns the FlightResult."""
    parm = log.with_suffix(".parm")
    parm.write_text("FS_OFFB_TO_MS 300\n")
    setup = load_setup(
        card, log_path=log, sitl=True, controller_path=controller, airframe_path=airframe
    )
    with SitlProcess("udpin:127.0.0.1:0", config=sitl_cfg, params_file=parm) as sitl:
        return fly(sitl.gcs_link, setup)


def truth_table(folder: Path, plants: Sequence[tuple[tuple[float, ...], float, int]]) -> None:
    """Section 1: fly, identify, compare."""
    import replay
    from replay.sysid import identify

    print("| plant (inertia x, lag, delay) | axis | J error | lag error | delay error | VAF |")
    print("|---|---|---|---|---|---|")
    worst = {"J rp": 0.0, "J y": 0.0, "lag": 0.0, "delay": 0.0}
    for scale, lag_s, delay_ms in plants:
        cfg = sitl_config(folder, scale, lag_s, delay_ms)
        log = folder / f"{cfg.stem}.mcap"
        name = f"{'/'.join(f'{s:g}' for s in scale)}, {lag_s * 1e3:g} ms, {delay_ms} ms"
        if not log.exists():  # a kept log (--logs) is identified again without flying
            result = fly_card(CARD, cfg, log, controller=CONTROLLER, airframe=None)
            if getattr(result, "outcome", "") != "completed":
                print(f"| {name} | — | flight {getattr(result, 'reason', '?')} | | | |")
                log.unlink(missing_ok=True)
                continue
        flight = replay.load(log)
        for i, axis in enumerate(AXES):
            res = identify(flight, axis)
            j, lag, delay = res.fit.params
            ej = j / (NOMINAL_J[i] * scale[i]) - 1
            el = lag / lag_s - 1
            ed = (delay - delay_ms / 1000) * 1e3
            worst["J y" if axis == "yaw" else "J rp"] = max(
                worst["J y" if axis == "yaw" else "J rp"], abs(ej)
            )
            worst["lag"] = max(worst["lag"], abs(el))
            worst["delay"] = max(worst["delay"], abs(ed))
            print(
                f"| {name} | {axis} | {ej * 100:+.1f} % | {el * 100:+.1f} % | "
                f"{ed:+.1f} ms | {res.vaf_pct:.1f} % |"
            )
    print(
        f"\nworst: inertia roll/pitch {worst['J rp'] * 100:.1f} % (target 5 %), yaw "
        f"{worst['J y'] * 100:.1f} % (10 %), lag {worst['lag'] * 100:.1f} % (20 %), delay "
        f"{worst['delay']:.1f} ms (5 ms)"
    )


def long_card(folder: Path) -> Path:
    """The sysid card with its segments repeated to about 60 s of flight."""
    text = CARD.read_text()
    head, _, body = text.partition("[[roll]]")
    body = "[[roll]]" + body
    blocks: dict[str, list[str]] = {a: [] for a in AXES}
    for chunk in body.split("\n[[")[0:]:
        chunk = chunk if chunk.startswith("[[") else "[[" + chunk
        axis = chunk[2 : chunk.index("]]")]
        blocks[axis].append(chunk.strip() + "\n")
    out = head.replace('name = "sysid"', 'name = "sysid-60s"')
    for axis in AXES:
        out += "\n".join(blocks[axis] * 3) + "\n"
    path = folder / "sysid-60s.toml"
    path.write_text(out)
    return path


def speed(folder: Path) -> None:
    """Section 2: sysid on a 60 s log."""
    import replay
    from replay.sysid import identify

    cfg = sitl_config(folder, (1.0, 1.0, 1.0), 0.02, 10)
    log = folder / "sysid-60s.mcap"
    if not log.exists():
        fly_card(long_card(folder), cfg, log, controller=CONTROLLER, airframe=None)
    flight = replay.load(log)
    wall: dict[str, list[float]] = {"load": [], "identify": [], "command": []}
    cpu: dict[str, list[float]] = {"load": [], "identify": [], "command": []}
    for _ in range(5):
        marks = [(time.perf_counter(), time.process_time())]
        flight = replay.load(log)
        marks.append((time.perf_counter(), time.process_time()))
        for axis in AXES:
            identify(flight, axis)
        marks.append((time.perf_counter(), time.process_time()))
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            cli_main(["sysid", str(log), "--out", str(folder / "out"), "--format", "png"])
        marks.append((time.perf_counter(), time.process_time()))
        for k, name in enumerate(("load", "identify", "command")):
            wall[name].append(marks[k + 1][0] - marks[k][0])
            cpu[name].append(marks[k + 1][1] - marks[k][1])

    def fmt(d: dict[str, list[float]]) -> str:
        return ", ".join(f"{k} {statistics.median(v):.2f} s" for k, v in d.items())

    print(
        f"60 s log ({flight.duration_s:.1f} s, {len(flight)} samples at {flight.rate_hz:.0f} Hz),"
        f" medians of 5 (goal 2 s): wall {fmt(wall)}; CPU {fmt(cpu)} (command = the whole "
        "coaxgcs sysid with its six PNG figures and three CSV)"
    )


def closed_loop(folder: Path) -> None:
    """Section 3: figure9 with the nominal and the identified airframe on a mismatched SITL."""
    # inertia only: the off-board loop at 20 Hz did not fly figure9 with 10 ms delay and a
    # 30 ms lag on top (both airframes aborted), and the airframe carries only the inertia
    scale, lag_s, delay_ms = (1.4, 1.4, 1.4), 0.02, 0
    cfg = sitl_config(folder, scale, lag_s, delay_ms)
    log = folder / "cl-sysid.mcap"
    fly_card(CARD, cfg, log, controller=CONTROLLER, airframe=None)
    identified = folder / "identified-airframe.toml"
    with contextlib.redirect_stdout(io.StringIO()):
        cli_main(["sysid", str(log), "--out", str(folder / "cl"), "--format", "png",
                  "--write-airframe", str(identified)])  # fmt: skip
    print(f"plant: inertia x{scale[0]}, lag {lag_s * 1e3:g} ms, delay {delay_ms} ms")
    rows: dict[str, list[tuple[str, float, float]]] = {}
    for name, airframe in (("nominal", None), ("identified", identified)):
        res = fly_card(
            CONFIG_DIR / "cards" / "figure9.toml", cfg, folder / f"cl-{name}.mcap",
            controller=None, airframe=airframe,
        )  # fmt: skip
        rows[name] = [
            (s.label, math.degrees(abs(s.final_error_rad)), s.values.get("overshoot_pct") or 0.0)
            for s in getattr(res, "steps", [])
        ]
        print(f"{name}: {getattr(res, 'outcome', '?')} {getattr(res, 'reason', '')}")
    print("| step | end error nominal | end error identified | overshoot nominal | "
          "overshoot identified |")  # fmt: skip
    print("|---|---|---|---|---|")

    def cell(v: float, unit: str, digits: int) -> str:
        return "—" if not math.isfinite(v) else f"{v:.{digits}f} {unit}"

    for (label, e0, o0), (_l, e1, o1) in zip(rows["nominal"], rows["identified"], strict=False):
        print(
            f"| {label} | {cell(e0, 'deg', 2)} | {cell(e1, 'deg', 2)} | {cell(o0, '%', 1)} | "
            f"{cell(o1, '%', 1)} |"
        )


FIG9_STEPS = [(1.0, 0.0), (2.0, 10.0), (1.5, 0.0), (2.0, -10.0), (2.0, 5.0), (1.5, 0.0)]


def fly_steps_in_process(
    model_j: tuple[float, float, float], input_delay_s: float, latency_ms: int
) -> float:
    """Worst overshoot (%) of figure9's roll steps in process; inf when |rate| > 300 deg/s."""
    import dataclasses

    import numpy as np

    from coaxgcs.config import load_airframe, load_controller
    from coaxgcs.sitl.disturbance import DisturbanceModel, DisturbanceSpec
    from coaxgcs.sitl.plant import OutputMapping, Plant
    from controller.eso_mpc import EsoMpcController
    from controller.types import Measurement

    af = load_airframe()
    cfg = load_controller()
    cfg = dataclasses.replace(
        cfg, mpc=dataclasses.replace(cfg.mpc, input_limit_Nm=af.actuator.torque_limit_Nm)
    )
    body = dataclasses.replace(af.rigid_body, inertia_kg_m2=model_j)
    ctrl = EsoMpcController.from_config(body, cfg, input_delay_s=input_delay_s)
    jx, jy, jz = (j * 1.4 for j in af.rigid_body.inertia_kg_m2)
    fan = DisturbanceSpec("fan", (3.0, 0.0, 0.0), gust_std_rad_s2=1.0, gust_bandwidth_hz=1.0)
    plant = Plant((jx, jy, jz), af.actuator, 1000, DisturbanceModel(fan, 0.001, 1))
    out = OutputMapping(af.actuator.torque_limit_Nm, af.pwm)
    ctrl.reset(np.zeros(6))
    period = round(cfg.sample_time_s * 1000)
    bounds, start = [], 0.0
    for duration, angle in FIG9_STEPS:
        bounds.append((start, start + duration, angle))
        start += duration
    t_ms, prev, worst = 0, 0.0, 0.0
    for _t0, t1, angle in bounds:
        peak = -math.inf
        while t_ms < t1 * 1000 - 1e-6:
            x = plant.x
            ref = np.array([math.radians(angle), 0.0, 0.0])
            u = ctrl.step(Measurement(np.array(x[:3]), np.array(x[3:])), ref).u_Nm
            pwm = out.pwm_us((float(u[0]), float(u[1]), float(u[2])))
            plant.run(latency_ms, t_ms / 1000)
            plant.servo_target_Nm = out.torque_of_pwm((round(pwm[0]), round(pwm[1]), round(pwm[2])))
            plant.run(period - latency_ms, (t_ms + latency_ms) / 1000)
            t_ms += period
            if abs(plant.x[3]) > math.radians(300) or not math.isfinite(plant.x[0]):
                return math.inf
            jump = angle - prev
            if jump:
                peak = max(peak, (math.degrees(plant.x[0]) - angle) * math.copysign(1, jump))
        if angle != prev:
            worst = max(worst, max(0.0, peak) / abs(angle - prev) * 100)
        prev = angle
    return worst


def delay_margin() -> None:
    """Section 4: worst overshoot against a fixed command latency, in process."""
    from coaxgcs.config import load_airframe

    af = load_airframe()
    nominal = af.rigid_body.inertia_kg_m2
    jx, jy, jz = (j * 1.4 for j in nominal)
    lag = af.actuator.time_constant_s
    latencies = (0, 5, 10, 15, 20, 25, 30, 35)
    print("| model inertia | controller input delay | " + " | ".join(
        f"{ms} ms" for ms in latencies) + " |")  # fmt: skip
    print("|---|---|" + "---|" * len(latencies))
    for name, j in (("nominal", nominal), ("identified (1.4x)", (jx, jy, jz))):
        for delay in (0.0, lag):
            cells = []
            for ms in latencies:
                v = fly_steps_in_process(j, delay, ms)
                cells.append("abort" if not math.isfinite(v) else f"{v:.0f} %")
            print(f"| {name} | {delay * 1e3:g} ms | " + " | ".join(cells) + " |")


def main() -> int:
    """Run the sections asked for."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="two plants only, no speed run")
    ap.add_argument("--closed-loop", action="store_true", help="also the figure9 comparison")
    ap.add_argument("--only-closed-loop", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--delay-margin", action="store_true", help="only the in-process latency sweep")
    ap.add_argument(
        "--logs", type=Path, help="keep the flight logs here; logs already there are reused"
    )
    args = ap.parse_args()
    if args.delay_margin:
        delay_margin()
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) if args.logs is None else args.logs
        folder.mkdir(parents=True, exist_ok=True)
        if not args.only_closed_loop:
            truth_table(folder, QUICK if args.quick else PLANTS)
            if not args.quick:
                speed(folder)
        if args.closed_loop or args.only_closed_loop:
            closed_loop(folder)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
