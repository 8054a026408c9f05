"""The metric of a force network's log barrier on its constraint set (for ``rhmc``).

Target set, in units alpha = 1: the slice {E x = e, x in K} with E = (independent balance rows;
c), e = (0; 1) for free boundaries, or {E x = e, x in K} with E the independent balance rows and
e = E anchor for prescribed boundaries (``constraint_rows``).

g(x) is the barrier's Hessian (block diagonal, one block per contact, ``barrier``),
K(x) = E g^-1 E^T (sparse, positive definite; factorised by qdldl on a pattern fixed once) and
Q(x) = g^-1 - g^-1 E^T K^-1 E g^-1 the inverse metric on the set: a covector w has velocity Q w
(w matters modulo the rows of E). The log-volume of the metric restricted to the set is
(log det g + log det K) / 2 up to a constant; its gradient needs the contacts' diagonal blocks of
Q, from the selected inverse of K's factor (``ensembles.kernels.ldl``). Away from a factorised point,
K systems are solved by conjugate gradients preconditioned with a nearby factor.
"""
from __future__ import annotations

import numpy as np
import qdldl
from scipy import sparse

from ..errors import SamplerError
from .barrier import barrier, barrier_contraction, block_indices, inverse_hessian
from ..kernels.ldl import assemble_block_products, block_quadratic, ldl_solve, selected_inverse
from .null_projector import NullProjector
from .sparse_centre import analytic_centre

#: Conjugate-gradient tolerance (relative residual) for systems away from a factor.
CG_TOL = 1e-12
_CG_ITERS = 500


class _Point:
    """A point x with the barrier's Hessian blocks, their inverses and (once ``factorise``d) the
    factor of K(x)."""
    __slots__ = ("x", "hb", "gi", "factor", "logdet", "grad_v", "z")

    def __init__(self, x, hb, gi):
        self.x, self.hb, self.gi = x, hb, gi
        self.factor = None
        self.grad_v = None
        self.z = None


