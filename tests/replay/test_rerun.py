"""The .rrd recording reads back with every signal and the Figure 9 blueprint."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from replay.errors import LogWriteError
from replay.mcap_log import load_mcap
from replay.rerun_view import display_available, spawn_viewer, write_rrd
from tests.replay.mcap_fixtures import write_flight


def test_rrd_reads_back_with_entities_and_blueprint(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("RERUN", raising=False)
    mcap = tmp_path / "flight.mcap"
    write_flight(mcap, (0.1, -0.1), hold_s=2.0)
    log = load_mcap(mcap)
    rrd = tmp_path / "flight.rrd"
    written = write_rrd(log, rrd)
    reader = RrdReader(rrd)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    rows: dict[str, int] = {}
    for chunk in reader.stream():
        if not chunk.is_static:
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    for panel in ("angle", "rate", "pwm"):
        for kind in ("actual", "expected"):
            assert rows[f"/roll/{panel}/{kind}"] == len(log), (panel, kind)
    # Every logged signal: each numeric field of each topic with a value (an all-null field,
    # here expected_pwm_yaw_us, has nothing to plot), under /log/<topic>/<field>.
    checked = 0
    for topic, stream in log.streams.items():
        for field, values in stream.columns.items():
            path = f"/log/{topic.strip('/').replace('/', '_')}/{field}"
            finite = int(np.isfinite(values).sum())
            assert (path in written) == (finite > 0), path
            assert rows.get(path, 0) == finite, path
            checked += finite > 0
    # attitude 3 + rates 3 + servo 17 + reference 4 + off-board cycle 11 + events 2
    assert checked == 40
    assert rows["/events/steps"] == 2
    # The blueprint: Figure 9's three time-series panels for roll.
    origins = []
    for chunk in reader.stream(store=reader.blueprints()[0]):
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "ViewBlueprint:class_identifier" in names:
            assert batch.column("ViewBlueprint:class_identifier").to_pylist() == [["TimeSeries"]]
            origins += batch.column("ViewBlueprint:space_origin").to_pylist()
    assert sorted(o[0] for o in origins) == ["/roll/angle", "/roll/pwm", "/roll/rate"]


def test_disabled_rerun_is_an_error_not_an_empty_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("RERUN", "off")
    mcap = tmp_path / "f.mcap"
    write_flight(mcap, (0.1,), hold_s=1.0)
    with pytest.raises(LogWriteError, match="RERUN=off"):
        write_rrd(load_mcap(mcap), tmp_path / "x.rrd")


def test_no_viewer_without_a_display(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    assert not display_available()
    assert spawn_viewer("nothing.rrd") is False
