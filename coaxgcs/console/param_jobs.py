"""The console's parameter jobs: download, upload with read-back, gain upload, ``.parm`` files.

Each slow job runs on one job thread (parameter traffic is one conversation at a time) and
reports through the event log and notifications; a job's failure never ends the console. The
results land in the :class:`~coaxgcs.console.params_model.ParamModel` the snapshot shows.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

from coaxgcs.console.event_log import EventSink, NoticeSink
from coaxgcs.console.params_model import ParamModel
from coaxgcs.errors import CoaxgcsError, FlightTestError
from coaxgcs.link.runner import LinkRunner
from coaxgcs.wording import plural
from controller.params import Airframe, ControllerConfig

log = logging.getLogger("coaxgcs.console")


class ParamJobs:
    """Parameter traffic for the console, one job at a time; see the module docstring."""

    def __init__(
        self,
        params: ParamModel,
        *,
        require_link: Callable[[], LinkRunner],
        event: EventSink,
        notify: NoticeSink,
        airframe: Airframe,
        controller: ControllerConfig,
        restore_dir: Path,
        is_sitl: Callable[[], bool],
        connection: Callable[[], str],
    ) -> None:
        self.params = params
        self._require_link = require_link
        self._event = event
        self._notify = notify
        self._airframe = airframe
        self._controller = controller
        self._restore_dir = restore_dir
        self._is_sitl = is_sitl
        self._connection = connection
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="console-job")
        #: What the job thread is doing now ("" when idle), shown in the status bar.
        self.busy = ""
        #: Download the parameter table when the vehicle is (next) heard: at connect, and
        #: after the simulator was restarted (its table starts afresh).
        self.download_when_heard = True

    def shutdown(self) -> None:
        """Drop queued jobs; a running one finishes on its own."""
        self._pool.shutdown(wait=False, cancel_futures=True)

    def _job(self, what: str, fn: Callable[[], Any]) -> Future[Any]:
        def wrapped() -> Any:
            self.busy = what
            try:
                return fn()
            except CoaxgcsError as exc:
                self._notify(f"{what}: {exc}", "error")
                return None
            except Exception as exc:  # a bug: say it, keep the console alive, log the trace
                log.exception("%s failed", what)
                self._notify(f"{what}: internal error {type(exc).__name__}: {exc}", "error")
                return None
            finally:
                self.busy = ""

        return self._pool.submit(wrapped)

    def refresh(self) -> Future[Any]:
        """Download the whole parameter table (job)."""

        def run() -> None:
            link = self._require_link()
            self.params.begin_download()
            done = link.pull_params(timeout_s=60.0, progress=self.params.progress)
            self.params.downloaded(done, sitl=self._is_sitl())
            missing = f", {len(done.missing)} missing" if done.missing else ""
            self._event("params", f"{plural(len(done.values), 'parameter')} downloaded{missing}", 6)

        return self._job("parameter download", run)

    def download_when_heard_again(self) -> None:
        """Download the table once the vehicle is heard again (a restarted simulator's table
        starts afresh)."""
        self.download_when_heard = True

    def download_if_due(self, *, heard: bool) -> None:
        """The parameter table, downloaded in the background once the vehicle is ``heard`` (at
        connect, and after a simulator restart), as QGroundControl does."""
        if not self.download_when_heard or not heard:
            return
        self.download_when_heard = False
        self._event("params", "downloading the parameter table (at connect)", 6)
        self.refresh()

    def upload(self, values: Mapping[str, float]) -> Future[Any]:
        """Range-check, then set with read-back; the result per parameter in the snapshot."""

        def run() -> None:
            link = self._require_link()
            allowed, refused = self.params.check(values)
            results = link.set_params(allowed, timeout_s=30.0) if allowed else {}
            rows = self.params.record_results(refused, results)
            bad = [r for r in rows if not r.ok]
            for r in rows:
                self._event("param_set", f"{r.name}: {r.reason}", 6 if r.ok else 4)
            if bad:
                self._notify(
                    f"{len(bad)} of {plural(len(rows), 'parameter')} not set: {bad[0].reason}",
                    "warning",
                )
            else:
                self._notify(f"{plural(len(rows), 'parameter')} set and verified", "information")

        return self._job("parameter upload", run)

    def upload_gains(self) -> Future[Any]:
        """Upload the controller config's gains to the vehicle and switch (job)."""

        def run() -> None:
            from coaxgcs.params.gains import upload_gains

            # A roll-back that cannot finish writes its restore file next to the logs.
            report = upload_gains(
                self._require_link(),
                self._controller,
                self._airframe,
                restore_dir=self._restore_dir,
            )
            rows = self.params.record_results([], report.results)
            self._event("gains", report.summary(), 6 if report.ok else 4)
            for r in rows:  # what each gain is now, as the vehicle read it back
                self._event("param_set", f"gain {r.name}: {r.reason}", 6 if r.ok else 4)
            self._notify(report.summary(), "information" if report.ok else "warning")

        return self._job("gain upload", run)

    def save(self, path: Path | str) -> None:
        """Write the downloaded table to a ``.parm`` file."""
        from coaxgcs.params import parmfile

        values = self.params.values()
        if not values:
            raise FlightTestError("no parameters downloaded yet")
        parmfile.save(path, values, header=f"coaxgcs console, {self._connection()}")
        self._event("params", f"{plural(len(values), 'parameter')} saved to {path}", 6)

    def diff(self, path: Path | str) -> list[str]:
        """The differences from the vehicle's table to a ``.parm`` file, one per line; a file
        value outside the parameter's range (or not a value it can take) is flagged. The
        summary and every line also go to the event log."""
        from coaxgcs.params import parmfile

        table = self.params.values()
        if not table:
            raise FlightTestError(
                "no parameters downloaded yet: nothing to compare the file with (R downloads)"
            )
        d = parmfile.diff(table, parmfile.load(path))
        wanted = {**d.added, **{k: new for k, (_old, new) in d.changed.items()}}
        notes = self.params.range_notes(wanted)
        lines = d.lines(notes=notes)
        outside = f"; {len(notes)} outside their range" if notes else ""
        self._event(
            "params",
            f"diff {path}: {len(d.changed)} changed, {len(d.added)} only in the file, "
            f"{len(d.removed)} only on the vehicle{outside}",
            4 if notes else 6,
        )
        # The file's values that differ; the vehicle's others (a file may hold a few) only
        # counted in the summary.
        for name in sorted(d.changed):
            old, new = d.changed[name]
            line = f"~ {name} {parmfile.format_value(old)} -> {parmfile.format_value(new)}"
            self._event("param_diff", _noted(line, notes.get(name)), 4 if name in notes else 6)
        for name in sorted(d.added):
            line = f"+ {name} {parmfile.format_value(d.added[name])} (not on the vehicle)"
            self._event("param_diff", line, 4)
        return lines

    def load(self, path: Path | str) -> Future[Any]:
        """Upload every value of a ``.parm`` file that differs from the vehicle (job)."""
        from coaxgcs.params import parmfile

        d = parmfile.diff(self.params.values(), parmfile.load(path))
        wanted = {k: new for k, (_old, new) in d.changed.items()}
        wanted.update(d.added)
        verb = "differs" if len(wanted) == 1 else "differ"
        self._event("params", f"{path}: {plural(len(wanted), 'value')} {verb} from the vehicle", 6)
        return self.upload(wanted)


def _noted(line: str, note: str | None) -> str:
    return f"{line} ({note})" if note else line
