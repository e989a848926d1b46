"""OSQP with a fixed sparsity pattern: set up once, update values, validate every update.

Three pitfalls of osqp 1.x shape this module (``shared/LIBRARY-NOTES.md``):

- ``scipy.sparse`` drops explicit zeros, and a Jacobian entry that is exactly zero at one point
  is not at the next. :class:`SparsityPattern` builds the CSC structure from a *structural* mask
  and keeps a (block, entry) -> data-index map, so every later update has the same length and
  order.
- ``OSQP.update()`` with a wrong length, ``l > u`` or a NaN prints a C error, raises nothing,
  keeps the old data and may still report "solved". :meth:`FixedPatternQP.update` checks every
  array first and applies nothing (returning the reason) when one is bad.
- Every matrix update makes OSQP recompute its Ruiz scaling. With ``own_scaling=True`` the
  scaling is computed once here, on the matrices given at set-up (so give representative
  values there, not placeholders), OSQP runs with ``scaling=0`` on the pre-scaled problem, and
  each update is scaled by a fixed per-entry multiplier. Tolerances then apply to the scaled
  problem (as OSQP's own ``scaled_termination`` would).

The problem is set up through ``osqp.OSQP.setup`` (with copies, since osqp may alias what it is
given); updates and solves call the compiled solver object behind it directly
(``update_data_vec``, ``update_data_mat``, ``solve``, ``info``, ``solution``): the Python
wrapper's bookkeeping (a copy of the matrix for derivatives, a namespace of every info field)
costs more than the solve of a small QP. The arrays passed there are validated and owned here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import NDArray

from controller.params import SolverConfig

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: OSQP's "infinity": bounds beyond it are treated as absent.
OSQP_INFTY = 1e30


class SparsityPattern:
    """A sparse matrix assembled from named blocks whose structure never changes.

    Each block covers ``mask`` (a boolean array) placed at ``(row, col)``; its entries are listed
    in row-major order of the mask's ``True`` cells. :meth:`indices` returns, for a block, the
    positions of those entries in the CSC data array, so ``data[pattern.indices(name)] =
    values[mask]`` updates the block in place.
    """

    def __init__(self, shape: tuple[int, int]) -> None:
        self.shape = shape
        self._rows: list[IntArray] = []
        self._cols: list[IntArray] = []
        self._vals: list[FloatArray] = []
        self._blocks: dict[str, tuple[int, int]] = {}  # name -> (start, stop) in entry order
        self._count = 0
        self._order: IntArray | None = None
        self._position: IntArray | None = None

    def add(
        self,
        name: str,
        row: int,
        col: int,
        values: FloatArray,
        mask: NDArray[np.bool_] | None = None,
    ) -> None:
        """Place the block ``values`` (2-D) at ``(row, col)``; ``mask`` picks the structural cells.

        Without ``mask`` every cell is structural, zeros included.
        """
        if self._order is not None:
            raise RuntimeError("pattern already built")
        if name in self._blocks:
            raise ValueError(f"block {name!r} added twice")
        vals = np.atleast_2d(np.asarray(values, dtype=float))
        m = np.ones(vals.shape, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        if m.shape != vals.shape:
            raise ValueError(f"block {name!r}: mask {m.shape} does not match values {vals.shape}")
        r, c = np.nonzero(m)
        r = r + row
        c = c + col
        if r.size and (r.max() >= self.shape[0] or c.max() >= self.shape[1] or row < 0 or col < 0):
            raise ValueError(f"block {name!r} does not fit in a {self.shape} matrix")
        self._rows.append(r.astype(np.int64))
        self._cols.append(c.astype(np.int64))
        self._vals.append(vals[m])
        self._blocks[name] = (self._count, self._count + r.size)
        self._count += r.size

    def build(self) -> sp.csc_matrix:
        """The CSC matrix with every structural entry kept, zeros included."""
        rows = np.concatenate(self._rows) if self._rows else np.zeros(0, np.int64)
        cols = np.concatenate(self._cols) if self._cols else np.zeros(0, np.int64)
        vals = np.concatenate(self._vals) if self._vals else np.zeros(0)
        key = cols * self.shape[0] + rows
        if np.unique(key).size != key.size:
            raise ValueError("overlapping blocks in the sparsity pattern")
        order = np.lexsort((rows, cols))  # CSC order: by column, then row
        position = np.empty_like(order)
        position[order] = np.arange(order.size)
        self._order, self._position = order, position
        indptr = np.zeros(self.shape[1] + 1, dtype=np.int64)
        np.cumsum(np.bincount(cols, minlength=self.shape[1]), out=indptr[1:])
        # Built from (data, indices, indptr): scipy keeps explicit zeros in this form.
        return sp.csc_matrix((vals[order], rows[order], indptr), shape=self.shape)

    def indices(self, name: str) -> IntArray:
        """Data-array positions of block ``name``'s entries (row-major order of its mask)."""
        if self._position is None:
            raise RuntimeError("build() the pattern first")
        start, stop = self._blocks[name]
        return self._position[start:stop].copy()

    @property
    def nnz(self) -> int:
        """Number of structural entries."""
        return self._count