class BarrierGeometry:
    """The metric of a cone's barrier on an affine constraint set {E x = e} (see module doc)."""

    def __init__(self, cone, rows, rhs, potential):
        self.cone = cone
        self.E = sparse.csr_matrix(rows)
        self.Et = self.E.T.tocsr()
        self.e = np.asarray(rhs, dtype=float)
        self.q = np.asarray(potential, dtype=float)
        self.idx = block_indices(cone)
        nblk, w = self.idx.shape
        # rows of E touching each contact's block (the selected inverse needs them pairwise)
        ec = self.E.tocsc()
        brow, bptr = [], [0]
        for b in range(nblk):
            r = np.unique(np.concatenate([ec.indices[ec.indptr[i]:ec.indptr[i + 1]]
                                          for i in self.idx[b]]))
            brow.append(r)
            bptr.append(bptr[-1] + r.size)
        self._bptr = np.asarray(bptr, dtype=np.int64)
        self._brow = np.concatenate(brow).astype(np.int64)
        self._eblock = np.zeros((self._brow.size, w))
        for b in range(nblk):
            s, t = self._bptr[b], self._bptr[b + 1]
            self._eblock[s:t] = ec[self._brow[s:t]][:, self.idx[b]].toarray()
        # K's structural pattern: every pair of rows of a block (CSC, rows sorted), and each
        # pair's place in its data (scipy's products drop exact zeros, which would change it)
        counts = np.diff(self._bptr)
        first = np.repeat(self._bptr[:-1], counts ** 2)
        within = np.concatenate([np.arange(n ** 2) for n in counts]) if counts.size else np.zeros(0, int)
        size = np.repeat(counts, counts ** 2)
        ra = self._brow[first + within // np.maximum(size, 1)]
        rb = self._brow[first + within % np.maximum(size, 1)]
        r = self.E.shape[0]
        keys = rb.astype(np.int64) * r + ra
        uniq = np.unique(keys)
        self._k_pos = np.searchsorted(uniq, keys).astype(np.int64)
        self._k_indices = (uniq % r).astype(np.int32)
        self._k_indptr = np.concatenate([[0], np.cumsum(np.bincount(uniq // r, minlength=r))]).astype(np.int32)
        self._solver = None
        self.factorisations = 0
        self.cg_iterations = 0

    # --- pieces -----------------------------------------------------------------------------
    def point(self, x):
        """_Point at x, or None outside the cones."""
        val, _, hb = barrier(self.cone, x)
        return None if not np.isfinite(val) else _Point(x, hb, inverse_hessian(self.cone, x))

    def _gmul(self, pt, v):
        out = np.empty(self.cone.m)
        out[self.idx] = np.einsum("bij,bj->bi", pt.gi, v[self.idx])
        return out

    def factorise(self, pt) -> bool:
        """Factor K at pt (qdldl; the symbolic analysis once, as the pattern is fixed); False if
        K is not numerically positive definite."""
        data = assemble_block_products(self._bptr, self._eblock, pt.gi, self._k_pos,
                                       np.zeros(self._k_indices.size))
        r = self.E.shape[0]
        k = sparse.csc_matrix((data, self._k_indices, self._k_indptr), shape=(r, r))
        if self._solver is None:
            self._solver = qdldl.Solver(k)
        else:
            self._solver.update(k)
        self.factorisations += 1
        lmat, d, p = self._solver.factors()
        if not np.all(d > 0) or not np.all(np.isfinite(d)):
            return False
        lmat = lmat.tocsc()
        lmat.sort_indices()
        pt.factor = (lmat.indptr.astype(np.int64), lmat.indices.astype(np.int64), lmat.data,
                     d, np.asarray(p, dtype=np.int64))
        pt.logdet = float(np.sum(np.linalg.slogdet(pt.hb)[1]) + np.sum(np.log(d)))
        return True

    def solve(self, pt, r):
        return ldl_solve(*pt.factor, r)

    def velocity(self, pt, w, pre=None, z0=None, tol=CG_TOL):
        """Q(pt) w: by the factor at pt, or by conjugate gradients preconditioned with ``pre``
        (a factorised point), started from ``z0``, to relative residual ``tol``."""
        gw = self._gmul(pt, w)
        r = self.E @ gw
        if pt.factor is not None:
            z = self.solve(pt, r)
        else:
            z = self._cg(pt, r, pre, z0, tol)
        pt.z = z
        return gw - self._gmul(pt, self.Et @ z)

    def _cg(self, pt, r, pre, z0, tol):
        def kmul(v):
            return self.E @ self._gmul(pt, self.Et @ v)
        z = np.zeros_like(r) if z0 is None else z0.copy()
        res = r - kmul(z)
        goal = tol * np.linalg.norm(r)
        y = self.solve(pre, res)
        d = y.copy()
        ry = res @ y
        for _ in range(_CG_ITERS):
            if np.linalg.norm(res) <= goal:
                return z
            kd = kmul(d)
            a = ry / (d @ kd)
            z += a * d
            res -= a * kd
            y = self.solve(pre, res)
            ry, ry_old = res @ y, ry
            d = y + (ry / ry_old) * d
            self.cg_iterations += 1
        raise CGNotConverged

    def potential_gradient(self, pt):
        """q + tr(Q_j dg_j/dx) / 2 at a factorised point (cached)."""
        if pt.grad_v is None:
            f = pt.factor
            zx, zd = selected_inverse(f[0], f[1], f[2], f[3])
            pinv = np.argsort(f[4]).astype(np.int64)
            bval = np.einsum("rw,rwv->rv", self._eblock,
                             np.repeat(pt.gi, np.diff(self._bptr), axis=0))
            qbb = pt.gi - block_quadratic(f[0], f[1], zx, zd, pinv, self._bptr, self._brow, bval)
            pt.grad_v = self.q + 0.5 * barrier_contraction(self.cone, pt.x, qbb)
        return pt.grad_v

    def potential(self, pt):
        return float(self.q @ pt.x) + 0.5 * pt.logdet

    def kinetic_force(self, pt, u):
        """-d/dx of w^T Q(x) w / 2 at the velocity u = Q w."""
        ub = u[self.idx]
        return 0.5 * barrier_contraction(self.cone, pt.x, ub[:, :, None] * ub[:, None, :])

    def momentum(self, pt, rng):
        w = np.zeros(self.cone.m)
        w[self.idx] = np.einsum("bij,bj->bi", np.linalg.cholesky(pt.hb),
                                rng.standard_normal(self.idx.shape))
        return w

    def restore(self, pt):
        """pt moved back onto {E x = e} (round-off) by the smallest correction in the metric;
        returns a new factorised point (or None)."""
        x = pt.x - self._gmul(pt, self.Et @ self.solve(pt, self.E @ pt.x - self.e))
        new = self.point(x)
        if new is None or not self.factorise(new):
            return None
        return new

    def residual(self, x):
        return float(np.linalg.norm(self.E @ x - self.e) /
                     max(np.linalg.norm(abs(self.E) @ np.abs(x)), 1e-300))


class CGNotConverged(Exception):
    """Conjugate gradients did not reach their tolerance (the caller rejects the trajectory)."""


def constraint_rows(ens):
    """(E, e, q, start points) of a cluster ``ens`` in units alpha = 1: see module docstring.
    Start points: the analytic centre and the clarabel interior point (on the slice for free
    boundaries)."""
    cone = ens.cone
    a = sparse.csr_matrix(cone.A)
    # the rank does not depend on the metric: a sparse cluster's own projector already knows
    proj = getattr(ens, "projector", None) or NullProjector(a, np.ones(cone.m))
    rows = a[proj.independent]
    if cone.affine:
        e = rows @ cone.anchor
        q = cone.c.copy()
        x0 = ens.interior.x
        centre = ens.centre if getattr(ens, "centre", None) is not None else \
            analytic_centre(cone, x0, independent=proj.independent)[0]
        return rows, e, q, [_checked(cone, proj, proj.restore(centre.copy(), a @ cone.anchor)), x0]
    rows = sparse.vstack([rows, sparse.csr_matrix(cone.c[None, :])]).tocsr()
    e = np.zeros(rows.shape[0])
    e[-1] = 1.0
    x0 = ens.interior.x / (cone.c @ ens.interior.x)
    centre = ens.centre if getattr(ens, "centre", None) is not None else \
        analytic_centre(cone, x0, cone.c, independent=proj.independent)[0]
    centre = proj.restore(centre.copy())
    return rows, e, np.zeros(cone.m), [_checked(cone, proj, centre / (cone.c @ centre)), x0]


def _checked(cone, proj, x):
    """A chain's start point x, refused unless it balances (1e-9 relative, ``proj.residual``) and
    lies strictly inside the cones (a start off the set would be dragged back by every restore)."""
    rhs = None if cone.anchor is None else sparse.csr_matrix(cone.A) @ cone.anchor
    rel = proj.residual(x, rhs)
    if not (rel <= 1e-9 and barrier(cone, x)[2] is not None):
        raise SamplerError(f"the cluster's analytic centre is off its constraint set (residual "
                           f"{rel:.1e}) or outside the cones; report this cluster")
    return x
