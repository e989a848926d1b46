"""``--json`` output stays one JSON document on stdout: what OSQP prints (its errors go to
standard output) and what child processes print go to stderr. A 1,000-run robustness campaign
printed dozens of ``ERROR in osqp_update_data_mat`` lines ahead of its summary, which then did
not parse. Checked in a real process with its stdout a pipe, as ``... --json | jq`` has it
(pytest's own capture would catch the solver's writes before they reach a descriptor)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

SCRIPT = """
import os, subprocess, sys
import numpy as np, osqp, scipy.sparse as sp
from coaxgcs.commands.pipes import native_stdout_to_stderr

def osqp_prints_an_error():
    solver = osqp.OSQP()
    eye = sp.csc_matrix(np.eye(2))
    solver.setup(P=eye, q=np.zeros(2), A=eye, l=-np.ones(2), u=np.ones(2), verbose=False)
    solver.update(Px=np.array([-1e6, -1e6]))  # a cost that is not convex: OSQP complains

if sys.argv[1] == "guarded":
    with native_stdout_to_stderr():
        osqp_prints_an_error()
        os.write(1, b"written on fd 1\\n")
        subprocess.run(["/bin/sh", "-c", "echo from a child process"], check=True)
else:
    osqp_prints_an_error()
print('{"ok": true}')
"""


def _run(mode: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", SCRIPT, mode], capture_output=True, text=True, timeout=60, check=True
    )


@pytest.mark.e2e  # a Python process, its stdout a pipe
def test_solver_and_child_output_go_to_stderr_and_the_json_is_alone() -> None:
    plain = _run("plain")
    assert "ERROR in osqp_update_data_mat" in plain.stdout  # the guard is needed
    guarded = _run("guarded")
    assert json.loads(guarded.stdout) == {"ok": True}
    for text in ("ERROR in osqp_update_data_mat", "written on fd 1", "from a child process"):
        assert text in guarded.stderr, text


def test_sim_json_is_the_only_thing_on_stdout(capfd: pytest.CaptureFixture[str]) -> None:
    from coaxgcs.cli import main
    from coaxgcs.config import CONFIG_DIR

    scenario = CONFIG_DIR / "scenarios" / "paper-disturbance.toml"
    assert main(["sim", str(scenario), "--json"]) == 0
    out, _ = capfd.readouterr()
    assert json.loads(out)["scenario"]  # one document, nothing before or after it
