#!/usr/bin/env python3
"""Campaign throughput on the study-1 scenario (proposed controller, 20 s simulated).

Prints: runs per second serially (``run_rows`` in this process), with a 2-worker
``LocalCluster`` (cluster start-up excluded, the campaign scattered once), the scheduling
overhead per run (a no-op task through the same bounded-window submission, and the 2-worker
wall time against the serial time per run), and memory: this process's resident set after N and
after 3N serial runs through the whole store (parquet parts and the final merge), and its peak.
The last line is one JSON object.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from coaxgcs.campaign.backends import connect, run_dask, run_serial  # noqa: E402
from coaxgcs.campaign.execute import Options, run_campaign  # noqa: E402
from coaxgcs.config import CONFIG_DIR, load_scenario  # noqa: E402
from controller.campaign import Campaign, run_specs  # noqa: E402


def _rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def _noop(x: int) -> int:
    return x


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=24, help="runs per timing (default 24)")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    base = load_scenario(CONFIG_DIR / "scenarios" / "paper-disturbance.toml")
    campaign = Campaign(name="bench", base=base, controllers=("proposed",), runs=args.runs)
    load0 = os.getloadavg()

    list(run_serial(campaign, run_specs(dataclasses.replace(campaign, runs=2))))  # warm caches
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    for _ in run_serial(campaign, run_specs(campaign)):
        pass
    serial_s = time.perf_counter() - t0
    serial_cpu = time.process_time() - cpu0
    serial_rate = args.runs / serial_s

    session = connect(args.workers, None)
    try:
        list(
            run_dask(
                session,
                dataclasses.replace(campaign, runs=session.n_workers * 2),
                run_specs(dataclasses.replace(campaign, runs=session.n_workers * 2)),
            )
        )
        t0 = time.perf_counter()
        for _ in run_dask(session, campaign, run_specs(campaign)):
            pass
        dask_s = time.perf_counter() - t0
        client = session.client
        n_noop = 200
        t0 = time.perf_counter()
        futs = [client.submit(_noop, i, pure=False) for i in range(n_noop)]
        client.gather(futs)
        noop_s = (time.perf_counter() - t0) / n_noop
    finally:
        session.close()
    dask_rate = args.runs / dask_s
    overhead_s = dask_s * args.workers / args.runs - serial_s / args.runs

    with tempfile.TemporaryDirectory() as tmp:
        opts = Options(backend="serial", plots=False, progress=False)
        run_campaign(campaign, Path(tmp) / "a", opts)
        rss_n = _rss_mb()
        run_campaign(dataclasses.replace(campaign, runs=3 * args.runs), Path(tmp) / "b", opts)
        rss_3n = _rss_mb()
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    load1 = os.getloadavg()

    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}"
    )
    print(f"load average (1 min) before / after: {load0[0]:.2f} / {load1[0]:.2f}")
    print(
        f"serial: {args.runs} runs in {serial_s:.2f} s = {serial_rate:.2f} runs/s "
        f"(CPU {serial_cpu / args.runs * 1e3:.0f} ms per run; target >= 8 runs/s)"
    )
    print(
        f"LocalCluster of {args.workers}: {dask_rate:.2f} runs/s = {dask_rate / serial_rate:.2f}x "
        "serial (target >= 1.7x)"
    )
    print(
        f"scheduling overhead: no-op task {noop_s * 1e3:.2f} ms; per run (workers x wall - "
        f"serial) {overhead_s * 1e3:.1f} ms"
    )
    print(
        f"memory: RSS {rss_n:.0f} MB after {args.runs} runs, {rss_3n:.0f} MB after "
        f"{3 * args.runs} more; peak {peak_mb:.0f} MB"
    )
    print(
        json.dumps(
            {
                "runs": args.runs,
                "serial_runs_per_s": round(serial_rate, 3),
                "serial_cpu_ms_per_run": round(serial_cpu / args.runs * 1e3, 1),
                "dask_workers": args.workers,
                "dask_runs_per_s": round(dask_rate, 3),
                "dask_speedup": round(dask_rate / serial_rate, 3),
                "noop_task_ms": round(noop_s * 1e3, 3),
                "overhead_ms_per_run": round(overhead_s * 1e3, 2),
                "rss_mb_after_n": round(rss_n, 1),
                "rss_mb_after_3n_more": round(rss_3n, 1),
                "peak_rss_mb": round(peak_mb, 1),
                "load_avg_1min": [round(load0[0], 2), round(load1[0], 2)],
            }
        )
    )


if __name__ == "__main__":
    main()
