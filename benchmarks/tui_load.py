"""The console under load: the SITL streaming 250 Hz telemetry while an off-board card flies.

Three runs of the same card: the engine alone (``without_ui``); the console as ``coaxgcs tui``
runs it, the UI in this process and the engine in its own (``with_ui``); and both in one
interpreter (``same_process``, for comparison). Prints the redraw rate the UI achieved, the
off-board loop's latency (p50/p99/max) in each run and the recorders' drops; the last line is
JSON::

    {"redraw_hz": ..., "plot_hz": ..., "p99_ratio_per_pair": [...], "p99_ratio_median": ...,
     "latency_ms_p99_with_ui": [...], "latency_ms_p99_without_ui": [...], "recorder_drops": ...}

Two latencies per cycle, both from the card's MCAP log (``/offboard/cycle``):

- ``latency``: the loop's own figure, the ATTITUDE sample taken off the socket -> command
  ready (:class:`coaxgcs.session.offboard.CycleRecord.latency_s`);
- ``e2e``: the vehicle's timestamp of the sample -> command ready, with the clock offset
  estimated as the smallest (receive time - vehicle time) over 2 s windows; this one also
  counts time the sample waited in the socket while the link thread could not run.

Targets (issue 7): redraw >= 10 Hz, p99 with the UI within 1.5x of without, zero drops;
with the UI runs showing the card screen's live response plot half the time (issue 14).

The with/without-UI runs go in interleaved pairs (``--pairs``, the order alternating) so that
the machine's load, which moves over minutes on a shared machine, weighs on both alike; each
pair gives a ratio, and the median of the pairs is the figure. The UI's plots draw only on
change and at most ``PLOT_MAX_HZ``; their own rate is printed beside the redraw rate.

Usage: ``python benchmarks/tui_load.py [--seconds 30] [--rate 250] [--pairs 3]``
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


FAILSAFE_MS = 500


def write_card(path: Path, seconds: float) -> Path:
    """An off-board card of about ``seconds``: roll doublets of 6 deg, 2 s each."""
    n = max(1, int((seconds - 1.0) / 2.0))
    segs = "".join(
        '\n[[roll]]\nkind = "doublet"\namplitude_deg = 6.0\nduration_s = 2.0\n' for _ in range(n)
    )
    path.write_text(
        'name = "bench-doublets"\ndescription = "benchmark: roll doublets"\nmode = "offboard"\n'
        "telemetry_rate_hz = 100.0\nsettle_s = 1.0\n"
        "[limits]\nmax_abs_roll_deg = 25.0\nmax_tracking_error_deg = 15.0\n"
        "max_link_silence_s = 0.5\n" + segs
    )
    return path


def cycle_latencies(log: Path) -> tuple[np.ndarray, np.ndarray]:
    """(loop latency, end-to-end latency) in ms of every control cycle in ``log``."""
    from coaxgcs.recorder.repair import read_messages
    from replay.schema import ATTITUDE, OFFBOARD_CYCLE

    rows = [
        (t / 1e9, r["vehicle_time_s"], r)
        for _topic, t, r in read_messages(log, OFFBOARD_CYCLE.topic)
    ]
    att = np.array(
        [(t / 1e9, r["vehicle_time_s"]) for _topic, t, r in read_messages(log, ATTITUDE.topic)]
    )
    loop = np.array([r["latency_s"] * 1e3 for *_x, r in rows])
    if len(att) == 0 or not rows:
        return loop, np.array([])
    # Offset ground - vehicle clock: the smallest in each 2 s window (the least-delayed frames).
    offset = att[:, 0] - att[:, 1]
    win = np.floor((att[:, 1] - att[0, 1]) / 2.0).astype(int)
    mins = {w: offset[win == w].min() for w in np.unique(win)}
    e2e = []
    for t_log, vt, r in rows:
        # The cycle is logged when its control step starts; add the step's own latency.
        w = int(np.floor((vt - att[0, 1]) / 2.0))
        off = mins.get(w, min(mins.values()))
        e2e.append((t_log - (vt + off)) * 1e3 + r["latency_s"] * 1e3)
    return loop, np.array(e2e)


def quick_idle() -> None:
    """The pilot's idle wait would stall 1 s per key (the link thread keeps the process busy)."""
    import textual.app
    import textual.pilot

    async def short(min_sleep: float = 0.0, max_sleep: float = 1.0) -> None:
        await asyncio.sleep(0.02)

    textual.app.wait_for_idle = short
    textual.pilot.wait_for_idle = short


