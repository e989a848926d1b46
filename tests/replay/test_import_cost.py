"""Loading a log and measuring its steps imports neither the solvers nor scipy.signal/ndimage.

``controller/__init__`` imports its public names on first use (PEP 562), so the replay path,
which needs only ``controller.metrics`` and ``controller.quaternion``, starts fast (issue 13
item 7: most of a ``.ulg``'s start-up was the controller package's imports).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import controller

ULOG = Path(__file__).resolve().parents[1] / "data" / "px4_sample_log_small.ulg"


def test_every_public_controller_name_still_resolves() -> None:
    for name in controller.__all__:
        assert getattr(controller, name) is not None, name
    assert set(controller.__all__) <= set(dir(controller))
    with pytest.raises(AttributeError, match="no attribute 'not_a_name'"):
        _ = controller.not_a_name


@pytest.mark.e2e
def test_the_replay_path_does_not_import_the_solvers_or_scipy_signal() -> None:
    code = (
        "import sys\n"
        "import replay.foreign, replay.log, replay.mcap_log, replay.metrics, replay.steps\n"
        "log = replay.log.load(sys.argv[1])\n"
        "ms = [replay.metrics.step_metrics(log, s) for s in replay.steps.find_steps(log, 'roll')]\n"
        "print(' '.join(sorted(sys.modules)))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, str(ULOG)], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    loaded = set(proc.stdout.split())
    assert "controller.metrics" in loaded  # the path under test did run
    heavy = {"scipy.signal", "scipy.ndimage", "controller.mpc", "controller.sim", "control"}
    assert not heavy & loaded, heavy & loaded