_SOLVED = osqp.SolverStatus.OSQP_SOLVED


class QpResult(NamedTuple):
    """One solve: ``status`` is "solved" or OSQP's status text; ``x`` unscaled (a copy)."""

    status: str
    ok: bool
    x: FloatArray
    iterations: int
    solve_time_s: float


def ruiz_equilibration(
    P: sp.csc_matrix, q: FloatArray, A: sp.csc_matrix, iterations: int = 25
) -> tuple[FloatArray, FloatArray, float]:
    """OSQP's modified Ruiz equilibration of the KKT matrix, done once: ``(D, E, c)``.

    The scaled problem has ``P~ = c D P D``, ``q~ = c D q``, ``A~ = E A D``, ``l~ = E l``.
    """
    # Dense: these KKT matrices are small (tens to a few hundred rows), and 25 rounds of sparse
    # products cost more than the rest of a controller's set-up (about 0.1 s per QP here).
    n, m = P.shape[0], A.shape[0]
    Pa = np.abs((P + sp.triu(P, 1).T).toarray())  # full symmetric from upper triangle
    Aa = np.abs(A.toarray())
    D = np.ones(n)
    E = np.ones(m)
    c = 1.0
    qs = np.asarray(q, dtype=float).copy()
    for _ in range(iterations):
        col_P = Pa.max(axis=0) if n else np.zeros(0)
        col_A = Aa.max(axis=0) if m else np.zeros(n)
        d = np.maximum(col_P, col_A)
        row_A = Aa.max(axis=1) if m else np.zeros(0)
        d = 1.0 / np.sqrt(np.clip(d, 1e-4, 1e4))
        e = 1.0 / np.sqrt(np.clip(row_A, 1e-4, 1e4))
        Pa = d[:, None] * Pa * d[None, :]
        Aa = e[:, None] * Aa * d[None, :]
        qs = d * qs
        D *= d
        E *= e
        mean_col = Pa.max(axis=0).mean() if n else 0.0
        gamma = 1.0 / np.clip(max(mean_col, float(np.abs(qs).max(initial=0.0))), 1e-4, 1e4)
        Pa = Pa * gamma
        qs = qs * gamma
        c *= gamma
    return D, E, float(c)


def check_vector(name: str, v: FloatArray, length: int) -> str | None:
    """None when ``v`` is a finite vector of ``length``, else the reason."""
    if v.shape != (length,):
        return f"invalid {name}: expected shape ({length},), got {v.shape}"
    if not np.isfinite(v).all():
        return f"invalid {name}: not finite"
    return None


def _apply(scale: FloatArray | Callable[[FloatArray], FloatArray], b: FloatArray) -> FloatArray:
    return scale(b) if callable(scale) else b * scale


def _bounds_reason(lower: FloatArray, upper: FloatArray) -> str:
    if np.isnan(lower).any() or np.isnan(upper).any():
        return "invalid bounds: not a number"
    if np.isposinf(lower).any() or np.isneginf(upper).any():
        return "invalid bounds: lower = +inf or upper = -inf"
    return "invalid bounds: lower > upper"


