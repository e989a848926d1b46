"""The vehicle contract's parameter table is the one the SITL serves, the one gain upload writes
into and the one the console checks against; the ground station does not import the SITL."""

from __future__ import annotations

import ast
from pathlib import Path

from coaxgcs.config import load_airframe, load_controller
from coaxgcs.console.params_model import contract_ranges
from coaxgcs.contract import params as contract
from coaxgcs.params.gains import gain_parameters
from coaxgcs.sitl.config import load_sitl
from coaxgcs.sitl.params import build_specs

PACKAGE = Path(contract.__file__).resolve().parents[1]


def test_the_sitl_serves_the_contract_table_in_its_order() -> None:
    served = build_specs(load_sitl(), None)
    table = contract.table()
    assert [s.name for s in served] == [s.name for s in table]
    assert [(s.kind, s.lo, s.hi, s.group) for s in served] == [
        (s.kind, s.lo, s.hi, s.group) for s in table
    ]
    assert contract_ranges() == {s.name: (s.lo, s.hi, s.doc) for s in table}


def test_gain_upload_writes_only_contract_parameters_with_the_one_mapping() -> None:
    controller, airframe = load_controller(), load_airframe()
    planned = gain_parameters(controller, airframe)
    names = {s.name for s in contract.table()}
    assert set(planned) <= names and contract.APPLY_PARAM not in planned
    assert planned["MPC_N"] == controller.mpc.horizon
    assert planned["ESO_TUNE"] == contract.ESO_TUNE_GAIN
    # every value the default controller file gives is one the vehicle accepts
    specs = {s.name: s for s in contract.table()}
    assert [n for n, v in planned.items() if specs[n].problem(v) is not None] == []


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


def test_no_ground_station_module_imports_the_sitl_except_its_launcher() -> None:
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel.startswith("sitl/") or rel == "commands/sitl.py":
            continue
        for module in _imports(path):
            if module.startswith("coaxgcs.sitl") and module != "coaxgcs.sitl.launcher":
                offenders.append(f"{rel}: {module}")
    assert offenders == []


def test_the_contract_imports_neither_the_sitl_nor_the_ground_station() -> None:
    for path in sorted((PACKAGE / "contract").glob("*.py")):
        bad = [m for m in _imports(path) if m.startswith("coaxgcs.") and not m.startswith(
            ("coaxgcs.contract", "coaxgcs.wire.codec", "coaxgcs.errors"))]  # fmt: skip
        assert bad == [], f"{path.name}: {bad}"


def test_one_mode_table_and_one_horizon_range() -> None:
    from coaxgcs.contract import modes, profiles
    from controller.params import ONBOARD_HORIZON_RANGE

    assert profiles.COAXGCS_MODES is modes.MODE_NAMES
    spec = {s.name: s for s in contract.table()}["MPC_N"]
    assert (spec.lo, spec.hi) == ONBOARD_HORIZON_RANGE == (1, 30)
