"""Where a campaign's runs execute: in this process, on a ``LocalCluster``, or on any Dask
scheduler.

Every backend yields ``(run_id, rows)`` as runs finish, with at most ``window`` runs submitted
and not yet collected (memory stays bounded whatever the number of runs). The rows of a run do
not depend on the backend: each run is a pure function of the campaign and its index
(:func:`controller.campaign.run_spec`).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any, Literal

from coaxgcs.campaign.runs import run_rows
from coaxgcs.errors import CoaxgcsError
from controller.campaign import Campaign, RunSpec

Rows = list[dict[str, Any]]
Backend = Literal["serial", "dask"]


def _one_thread_blas() -> None:
    # Small matrices in a loop: a multi-threaded BLAS only adds stalls (LIBRARY-NOTES.md), and
    # worker processes inherit this environment.
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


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
    n = workers if workers is not None else (os.cpu_count() or 1)
    cluster = LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
    )
    return DaskSession(Client(cluster), cluster, n)


def run_dask(
    session: DaskSession,
    campaign: Campaign,
    specs: Iterable[RunSpec],
    *,
    window: int | None = None,
    on_submit: Callable[[int], None] | None = None,
) -> Iterator[tuple[int, Rows]]:
    """Each run as one Dask task, at most ``window`` in flight (default 4 per worker)."""
    from distributed import as_completed

    client = session.client
    limit = window if window is not None else max(8, 4 * session.n_workers)
    [campaign_f] = client.scatter([campaign], broadcast=True)
    it = iter(specs)
    pending = as_completed()

    def submit_next() -> bool:
        spec = next(it, None)
        if spec is None:
            return False
        fut = client.submit(
            run_rows, campaign_f, spec, key=f"run-{campaign.name}-{spec.index}", pure=False
        )
        pending.add(fut)
        if on_submit is not None:
            on_submit(spec.index)
        return True

    for _ in range(limit):
        if not submit_next():
            break
    for fut in pending:
        try:
            rows: Rows = fut.result()
        except Exception as exc:  # a worker lost, or a task killed: the run is an error row
            raise CoaxgcsError(f"dask task {fut.key} failed: {type(exc).__name__}: {exc}") from exc
        run_id = int(rows[0]["run_id"])
        fut.release()
        submit_next()
        yield run_id, rows
