"""A campaign's results on disk: parquet parts while it runs, ``runs.parquet`` at the end.

While running, each batch of finished runs becomes one complete parquet file
``DIR/parts/part-<session>-<n>.parquet`` (written to a temporary name, then renamed, so a kill
never leaves half a file). ``--resume`` reads the ``run_id`` column of every part (and of
``runs.parquet``) to skip what is done. At the end, :meth:`ResultStore.finish` writes
``DIR/runs.parquet`` in run order, one run-id range at a time (bounded memory), and removes the
parts. The schema is fixed by the campaign (its varied columns), so every part has the same one.
"""

from __future__ import annotations

import os
import shutil
import uuid
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import pyarrow as pa  # type: ignore[import-untyped]
import pyarrow.compute as pc  # type: ignore[import-untyped]
import pyarrow.dataset as ds  # type: ignore[import-untyped]
import pyarrow.parquet as pq  # type: ignore[import-untyped]

from coaxgcs.campaign.runs import METRICS
from coaxgcs.errors import CoaxgcsError
from controller.campaign import Campaign

RUNS_FILE = "runs.parquet"
PARTS_DIR = "parts"
#: Runs per row group of the final file (and per range of its ordered rewrite).
RANGE_RUNS = 2000


def schema_for(campaign: Campaign) -> pa.Schema:
    """The rows' schema: identity, the varied values, the metrics, the outcome."""
    fields = [
        pa.field("run_id", pa.int64()),
        pa.field("seed", pa.int64()),
        pa.field("controller", pa.string()),
        *[pa.field(c, pa.float64()) for c in campaign.columns],
        pa.field("axis", pa.string()),
        pa.field("step_rad", pa.float64()),
        *[pa.field(m, pa.float64()) for m in METRICS],
        pa.field("solver_failures", pa.int64()),
        pa.field("diverged", pa.bool_()),
        pa.field("step_time_us_p50", pa.float64()),
        pa.field("status", pa.string()),
        pa.field("error", pa.string()),
        pa.field("passed", pa.bool_()),
        pa.field("fail_causes", pa.string()),
    ]
    return pa.schema(fields, metadata={b"campaign": campaign.name.encode()})


class ResultStore:
    """The results directory of one campaign (module docstring)."""

    def __init__(self, out_dir: Path, campaign: Campaign) -> None:
        self.dir = Path(out_dir)
        self.campaign = campaign
        self.schema = schema_for(campaign)
        self.parts = self.dir / PARTS_DIR
        self.runs_file = self.dir / RUNS_FILE
        self._session = uuid.uuid4().hex[:8]
        self._n = 0

    def prepare(self, resume: bool) -> set[int]:
        """Create the directory; return the run ids already done (``resume``) or refuse to
        overwrite earlier results (without ``resume``)."""
        self.dir.mkdir(parents=True, exist_ok=True)
        existing = self._files()
        if existing and not resume:
            raise CoaxgcsError(
                f"{self.dir}: holds results of an earlier campaign; use --resume to continue "
                "it or choose another --out"
            )
        self.parts.mkdir(exist_ok=True)
        for tmp in self.parts.glob("*.tmp"):
            tmp.unlink()  # a batch that a kill interrupted: its runs are not done
        done: set[int] = set()
        for f in existing:
            try:
                table = pq.read_table(f, columns=["run_id"])
            except (pa.ArrowInvalid, OSError) as exc:
                raise CoaxgcsError(
                    f"{f}: cannot read ({exc}); remove it to re-run its runs"
                ) from None
            done.update(int(v) for v in pc.unique(table["run_id"]).to_pylist())
        return done

    def _files(self) -> list[Path]:
        files = sorted(self.parts.glob("*.parquet")) if self.parts.is_dir() else []
        if self.runs_file.is_file():
            files.append(self.runs_file)
        return files

    def write_batch(self, rows: list[dict[str, Any]]) -> Path:
        """One batch of rows as a new complete part file."""
        table = pa.Table.from_pylist(rows, schema=self.schema)
        self._n += 1
        final = self.parts / f"part-{self._session}-{self._n:06d}.parquet"
        tmp = final.with_suffix(".tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, final)
        return final

    def finish(self) -> Path:
        """Merge the parts (and an earlier ``runs.parquet``) into ``runs.parquet``, in run order."""
        files = self._files()
        tmp = self.dir / (RUNS_FILE + ".tmp")
        if not files:
            pq.write_table(self.schema.empty_table(), tmp)
            os.replace(tmp, self.runs_file)
            return self.runs_file
        dataset = ds.dataset([str(f) for f in files], schema=self.schema, format="parquet")
        controllers = {c: i for i, c in enumerate(self.campaign.controllers)}
        axes = {"roll": 0, "pitch": 1, "yaw": 2}
        with pq.ParquetWriter(tmp, self.schema) as writer:
            for table in _ranges(dataset, self.campaign.n_runs):
                if table.num_rows == 0:
                    continue
                key_c = pa.array(
                    [controllers.get(c, len(controllers)) for c in table["controller"].to_pylist()]
                )
                key_a = pa.array([axes.get(a, 3) for a in table["axis"].to_pylist()])
                table = table.append_column("_c", key_c).append_column("_a", key_a)
                table = table.sort_by(
                    [("run_id", "ascending"), ("_c", "ascending"), ("_a", "ascending")]
                )
                writer.write_table(table.drop_columns(["_c", "_a"]))
        os.replace(tmp, self.runs_file)
        shutil.rmtree(self.parts, ignore_errors=True)
        return self.runs_file


def _ranges(dataset: ds.Dataset, n_runs: int) -> Iterator[pa.Table]:
    for start in range(0, max(n_runs, 1), RANGE_RUNS):
        f = (ds.field("run_id") >= start) & (ds.field("run_id") < start + RANGE_RUNS)
        yield dataset.to_table(filter=f)


def read_rows(path: Path, columns: Iterable[str] | None = None) -> pa.Table:
    """``runs.parquet`` (or the columns asked for)."""
    return pq.read_table(path, columns=list(columns) if columns is not None else None)
