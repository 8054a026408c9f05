"""Projection onto the null space of sparse balance rows (clusters too large for a dense basis).

A dense orthonormal null-space basis of a cluster's balance rows A (r x m) costs O(m^2) memory
and O(m^3) time: ~5 GB and an hour for the 25000 force variables of one packing's interior. The
samplers need less: random directions in the null space and a way back onto the constraint set
when round-off drifts. Both come from one sparse factorisation.

In scaled coordinates y = S^-1 x (S: the Dikin metric H^(-1/2) of the barrier at the analytic
centre, block diagonal, from ``sparse_centre``; a sampler's own block metric; or a positive
diagonal D, e.g. the contacts' forces), B = A S with its rows scaled to unit length (the null
space is the same). The normal matrix M = B B^T + delta I is factorised once by SuperLU
(symmetric mode): dependent rows of A (a few in near-isostatic clusters) give pivots ~ delta,
and the number of the others is the rank of A and so the cone's dimension; ``restore`` solves
with this factor over all rows (least squares when the right-hand side is slightly
inconsistent, as the DEM's is). Projections, the hot path, solve with a sparse Cholesky
factor (CHOLMOD) of the independent rows' B_I B_I^T, positive definite: a Gaussian g in y-space
projects onto null(B) as w = g - B_I^T (B_I B_I^T)^{-1} B_I g (checked against all rows once),
and the direction in force space is u = S w. Directions drawn this way form a fixed symmetric
distribution independent of the state, so hit-and-run along them leaves the target invariant.
"""
from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import splu
from cholespy import CholeskySolverD, MatrixType

from ..errors import SamplerError

#: The regulariser delta (B's rows are scaled to unit length, so B B^T has a unit diagonal).
REGULARISATION = 1e-14
#: A pivot below this (of the unit diagonal) marks a dependent row. A dependent row's pivot is
#: delta (1 + |a|^2), a its coefficients on earlier rows: ~1e-14 to 2e-11 on packings' clusters,
#: whose independent rows gave pivots >= 3e-5 (tests/test_cluster_sparse.py checks the gap).
DEPENDENT_PIVOT = 1e-8
#: Rows above DEPENDENT_PIVOT that may be taken as dependent when the factor is singular.
MAX_DEMOTED = 4


class SparseCholesky:
    """Sparse Cholesky factor (CHOLMOD, through cholespy) of a positive definite matrix;
    ``solve`` takes (r,) or (r, G) arrays. A block of G columns is solved in one call: per
    column 2.15x faster than cvxopt's CHOLMOD at G = 30 and 1.25x at G = 3 (a billiard fill) on
    a whole interior's 20219 rows, 0.92x for one column (benchmarks/projector_solve.py)."""

    def __init__(self, mat):
        low = sparse.tril(sparse.csr_matrix(mat)).tocoo()
        try:
            self._f = CholeskySolverD(low.shape[0], low.row.astype(np.int32),
                                      low.col.astype(np.int32), low.data.astype(np.float64),
                                      MatrixType.COO)
        except ValueError:
            raise SamplerError("the balance rows' normal matrix is not positive definite "
                               "(independent rows misjudged); report this cluster") from None

    def solve(self, rhs):
        b = np.ascontiguousarray(rhs, dtype=np.float64)
        x = np.empty_like(b)
        self._f.solve(b, x)
        return x


