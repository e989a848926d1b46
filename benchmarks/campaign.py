#!/usr/bin/env python3
"""Campaign throughput on the study-1 scenario (proposed controller, 20 s simulated).

Prints, all from one invocation (so at the same load): runs per second serially (``run_rows`` in
this process) with the CPU time per run; the ``LocalCluster``'s start-up and the campaign's
scatter; the 2-worker cluster with one run per task and with ``--chunk`` runs per task: wall
time, the ratio to serial, the CPU time per run on the workers (measured in each task) and the
share of a core each worker got; the round trip of a no-op task; memory of the serial store. On
a loaded machine the wall-time ratio says how much CPU the scheduler gave the workers against
this process, not how well the campaign scales: the CPU time per run says that (a worker's run
costs as much CPU as a serial one when the per-task overhead is small). The last line is one
JSON object.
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


def _process_cpu_s(pid: int) -> float:
    """CPU seconds (user + system, every thread) of process ``pid`` so far."""
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@dataclasses.dataclass
class Pass:
    """One pass of every run over the cluster."""

    wall_s: float
    task_cpu_s: float  # CPU the runs took, measured inside each task
    worker_cpu_s: float  # CPU of the worker processes, every thread, over the pass
    client_cpu_s: float  # CPU of this process, every thread, over the pass
    tasks: int


def _cluster_pass(session, campaign: Campaign, chunk: int, pids: list[int]) -> Pass:  # type: ignore[no-untyped-def]
    cpu: list[float] = []
    w0 = sum(_process_cpu_s(p) for p in pids)
    c0 = _process_cpu_s(os.getpid())
    t0 = time.perf_counter()
    for _ in run_dask(
        session, campaign, run_specs(campaign), chunk=chunk, on_chunk=lambda n, c: cpu.append(c)
    ):
        pass
    wall = time.perf_counter() - t0
    return Pass(
        wall,
        sum(cpu),
        sum(_process_cpu_s(p) for p in pids) - w0,
        _process_cpu_s(os.getpid()) - c0,
        len(cpu),
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=32, help="runs per timing (default 32)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--chunk", type=int, default=8, help="runs per task, batched pass (8)")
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

    t0 = time.perf_counter()
    session = connect(args.workers, None)
    startup_s = time.perf_counter() - t0
    try:
        client = session.client
        t0 = time.perf_counter()
        client.scatter([campaign], broadcast=True, hash=False)
        scatter_s = time.perf_counter() - t0
        warm = dataclasses.replace(campaign, runs=session.n_workers * 2)
        list(run_dask(session, warm, run_specs(warm), chunk=1))  # imports and caches, per worker
        pids = sorted(client.run(os.getpid).values())
        one = _cluster_pass(session, campaign, 1, pids)
        chunked = _cluster_pass(session, campaign, args.chunk, pids)
        n_noop = 200
        t0 = time.perf_counter()
        futs = [client.submit(_noop, i, pure=False) for i in range(n_noop)]
        client.gather(futs)
        noop_s = (time.perf_counter() - t0) / n_noop
    finally:
        session.close()

    store_runs = 8
    with tempfile.TemporaryDirectory() as tmp:
        opts = Options(backend="serial", plots=False, progress=False)
        run_campaign(dataclasses.replace(campaign, runs=store_runs), Path(tmp) / "a", opts)
        rss_n = _rss_mb()
        run_campaign(dataclasses.replace(campaign, runs=3 * store_runs), Path(tmp) / "b", opts)
        rss_3n = _rss_mb()
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    load1 = os.getloadavg()
    n, w = args.runs, args.workers

    def ms(x: float) -> float:
        return round(x * 1e3, 1)

    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}"
    )
    print(f"load average (1 min) before / after: {load0[0]:.2f} / {load1[0]:.2f}")
    print(
        f"serial: {n} runs in {serial_s:.2f} s = {serial_rate:.2f} runs/s; CPU "
        f"{ms(serial_cpu / n)} ms per run, {serial_cpu / serial_s:.2f} of a core"
    )
    print(f"LocalCluster of {w}: start-up {startup_s:.2f} s, scatter {ms(scatter_s)} ms")
    for label, p in (("1 run per task", one), (f"{args.chunk} runs per task", chunked)):
        print(
            f"  {label} ({p.tasks} tasks): {n / p.wall_s:.2f} runs/s = {serial_s / p.wall_s:.2f}x "
            f"serial (target >= 1.7x on a quiet machine); CPU per run: {ms(p.task_cpu_s / n)} ms "
            f"in the runs, {ms(p.worker_cpu_s / n)} ms in the worker processes, "
            f"{ms(p.client_cpu_s / n)} ms in this process; {p.worker_cpu_s / p.wall_s / w:.2f} "
            "of a core per worker"
        )
    print(f"no-op task round trip: {ms(noop_s)} ms")
    print(
        f"memory: RSS {rss_n:.0f} MB after {store_runs} runs, {rss_3n:.0f} MB after "
        f"{3 * store_runs} more; peak {peak_mb:.0f} MB"
    )
    print(
        json.dumps(
            {
                "runs": n,
                "workers": w,
                "chunk": args.chunk,
                "serial_runs_per_s": round(serial_rate, 3),
                "serial_cpu_ms_per_run": ms(serial_cpu / n),
                "serial_core_share": round(serial_cpu / serial_s, 3),
                "cluster_startup_s": round(startup_s, 2),
                "scatter_ms": ms(scatter_s),
                **{
                    f"{key}_{name}": value
                    for name, p in (("chunk1", one), ("chunked", chunked))
                    for key, value in (
                        ("speedup", round(serial_s / p.wall_s, 3)),
                        ("task_cpu_ms_per_run", ms(p.task_cpu_s / n)),
                        ("worker_cpu_ms_per_run", ms(p.worker_cpu_s / n)),
                        ("client_cpu_ms_per_run", ms(p.client_cpu_s / n)),
                        ("worker_core_share", round(p.worker_cpu_s / p.wall_s / w, 3)),
                    )
                },
                "noop_task_ms": ms(noop_s),
                "rss_mb_after_n": round(rss_n, 1),
                "rss_mb_after_3n_more": round(rss_3n, 1),
                "peak_rss_mb": round(peak_mb, 1),
                "load_avg_1min": [round(load0[0], 2), round(load1[0], 2)],
            }
        )
    )


if __name__ == "__main__":
    main()
