"""Campaigns run for real: serial and Dask agree, runs that fail are recorded, resume, --only."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pyarrow.parquet as pq  # type: ignore[import-untyped]
import pytest

from coaxgcs.campaign.execute import Options, run_campaign
from coaxgcs.campaign.runs import TIMING_COLUMNS
from coaxgcs.campaign.spec import load_campaign
from coaxgcs.cli import main
from tests.coaxgcs.campaign.conftest import TINY, write

ENV = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[3])}


def _rows(path: Path) -> list[dict[str, object]]:
    """runs.parquet without the wall-clock columns."""
    table = pq.read_table(path).drop_columns(list(TIMING_COLUMNS))
    return table.to_pylist()


#: TINY varying one parameter, ``delay_s``: one pass-rate figure to draw instead of six (the
#: figures of the other parameters are drawn by the same function; their number is not tested).
ONE_VARIED = TINY[: TINY.index("[vary.inertia_scale]")] + TINY[TINY.index("[vary.delay_s]") :]


def test_serial_campaign_writes_rows_summary_and_plots(tmp_path: Path) -> None:
    out = tmp_path / "out"
    one = write(tmp_path, ONE_VARIED)
    assert main(["campaign", str(one), "--out", str(out), "--backend", "serial", "--json"]) == 0
    rows = _rows(out / "runs.parquet")
    assert len(rows) == 4 * 2 * 3  # runs x controllers x axes
    assert [r["run_id"] for r in rows[:6]] == [0] * 6
    assert [r["controller"] for r in rows[:6]] == ["proposed"] * 3 + ["smc"] * 3
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["controllers"]) == {"proposed", "smc"}
    for c in summary["controllers"].values():
        assert c["runs"] == 4 and 0 <= c["passed"] <= 4
    assert (out / "metrics.png").stat().st_size > 1000
    assert (out / "pass_rate_delay_s.png").exists()
    assert not (out / "parts").exists()


def test_rows_are_the_numbers_of_coaxgcs_sim(
    tiny: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--only writes the run's scenario; coaxgcs sim --json on it gives the row's metrics."""
    out = tmp_path / "only"
    assert main(["campaign", str(tiny), "--only", "2", "--out", str(out), "--json"]) == 0
    run = json.loads(capsys.readouterr().out)
    assert main(["sim", str(out / "run-2-smc.toml"), "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)["controllers"]["smc"]
    for row in (r for r in run["rows"] if r["controller"] == "smc"):
        for k, v in sim["axes"][row["axis"]].items():
            assert row[k] == v, (row["axis"], k)


def test_a_run_that_fails_is_recorded_and_the_campaign_goes_on(tmp_path: Path) -> None:
    text = TINY + '\n[grid.x0_angle_rad]\naxes = ["pitch"]\nvalues = [0.1, 1.55]\n'
    campaign = load_campaign(write(tmp_path, text))
    out = tmp_path / "out"
    summary = run_campaign(campaign, out, Options(backend="serial", plots=False, progress=False))
    rows = pq.read_table(out / "runs.parquet").to_pylist()
    bad = [r for r in rows if r["x0_angle_rad.pitch"] == 1.55]
    good = [r for r in rows if r["x0_angle_rad.pitch"] == 0.1]
    assert bad and all(r["status"] == "error" and "x0" in r["error"] for r in bad)
    assert good and all(r["status"] in ("ok", "diverged") for r in good)
    assert summary["controllers"]["proposed"]["failures_by_cause"]["error"] == 4


@pytest.mark.e2e
def test_serial_and_local_cluster_give_identical_rows(tiny: Path, tmp_path: Path) -> None:
    campaign = load_campaign(tiny)
    run_campaign(campaign, tmp_path / "s", Options(backend="serial", plots=False, progress=False))
    run_campaign(
        campaign, tmp_path / "d", Options(backend="dask", workers=2, plots=False, progress=False)
    )
    assert _rows(tmp_path / "s" / "runs.parquet") == _rows(tmp_path / "d" / "runs.parquet")


@pytest.mark.e2e
def test_chunked_dask_tasks_give_the_serial_rows_and_report_cpu(tiny: Path) -> None:
    # 4 runs in tasks of 3: two tasks (3 + 1 runs), each reporting the CPU its runs took.
    from coaxgcs.campaign.backends import connect, run_dask, run_serial
    from controller.campaign import run_specs

    campaign = load_campaign(tiny)
    serial = dict(run_serial(campaign, run_specs(campaign)))
    chunks: list[tuple[int, float]] = []
    session = connect(2, None)
    try:
        got = dict(
            run_dask(
                session,
                campaign,
                run_specs(campaign),
                chunk=3,
                on_chunk=lambda n, cpu: chunks.append((n, cpu)),
            )
        )
    finally:
        session.close()

    def strip(rows: list[dict[str, object]]) -> list[dict[str, object]]:
        return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]

    assert sorted(got) == sorted(serial) == [0, 1, 2, 3]
    assert all(strip(got[i]) == strip(serial[i]) for i in serial)
    assert sorted(n for n, _ in chunks) == [1, 3]
    assert all(cpu > 0.0 for _, cpu in chunks)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _coaxgcs_cli() -> str:
    return str(Path(sys.executable).with_name("coaxgcs"))


def _dask_cli() -> str:
    return str(Path(sys.executable).with_name("dask"))


@pytest.fixture()
def dask_cluster(tmp_path: Path) -> Iterator[str]:
    """A real ``dask scheduler`` and one ``dask worker`` on loopback, as subprocesses."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    logs = tmp_path / "dask-logs"
    logs.mkdir()
    procs = [
        subprocess.Popen(
            [
                _dask_cli(),
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                str(port),
                "--no-dashboard",
            ],
            stdout=subprocess.DEVNULL,
            stderr=(logs / "scheduler.log").open("w"),
            env=ENV,
        )
    ]
    procs.append(
        subprocess.Popen(
            [
                _dask_cli(),
                "worker",
                address,
                "--host",
                "127.0.0.1",
                "--nworkers",
                "1",
                "--nthreads",
                "1",
                "--no-dashboard",
                "--local-directory",
                str(tmp_path / "w"),
            ],
            stdout=subprocess.DEVNULL,
            stderr=(logs / "worker.log").open("w"),
            env=ENV,
        )
    )
    try:
        # Up, with its worker, before the test starts: a loaded machine takes seconds to start
        # them, and the test is about the campaign, not about dask's start-up.
        from distributed import Client

        with Client(address, timeout="60s") as client:
            client.wait_for_workers(1, timeout=60)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@pytest.mark.e2e
def test_campaign_through_a_running_scheduler(
    tiny: Path, tmp_path: Path, dask_cluster: str
) -> None:
    out = tmp_path / "sched"
    proc = subprocess.run(
        [
            _coaxgcs_cli(),
            "campaign",
            str(tiny),
            "--out",
            str(out),
            "--scheduler",
            dask_cluster,
            "--json",
            "--no-plots",
        ],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert f"dask: {dask_cluster}" in proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["runs"] == 4
    serial = tmp_path / "serial"
    run_campaign(
        load_campaign(tiny), serial, Options(backend="serial", plots=False, progress=False)
    )
    assert _rows(out / "runs.parquet") == _rows(serial / "runs.parquet")


@pytest.mark.e2e
def test_resume_after_a_kill(tmp_path: Path) -> None:
    path = write(tmp_path, TINY.replace("runs = 4", "runs = 12"))
    out = tmp_path / "out"
    cmd = [
        _coaxgcs_cli(),
        "campaign",
        str(path),
        "--out",
        str(out),
        "--backend",
        "serial",
        "--batch-runs",
        "1",
        "--no-plots",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV)
    parts = out / "parts"
    try:
        # Wait for the event (two parts on disk), not for a time: then kill it mid-campaign.
        while proc.poll() is None and len(list(parts.glob("*.parquet"))) < 2:
            time.sleep(0.05)
        assert proc.poll() is None, "the campaign finished before it could be killed"
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not (out / "runs.parquet").exists()
    # Without --resume the directory is refused; with it only the missing runs run.
    assert main(["campaign", str(path), "--out", str(out), "--backend", "serial"]) == 1
    done = {r["run_id"] for f in parts.glob("*.parquet") for r in pq.read_table(f).to_pylist()}
    assert 2 <= len(done) < 12
    assert (
        main(
            [
                "campaign",
                str(path),
                "--out",
                str(out),
                "--backend",
                "serial",
                "--resume",
                "--no-plots",
            ]
        )
        == 0
    )
    fresh = tmp_path / "fresh"
    run_campaign(load_campaign(path), fresh, Options(backend="serial", plots=False, progress=False))
    assert _rows(out / "runs.parquet") == _rows(fresh / "runs.parquet")


@pytest.mark.e2e
def test_sigterm_keeps_the_finished_runs(tmp_path: Path) -> None:
    """SIGTERM writes the batch in hand (here every run so far: one batch of 1000) before
    exiting, so --resume loses none of the runs the progress bar counted."""
    path = write(tmp_path, TINY.replace("runs = 4", "runs = 40"))
    out = tmp_path / "out"
    cmd = [_coaxgcs_cli(), "campaign", str(path), "--out", str(out), "--backend", "serial",
           "--batch-runs", "1000", "--no-plots"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=ENV)
    assert proc.stderr is not None
    seen, counted = b"", 0
    while counted < 3:  # the progress bar (redrawn at most 4 times a second) counted three runs
        ch = proc.stderr.read(1)
        assert ch, "the campaign ended before three runs"
        seen += ch
        counted = max([0, *(int(n) for n in re.findall(rb"\] (\d+)/40 runs", seen))])
    proc.send_signal(signal.SIGTERM)
    proc.stderr.read()
    assert proc.wait(timeout=60) == 130
    done = {
        r["run_id"] for f in (out / "parts").glob("*.parquet") for r in pq.read_table(f).to_pylist()
    }
    assert len(done) >= counted


def test_oscillation_amplitude_of_an_axis_is_fitted_at_its_own_sine() -> None:
    # Robustness run 32: roll's sine (6.5 rad/s² at 3.6 rad/s) is the strongest, pitch has its
    # own (1.6 at 2.7 rad/s). The pitch amplitude must be that of pitch's oscillation (about
    # half its peak-to-peak over the second half), not that of its small component at roll's
    # frequency (0.0035 rad where pitch swings by 0.02 rad before the fix).
    from coaxgcs.config import CONFIG_DIR
    from coaxgcs.sim_measure import simulate_and_measure
    from controller.campaign import run_spec, scenario_for

    campaign = load_campaign(CONFIG_DIR / "campaigns" / "robustness.toml")
    scenario = scenario_for(campaign, run_spec(campaign, 32), "proposed")
    results, metrics = simulate_and_measure(scenario)
    r = results["proposed"]
    pitch_e = r.error_rad[r.t >= 10.0, 1]
    half_ptp = 0.5 * (pitch_e.max() - pitch_e.min())
    amp = metrics["proposed"].axes["pitch"].oscillation_amplitude_rad
    assert half_ptp > 0.01
    assert amp == pytest.approx(half_ptp, rel=0.2)