class FixedPatternQP:
    """``min 1/2 x'Px + q'x  s.t.  lower <= Ax <= upper`` on OSQP, with a fixed sparsity pattern.

    ``P`` (upper triangle) stays fixed; ``q``, the bounds and the values of ``A`` (in its CSC
    data order, see :class:`SparsityPattern`) are updated with :meth:`update`. Bounds may be
    infinite. OSQP settings come from :class:`~controller.params.SolverConfig`; warm starting is
    always on (each solve starts from the previous solution).
    """

    def __init__(
        self,
        P: sp.csc_matrix,
        q: FloatArray,
        A: sp.csc_matrix,
        lower: FloatArray,
        upper: FloatArray,
        solver: SolverConfig,
        *,
        own_scaling: bool = True,
    ) -> None:
        P = sp.csc_matrix(sp.triu(P, format="csc"), copy=True)
        P.sort_indices()
        A = sp.csc_matrix(A, copy=True)
        A.sort_indices()
        self.n = P.shape[0]
        self.m = A.shape[0]
        self.nnz_A = A.nnz
        if A.shape[1] != self.n:
            raise ValueError(f"A has {A.shape[1]} columns, P has {self.n}")
        # A's column of each data entry, to scale per entry.
        a_cols = np.repeat(np.arange(self.n), np.diff(A.indptr))
        a_rows = A.indices.astype(np.int64)
        if own_scaling:
            D, E, c = ruiz_equilibration(P, np.asarray(q, float), A)
        else:
            D, E, c = np.ones(self.n), np.ones(self.m), 1.0
        self._D, self._E, self._c = D, E, c
        self._Einv = 1.0 / E
        self._yscale = E / c  # y = E y~ / c
        self._Ax_mult = E[a_rows] * D[a_cols]
        self._q_mult = c * D
        self._q = np.array(q, dtype=float)
        self._l = np.array(lower, dtype=float)
        self._u = np.array(upper, dtype=float)
        self._Ax = A.data.astype(float).copy()
        for name, v, k in (("q", self._q, self.n), ("l", self._l, self.m), ("u", self._u, self.m)):
            if v.shape != (k,) or np.isnan(v).any():
                raise ValueError(f"{name}: expected {k} numbers, got shape {v.shape}")
        if np.any(self._l > self._u):
            raise ValueError("l > u at set-up")
        Ps = sp.diags(D) @ P @ sp.diags(D) * c
        Ps = sp.csc_matrix(sp.triu(Ps, format="csc"))
        As = sp.csc_matrix((self._Ax * self._Ax_mult, A.indices.copy(), A.indptr.copy()), A.shape)
        self._solver = osqp.OSQP()
        # Copies: osqp may alias arrays passed to setup() with later updates.
        self._solver.setup(
            Ps.copy(),
            (self._q * self._q_mult).copy(),
            As.copy(),
            self._scaled_bound(self._l),
            self._scaled_bound(self._u),
            eps_abs=solver.eps_abs,
            eps_rel=solver.eps_rel,
            max_iter=solver.max_iter,
            polishing=solver.polishing,
            warm_starting=True,
            scaling=0 if own_scaling else 10,
            check_termination=solver.check_termination,
            alpha=solver.alpha,
            verbose=False,
        )
        self._raw = self._solver._solver  # the compiled solver; see the module docstring

    def _scaled_bound(self, b: FloatArray) -> FloatArray:
        s = b * self._E
        np.maximum(s, -OSQP_INFTY, out=s)
        np.minimum(s, OSQP_INFTY, out=s)
        return s

    @property
    def a_data(self) -> FloatArray:
        """Current (unscaled) values of A in CSC data order (a copy)."""
        return self._Ax.copy()

    def update(
        self,
        *,
        q: FloatArray | None = None,
        lower: FloatArray | None = None,
        upper: FloatArray | None = None,
        Ax: FloatArray | None = None,
    ) -> str | None:
        """Validate and apply new values; None when applied, else the reason (nothing applied).

        ``Ax`` is the full data array of ``A`` (length ``nnz``, CSC order); ``lower``/``upper``
        the constraint bounds (``±inf`` allowed, clipped to OSQP's infinity). Refused: a wrong
        length, NaN, an infinite ``q`` or ``A`` value (or one beyond about 1e150),
        ``lower > upper``, ``lower = +inf``, ``upper = -inf``.
        """
        # Fused checks, about a microsecond per array: a NaN or inf makes the dot product
        # non-finite, and a comparison with NaN is False.
        if q is not None and (q.shape != (self.n,) or not math.isfinite(float(q @ q))):
            return check_vector("q", q, self.n) or "invalid q: values too large"
        if Ax is not None and (Ax.shape != (self.nnz_A,) or not math.isfinite(float(Ax @ Ax))):
            return check_vector("A values", Ax, self.nnz_A) or "invalid A values: too large"
        if lower is not None or upper is not None:
            lo = self._l if lower is None else lower
            up = self._u if upper is None else upper
            if lo.shape != (self.m,) or up.shape != (self.m,):
                return f"invalid bounds: expected shape ({self.m},)"
            if not (lo <= up).all():  # also False where either is NaN
                return _bounds_reason(lo, up)
            # all finite (the common case): no clipping to OSQP's infinity needed
            finite = math.isfinite(float(lo @ lo) + float(up @ up))
            if not finite and not (lo.max() < np.inf and up.min() > -np.inf):
                return _bounds_reason(lo, up)
            vec_q = None
            if q is not None:
                self._q[:] = q
                vec_q = q * self._q_mult
            if lower is not None:
                self._l[:] = lower
            if upper is not None:
                self._u[:] = upper
            scale = self._E if finite else self._scaled_bound
            self._raw.update_data_vec(
                q=vec_q,
                l=None if lower is None else _apply(scale, lower),
                u=None if upper is None else _apply(scale, upper),
            )
        elif q is not None:
            self._q[:] = q
            self._raw.update_data_vec(q=q * self._q_mult, l=None, u=None)
        if Ax is not None:
            self._Ax[:] = Ax
            self._raw.update_data_mat(P_x=None, P_i=None, A_x=Ax * self._Ax_mult, A_i=None)
        return None

    def warm_start(self, x: FloatArray, y: FloatArray) -> None:
        """Start the next solve from an (unscaled) primal-dual pair."""
        self._raw.warm_start(x / self._D, y / self._yscale)

    def dual(self) -> FloatArray:
        """The constraint multipliers of the last solve (unscaled)."""
        return np.asarray(self._raw.solution.y * self._yscale)

    def solve(self) -> QpResult:
        """Solve; never raises for a solver outcome, the status says it.

        ``x`` is unscaled; the multipliers are left to :meth:`dual` (not needed on the hot path).
        """
        raw = self._raw
        raw.solve()
        info = raw.info
        x = raw.solution.x * self._D
        if info.status_val == _SOLVED:
            if math.isfinite(float(x @ x)):
                return QpResult("solved", True, x, int(info.iter), float(info.solve_time))
            return QpResult("solution not finite", False, x, int(info.iter), float(info.solve_time))
        return QpResult(str(info.status), False, x, int(info.iter), float(info.solve_time))