def _wait_rate(snapshot: Any, rate_hz: float) -> None:
    """ATTITUDE at 90 % of ``rate_hz``, and the table the console downloads at connect in (a
    card is refused while it downloads)."""
    deadline = time.monotonic() + 30.0
    while True:
        snap = snapshot()
        table = bool(snap.params.rows) and not snap.params.downloading
        if (
            snap.link.state == "up"
            and snap.link.rates_hz.get("ATTITUDE", 0.0) >= 0.9 * rate_hz
            and table
        ):
            return
        if time.monotonic() > deadline:
            raise SystemExit(f"ATTITUDE never reached {0.9 * rate_hz:.0f} Hz")
        time.sleep(0.2)


def _renders(plots: list[Any]) -> int:
    """How many times ``plots`` were drawn (0 for a tree whose plots do not count)."""
    return sum(getattr(p, "renders", 0) for p in plots)


def run_phase(
    link: str, card: Path, log_dir: Path, rate_hz: float, mode: str, redraw_hz: float = 30.0
) -> dict[str, Any]:
    """Fly ``card`` once. ``mode``: ``without_ui`` (the engine alone), ``with_ui`` (the console
    as ``coaxgcs tui`` runs it: UI here, engine in its own process) or ``same_process`` (UI
    and engine threads in one interpreter)."""
    from coaxgcs.console.engine import Engine, EngineOptions
    from coaxgcs.console.remote import RemoteEngine
    from coaxgcs.ui.app import ConsoleApp
    from coaxgcs.ui.widgets.plot import TracePlot

    opts = EngineOptions(
        connect=link, card_path=card, log_dir=log_dir, telemetry_hz=rate_hz, figures=False
    )
    engine: Any = RemoteEngine(opts).start() if mode == "with_ui" else Engine(opts).start()
    out: dict[str, Any] = {}
    try:
        _wait_rate(engine.snapshot, rate_hz)
        if mode == "without_ui":
            engine.start_card()
            while engine.snapshot().card.phase != "done":
                time.sleep(0.5)  # the snapshot is what a UI would take, at 2 Hz
        else:
            app = ConsoleApp(engine, redraw_hz=redraw_hz)

            async def drive() -> None:
                async with app.run_test(size=(120, 40)) as pilot:
                    await pilot.pause(1.0)
                    engine.start_card()
                    await pilot.pause(0.5)
                    r0, t0 = app.redraws, time.monotonic()
                    # Half the time on the card screen, whose plot draws the measured roll
                    # over the reference while the card runs; the flight screen's three plots;
                    # the flights screen (it reads the logs of the folder, the card's own
                    # growing log included, on a thread of this process).
                    keys = ["2", "1", "2", "5"]
                    i = 0
                    plot_s = plot_renders = 0.0
                    while app.snapshot.card.phase != "done":
                        await pilot.press(keys[i % len(keys)])  # a new screen now and then
                        i += 1
                        plots = list(app.screen.query(TracePlot))
                        shown = [p for p in plots if p.display and p.size.area]
                        before, t1 = _renders(shown), time.monotonic()
                        await pilot.pause(1.0)
                        if shown:  # the plots' own frame rate (they draw only on change)
                            plot_renders += (_renders(shown) - before) / len(shown)
                            plot_s += time.monotonic() - t1
                    out["redraw_hz"] = (app.redraws - r0) / (time.monotonic() - t0)
                    out["plot_hz"] = plot_renders / plot_s if plot_s else float("nan")

            quick_idle()
            asyncio.run(drive())
        snap = engine.snapshot()
        out["outcome"] = snap.card.outcome
        out["reason"] = snap.card.reason
        out["log"] = snap.card.log_path
        out["sent"] = snap.controller.sent
        out["drops"] = engine.recorder_drops()
    finally:
        engine.close()
    loop, e2e = cycle_latencies(Path(out["log"]))
    out["loop_ms"] = loop
    out["e2e_ms"] = e2e
    return out


def _pct(v: np.ndarray, q: float) -> float:
    """The ``q`` percentile of ``v`` (NaN for a run with no cycle: a failed preflight)."""
    return float(np.percentile(v, q)) if len(v) else float("nan")


def _p99(v: np.ndarray) -> float:
    return _pct(v, 99)


def _line(name: str, r: dict[str, Any]) -> str:
    lp, ee = r["loop_ms"], r["e2e_ms"]
    extra = ""
    if "redraw_hz" in r:
        extra = f"; redraw {r['redraw_hz']:.1f} Hz, plots {r['plot_hz']:.1f} Hz"
    return (
        f"{name:>12}: {r['outcome']} ({r['reason']}); {len(lp)} cycles; loop latency "
        f"p50 {_pct(lp, 50):.2f} p99 {_p99(lp):.2f} max {_pct(lp, 100):.2f} ms; e2e p99 "
        f"{_p99(ee):.2f} max {_pct(ee, 100):.2f} ms; drops {r['drops']}; sent {r['sent']}{extra}"
    )