class NullProjector:
    """Sparse projector onto {A x = 0} (and, with ``slice_row``, c . x = 0) in the S metric.

    ``a``: sparse (r, m) rows; ``scale``: (m,) positive D or a sparse (m, m) S; ``slice_row``:
    optional (m,) c.
    ``rank`` and ``dim`` (= m - rank, the cone's dimension) come from the factorisation;
    ``independent``: indices of ``rank`` rows of ``a`` that span all of them.
    """

    def __init__(self, a, scale: np.ndarray, slice_row: np.ndarray | None = None):
        a = sparse.csr_matrix(a)
        self._rows = np.diff(a.indptr) > 0                 # rows without entries constrain nothing
        a = a[self._rows]
        if sparse.issparse(scale):          # a metric S (m, m), e.g. H^(-1/2) (sparse_centre)
            smat = sparse.csr_matrix(scale)
            if smat.shape != (a.shape[1], a.shape[1]) or not np.all(np.isfinite(smat.data)):
                raise SamplerError("the projector's metric must be a finite (m, m) matrix")
        else:
            scale = np.asarray(scale, dtype=float)
            if scale.shape != (a.shape[1],) or not np.all(np.isfinite(scale)) or np.any(scale <= 0):
                raise SamplerError("the projector's scale must be finite and positive per variable")
            smat = sparse.diags(scale).tocsr()
        self.m = a.shape[1]
        self._s = smat
        self._a = a
        b = (a @ smat).tocsr()
        norms = np.sqrt(np.asarray(b.multiply(b).sum(axis=1)).ravel())
        self._rownorm = norms
        self._b = (sparse.diags(1.0 / norms) @ b).tocsr()   # unit rows: same null space
        bt = self._b.T.tocsr()
        self.delta = REGULARISATION
        normal = (self._b @ bt).tocsc() + self.delta * sparse.identity(a.shape[0], format="csc")
        try:
            self._lu = lu = splu(normal, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                      options=dict(SymmetricMode=True))
        except RuntimeError as err:
            raise SamplerError(f"sparse factorisation of the balance rows failed ({err})") from None
        pivots = np.abs(lu.U.diagonal())
        self.pivots = pivots
        self.fill = int(lu.L.nnz + lu.U.nnz)
        # the rows at the large pivots (factorisation order, perm_r[i] = position of row i) are
        # independent and span the others. Solves: a Cholesky factor (CHOLMOD) of the independent
        # rows' normal matrix, positive definite, faster per solve than the LU factor
        # (records/benchmarks/RESULTS.md). A dependent row's pivot is delta (1 + |a|^2): a row that needs
        # large coefficients a on the others (the whole interior at 222.2 Pa with fixed stress:
        # 1.5e-8, between pivots 5e-10 and 1.7e-6, no gap) passes the threshold; the factor is
        # singular, and the kept row with the smallest pivot is taken as dependent, up to
        # MAX_DEMOTED times. Accepted only when the projection satisfies every row.
        at_position = np.argsort(lu.perm_r)
        keep = self._factor_independent(pivots >= DEPENDENT_PIVOT, pivots, at_position)
        self.rank = int(keep.sum())
        self.independent = np.sort(np.flatnonzero(self._rows)[at_position[keep]])
        self._v = None
        if slice_row is not None:
            v = self._project(smat.T @ np.asarray(slice_row, dtype=float), refine=True)
            self._v = v / np.linalg.norm(v)

    def _factor_independent(self, keep, pivots, at_position):
        """Factor the normal matrix of the rows ``keep`` (factorisation order); while the factor
        is singular or the projection misses a row left out, take the kept row with the smallest
        pivot as dependent too (up to MAX_DEMOTED times). Returns the final ``keep``."""
        g = np.random.default_rng(0).standard_normal(self.m)    # the rows left out must follow
        for _ in range(MAX_DEMOTED + 1):
            self._ind = np.sort(at_position[keep])    # rows of a
            self._bi = self._b[self._ind]
            self._bit = self._bi.T.tocsr()
            try:
                self._chol = SparseCholesky((self._bi @ self._bit).tocsc())
                residual = np.linalg.norm(self._b @ self._project(g)) / np.linalg.norm(g)
            except SamplerError:
                residual = np.inf
            if residual <= 1e-9:
                break
            keep[np.flatnonzero(keep)[np.argmin(pivots[keep])]] = False
        else:
            raise SamplerError("the balance rows left out as dependent are not (projection residual "
                               f"{residual:.1e}, or a singular factor, after {MAX_DEMOTED} rows "
                               "taken as dependent); report this cluster")
        return keep

    @property
    def dim(self) -> int:
        """Dimension of {A x = 0}."""
        return self.m - self.rank

    def _project(self, g: np.ndarray, refine: bool = False) -> np.ndarray:
        """P g; one pass leaves |B w| ~ 1e-13 |w| (packing clusters), ``refine`` a second pass
        ~ 1e-16 (moves do without: the chain is restored onto its set every few sweeps)."""
        w = g - self._bit @ self._chol.solve(self._bi @ g)
        return w - self._bit @ self._chol.solve(self._bi @ w) if refine else w

    @property
    def metric(self):
        """S, sparse (m, m): a y-space vector w is the force-space vector S w."""
        return self._s

    def project(self, g: np.ndarray) -> np.ndarray:
        """P g in y-space: g's component in the null space (and in the slice, with
        ``slice_row``); g (m,) or (m, G) columns."""
        w = self._project(g)
        if self._v is not None:
            w -= np.multiply.outer(self._v, self._v @ w)
        return w

    def unit_columns(self, rows: np.ndarray) -> np.ndarray:
        """P E for the unit vectors E of the variables ``rows`` (G,): the projector's columns,
        (m, G), from one block solve (cheaper per column than G single ones: ms per column at
        G = 3 / 30 on a whole interior 2.82 / 1.66, records/benchmarks/RESULTS.md). Equal to
        ``project`` of those unit vectors up to round-off (P E_j's slice term is v v_rows^T, as
        v = P v)."""
        rows = np.asarray(rows, dtype=np.int64)
        w = -(self._bit @ self._chol.solve(self._bit[rows].T.toarray()))
        w[rows, np.arange(len(rows))] += 1.0
        if self._v is not None:
            w -= np.multiply.outer(self._v, self._v[rows])
        return w

    def direction(self, g: np.ndarray) -> np.ndarray:
        """Force-space directions S P g for y-space vectors g, (m,) or (m, G) columns (standard
        Gaussians for moves; a block of columns costs one pair of triangular solves per pass)."""
        return self._s @ self.project(g)

    def restore(self, x: np.ndarray, rhs: np.ndarray | None = None) -> np.ndarray:
        """x moved back onto {A x = rhs} (rhs: one entry per row of A, 0 if None) by the smallest
        correction in the S^-1 metric, in place; returns x."""
        b = 0.0 if rhs is None else rhs[self._rows]
        for _ in range(2):     # all rows, regularised LU: least squares for an inconsistent rhs
            x -= self._s @ (self._b.T @ self._lu.solve((self._a @ x - b) / self._rownorm))
        return x

    def residual(self, x: np.ndarray, rhs: np.ndarray | None = None) -> float:
        """|A x - rhs| / (|A| |x|): the relative balance residual of x."""
        r = self._a @ x - (0.0 if rhs is None else rhs[self._rows])
        return float(np.linalg.norm(r) / max(np.linalg.norm(abs(self._a) @ np.abs(x)), 1e-300))
