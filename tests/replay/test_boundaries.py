"""replay never imports coaxgcs or textual; a non-recorder MCAP (NaN tokens, nested values,
strings) decodes the same through the fallback path."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer

from replay.mcap_reader import read_mcap


@pytest.mark.e2e  # starts a process
def test_replay_imports_neither_coaxgcs_nor_textual() -> None:
    code = (
        "import sys, importlib, pkgutil, replay\n"
        "for m in pkgutil.iter_modules(replay.__path__):\n"
        "    importlib.import_module('replay.' + m.name)\n"
        "bad = sorted(k for k in sys.modules if k.split('.')[0] in ('coaxgcs', 'textual'))\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_foreign_json_falls_back_and_decodes_the_same(tmp_path: Path) -> None:
    path = tmp_path / "other.mcap"
    rows = [
        {"t": 0.5 * k, "x": (math.nan if k == 3 else k * 1.5), "tag": f"n{k}", "v": [k, k]}
        for k in range(200)
    ]
    with path.open("wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("s", "jsonschema", b"{}")
        cid = w.register_channel("/other", "json", sid)
        for k, row in enumerate(rows):
            # json.dumps writes the non-standard NaN token that pyarrow refuses.
            w.add_message(cid, 10**18 + k * 10**7, json.dumps(row).encode(), 10**18 + k * 10**7)
        w.finish()
    content = read_mcap(path)
    topic = content.topics["/other"]
    assert len(topic) == 200 and not content.truncated
    np.testing.assert_array_equal(topic.columns["t"], [r["t"] for r in rows])
    np.testing.assert_array_equal(topic.columns["x"], [r["x"] for r in rows])
    assert "v" not in topic.columns  # a list is not a signal
    assert [r["tag"] for r in topic.records] == [r["tag"] for r in rows]
    np.testing.assert_allclose(topic.log_time_s, 1e9 + np.arange(200) * 0.01)
