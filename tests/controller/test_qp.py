"""controller.qp against OSQP's failure modes that print instead of raising."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from controller.params import SolverConfig
from controller.qp import FixedPatternQP


def test_a_kkt_matrix_that_is_not_quasidefinite_is_never_reported_solved(
    capfd: pytest.CaptureFixture[str],
) -> None:
    # Two constraint rows equal to 1e-15 at 1e6, 1e9, then 1e12, equilibrated: at 1e12 OSQP's
    # refactorization prints "new KKT matrix is not quasidefinite" and carries on. The solve
    # must not say "solved" (the MPC then takes its fallback), and the next sane update must
    # solve again.
    P = sp.csc_matrix(np.eye(2))
    A = sp.csc_matrix(np.array([[1.0, 1.0], [1.0, -1.0]]))
    qp = FixedPatternQP(P, np.array([1.0, 2.0]), A, -np.ones(2), np.ones(2), SolverConfig())
    assert qp.solve().ok
    outcomes = []
    for big in (1e6, 1e9, 1e12):
        assert qp.update(Ax=np.array([big, big, big, big * (1 + 1e-15)])) is None
        outcomes.append(qp.solve())
    assert "not quasidefinite" in capfd.readouterr().out
    assert outcomes[0].ok  # 1e6 is still solved
    assert not outcomes[1].ok and not outcomes[2].ok  # inaccurate, then the broken KKT
    assert outcomes[2].status != "solved"
    assert qp.update(Ax=A.data.copy()) is None
    good = qp.solve()
    assert good.ok
    np.testing.assert_allclose(good.x, [0.0, -1.0], atol=1e-4)
