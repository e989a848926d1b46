"""Where a campaign's runs execute: in this process, on a ``LocalCluster``, or on any Dask
scheduler.

Every backend yields ``(run_id, rows)`` as runs finish, with at most ``window`` runs submitted
and not yet collected (memory stays bounded whatever the number of runs). The rows of a run do
not depend on the backend: each run is a pure function of the campaign and its index
(:func:`controller.campaign.run_spec`).
"""

from __future__ import annotations

import contextlib
import itertools
import os
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any, Literal

from coaxgcs.campaign.runs import run_rows
from coaxgcs.errors import CoaxgcsError
from controller.campaign import Campaign, RunSpec

Rows = list[dict[str, Any]]
Backend = Literal["serial", "dask"]


#: Small matrices in a loop: a multi-threaded BLAS only adds stalls (LIBRARY-NOTES.md).
ONE_THREAD_BLAS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: Runs per Dask task by default: a task costs the scheduler some ms and a round trip, a run
#: about 150 ms of CPU, and a chunk much larger than this leaves a worker idle at the end.
DEFAULT_CHUNK = 16


def _one_thread_blas() -> None:
    # This process, and the worker processes, which also get it through the nanny's env.
    for var, value in ONE_THREAD_BLAS.items():
        os.environ.setdefault(var, value)


def run_chunk(campaign: Campaign, specs: list[RunSpec]) -> tuple[list[Rows], float]:
    """The rows of each run of ``specs`` (one Dask task), and the CPU seconds they took here."""
    cpu0 = time.process_time()
    rows = [run_rows(campaign, spec) for spec in specs]
    return rows, time.process_time() - cpu0


def run_serial(campaign: Campaign, specs: Iterable[RunSpec]) -> Iterator[tuple[int, Rows]]:
    """Each run in this process, in order."""
    for spec in specs:
        yield spec.index, run_rows(campaign, spec)


@dataclass
class DaskSession:
    """A connected Dask client and, for an embedded cluster, the cluster itself."""

    client: Any
    cluster: Any | None
    n_workers: int

    @property
    def dashboard(self) -> str | None:
        """The dashboard's address, when the scheduler serves one."""
        link = getattr(self.client, "dashboard_link", None)
        return str(link) if link else None

    def close(self) -> None:
        """Disconnect, and stop an embedded cluster."""
        with contextlib.suppress(Exception):
            self.client.close()
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close()


def connect(workers: int | None, scheduler: str | None) -> DaskSession:
    """A client on ``scheduler`` (``tcp://HOST:PORT``), or on a new ``LocalCluster`` of
    ``workers`` single-threaded processes on loopback (default: the CPU count)."""
    _one_thread_blas()
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise CoaxgcsError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        info = client.scheduler_info()
        n = max(1, len(info.get("workers", {})))
        return DaskSession(client, None, n)
    import dask

    n = workers if workers is not None else (os.cpu_count() or 1)
    # The workers' statistical profiler samples every thread every 10 ms: CPU taken from the
    # runs on a loaded 2-core machine, for a dashboard nobody reads during a campaign.
    dask.config.set({"distributed.worker.profile.enabled": False})
    cluster = LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
        env=dict(ONE_THREAD_BLAS),
    )
    return DaskSession(Client(cluster), cluster, n)


def run_dask(
    session: DaskSession,
    campaign: Campaign,
    specs: Iterable[RunSpec],
    *,
    window: int | None = None,
    chunk: int = DEFAULT_CHUNK,
    on_submit: Callable[[int], None] | None = None,
    on_chunk: Callable[[int, float], None] | None = None,
) -> Iterator[tuple[int, Rows]]:
    """The runs in Dask tasks of ``chunk`` runs each, at most ``window`` tasks in flight
    (default 2 per worker); the campaign is scattered to every worker once, not sent per task.

    ``on_submit(run_id)`` for each run submitted; ``on_chunk(runs, cpu_s)`` for each task done,
    with the CPU time its runs took on the worker.
    """
    from distributed import as_completed

    if chunk < 1:
        raise ValueError(f"chunk: expected >= 1, got {chunk}")
    client = session.client
    limit = window if window is not None else max(4, 2 * session.n_workers)
    # hash=False: a key of its own, so another run_dask of the same campaign releasing its copy
    # cannot take this one away ("lost dependencies").
    [campaign_f] = client.scatter([campaign], broadcast=True, hash=False)
    it = iter(specs)
    pending = as_completed()

    def submit_next() -> bool:
        batch = list(itertools.islice(it, chunk))
        if not batch:
            return False
        key = f"runs-{campaign.name}-{batch[0].index}-{batch[-1].index}"
        pending.add(client.submit(run_chunk, campaign_f, batch, key=key, pure=False))
        if on_submit is not None:
            for spec in batch:
                on_submit(spec.index)
        return True

    for _ in range(limit):
        if not submit_next():
            break
    for fut in pending:
        try:
            rows_of_runs, cpu_s = fut.result()
        except Exception as exc:  # a worker lost, or a task killed: the run is an error row
            raise CoaxgcsError(f"dask task {fut.key} failed: {type(exc).__name__}: {exc}") from exc
        fut.release()
        submit_next()
        if on_chunk is not None:
            on_chunk(len(rows_of_runs), cpu_s)
        for rows in rows_of_runs:
            yield int(rows[0]["run_id"]), rows
