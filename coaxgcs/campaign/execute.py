"""Run a whole campaign into a results directory: the backends, the store, the progress bar,
the summary and the plots put together (what ``coaxgcs campaign`` does)."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from coaxgcs.campaign.backends import (
    DEFAULT_CHUNK,
    Backend,
    Rows,
    connect,
    run_dask,
    run_serial,
)
from coaxgcs.campaign.progress import ProgressBar
from coaxgcs.campaign.store import ResultStore
from coaxgcs.campaign.summary import summarize
from controller.campaign import Campaign, run_specs

SUMMARY_FILE = "summary.json"


@dataclass(frozen=True)
class Options:
    """How to run: backend, cluster, batching and output."""

    backend: Backend = "dask"
    workers: int | None = None
    scheduler: str | None = None
    resume: bool = False
    batch_runs: int = 25  # runs per parquet part
    batch_seconds: float = 10.0  # or this long since the last part, whichever comes first
    chunk_runs: int = DEFAULT_CHUNK  # runs per Dask task
    plots: bool = True
    progress: bool = True


def run_campaign(
    campaign: Campaign, out_dir: Path, options: Options, *, log: TextIO | None = None
) -> dict[str, Any]:
    """Run every run not already in ``out_dir``; write ``runs.parquet``, ``summary.json`` and
    the plots; return the summary."""
    err = log if log is not None else sys.stderr
    store = ResultStore(out_dir, campaign)
    done = store.prepare(options.resume)
    todo = campaign.n_runs - len(done)
    if done:
        print(f"resuming: {len(done)} of {campaign.n_runs} runs already in {out_dir}", file=err)
    specs = run_specs(campaign, skip=done)
    bar = ProgressBar(todo, stream=err) if options.progress else None
    session = None
    try:
        results: Iterator[tuple[int, Rows]]
        if options.backend == "serial":
            results = run_serial(campaign, specs)
        else:
            session = connect(options.workers, options.scheduler)
            where = options.scheduler or f"LocalCluster of {session.n_workers} processes"
            print(f"dask: {where}", file=err)
            dash = session.dashboard
            print(
                f"dask dashboard: {dash if dash else 'not served (bokeh is not installed)'}",
                file=err,
            )
            results = run_dask(session, campaign, specs, chunk=options.chunk_runs)
        _drain(results, store, options, bar)
    finally:
        if bar is not None:
            bar.close()
        if session is not None:
            session.close()
    runs_file = store.finish()
    summary = summarize(campaign, runs_file)
    (out_dir / SUMMARY_FILE).write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
    if options.plots:
        from coaxgcs.campaign.plots import write_plots

        write_plots(campaign, runs_file, out_dir)
    return summary


def _drain(
    results: Iterator[tuple[int, Rows]],
    store: ResultStore,
    options: Options,
    bar: ProgressBar | None,
) -> None:
    batch: Rows = []
    runs_in_batch = 0
    last = time.monotonic()
    try:
        for _run_id, rows in results:
            batch.extend(rows)
            runs_in_batch += 1
            if bar is not None:
                bar.update(1, failed=0 if all(r["passed"] for r in rows) else 1)
            now = time.monotonic()
            if runs_in_batch >= options.batch_runs or now - last >= options.batch_seconds:
                store.write_batch(batch)
                batch, runs_in_batch, last = [], 0, now
    finally:
        # Also on Ctrl-C: every run in the batch is complete, so --resume can keep it.
        if batch:
            store.write_batch(batch)