def _load() -> float:
    import os

    return round(os.getloadavg()[0], 2)


def main() -> int:
    """Run the phases, interleaved, and print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0, help="card length (default 30 s)")
    ap.add_argument("--rate", type=float, default=250.0, help="telemetry rate, Hz (default 250)")
    ap.add_argument(
        "--pairs", type=int, default=1,
        help="without/with-UI pairs, interleaved (default 1); the ratio is each pair's, and "
        "the median over the pairs",
    )  # fmt: skip
    ap.add_argument("--redraw-hz", type=float, default=30.0,
                    help="the UI's snapshot rate (default 30; coaxgcs tui runs at 20)")  # fmt: skip
    ap.add_argument("--no-same-process", action="store_true",
                    help="leave out the one-interpreter run (for comparison only)")  # fmt: skip
    args = ap.parse_args()

    from coaxgcs.sitl.launcher import SitlProcess

    tmp = Path(tempfile.mkdtemp(prefix="tui-load-"))
    card = write_card(tmp / "bench.toml", args.seconds)
    # Longer than the 100 ms default: the ground station answers each sample at 20 Hz, so a
    # stall of its process or of the SITL (whose telemetry, caught up, then arrives late) makes
    # a command late in vehicle time and the failsafe trips on it (at 100 ms, after the
    # SITL's fix, 1 of 3 phases still aborted so: 121 ms between two sent commands after a
    # late sample); a longer timeout keeps the run going, and the ground station's latency is
    # what is measured here.
    params = tmp / "sitl.parm"
    params.write_text(f"FS_OFFB_TO_MS {FAILSAFE_MS}\n")
    pairs: list[dict[str, Any]] = []
    same: dict[str, Any] | None = None
    with SitlProcess("udpin:127.0.0.1:0", params_file=params) as sitl:
        for k in range(args.pairs):
            pair: dict[str, Any] = {}
            # Alternate which goes first, so a trend in the machine's load favours neither.
            order = ("without_ui", "with_ui") if k % 2 == 0 else ("with_ui", "without_ui")
            for name in order:
                load = _load()
                r = run_phase(sitl.gcs_link, card, tmp / f"{name}-{k}", args.rate, name,
                              args.redraw_hz)  # fmt: skip
                r["load"] = (load, _load())
                pair[name] = r
                print(f"pair {k + 1} {_line(name, r)}; load {r['load'][0]}-{r['load'][1]}")
            pairs.append(pair)
        if not args.no_same_process:
            same = run_phase(sitl.gcs_link, card, tmp / "same_process", args.rate,
                             "same_process", args.redraw_hz)  # fmt: skip
            print(_line("same_process", same))
    ratios = [_p99(p["with_ui"]["loop_ms"]) / _p99(p["without_ui"]["loop_ms"]) for p in pairs]
    wi = [p["with_ui"] for p in pairs]
    wo = [p["without_ui"] for p in pairs]
    figures: dict[str, Any] = {
        "redraw_hz": round(float(np.median([r["redraw_hz"] for r in wi])), 1),
        "plot_hz": round(float(np.median([r["plot_hz"] for r in wi])), 1),
        "latency_ms_p99_with_ui": [round(_p99(r["loop_ms"]), 3) for r in wi],
        "latency_ms_p99_without_ui": [round(_p99(r["loop_ms"]), 3) for r in wo],
        "p99_ratio_per_pair": [round(x, 2) for x in ratios],
        "p99_ratio_median": round(float(np.median(ratios)), 2),
        "e2e_latency_ms_p99_with_ui": [round(_p99(r["e2e_ms"]), 3) for r in wi],
        "e2e_latency_ms_p99_without_ui": [round(_p99(r["e2e_ms"]), 3) for r in wo],
        "recorder_drops": int(sum(r["drops"] for p in pairs for r in p.values())),
        "outcomes": [r["outcome"] for p in pairs for r in p.values()],
        "loads": [r["load"] for p in pairs for r in p.values()],
        "telemetry_hz": args.rate,
        "ui_snapshot_hz": args.redraw_hz,
        "sitl_failsafe_ms": FAILSAFE_MS,
        "seconds": args.seconds,
    }
    if same is not None:
        figures["redraw_hz_same_process"] = round(float(same["redraw_hz"]), 1)
        figures["latency_ms_p99_same_process"] = round(_p99(same["loop_ms"]), 3)
        figures["outcome_same_process"] = same["outcome"]
    print(
        f"redraw {figures['redraw_hz']} Hz, plots {figures['plot_hz']} Hz (target >= 10); "
        f"p99 with/without UI, per pair: {figures['p99_ratio_per_pair']} "
        f"(median {figures['p99_ratio_median']}x, target within 1.5x); drops "
        f"{figures['recorder_drops']} (target 0)"
    )
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
