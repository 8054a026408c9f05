"""Analytic centre and Dikin metric of a sparse cluster's cone (no dense null-space basis).

The clarabel interior point maximises the smallest margin, so many contacts sit at that margin
and moves rounded there are short. The analytic centre (minimum of the log barrier on the
section) is the deep point the dense rounding uses too; there the barrier Hessian H is block
diagonal (one block per contact: f and its tangential coordinates), so H^(-1/2) is cheap and the
Dikin ellipsoid {u : u^T H u <= 1, A u = 0} — the dense sampler's rounding — is reached by
projecting in the metric y = H^(1/2) x (``NullProjector(a, H^(-1/2))``).
"""
from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import splu

from ..convex import damped_newton
from .barrier import barrier, block_matrix


def analytic_centre(cone, x0, slice_row=None, iters=25, tol=1e-9, independent=None):
    """Minimum of the barrier on {A x = A x0} (and c . x = c . x0 with ``slice_row`` c) by damped
    Newton (``convex.damped_newton``), each step through the sparse Schur complement E H^-1 E^T
    (``independent``: indices of rows of A that span the others, where known, to leave the
    dependent ones out). The KKT form [[H, E^T], [E, -delta I]] used before needed delta ~1e-12
    of H for a fast factorisation and then let each step drift off the set (a 175-grain
    cluster's centre had |A x| / (|A| |x|) = 0.11). Callers restore the result onto the set.
    Returns (x, Hessian blocks at x, Newton steps)."""
    rows = sparse.csr_matrix(cone.A)
    if independent is not None:
        rows = rows[independent]
    if slice_row is not None:
        rows = sparse.vstack([rows, sparse.csr_matrix(slice_row[None, :])]).tocsr()
    r = rows.shape[0]

    def newton_step(x, grad, hb):
        # Newton step on the set: dx = H^-1 (-g - E^T lam), K lam = -E H^-1 g with the Schur
        # complement K = E H^-1 E^T + delta I (positive semi-definite, sparse like A A^T: H is
        # block diagonal; delta 1e-14 of its diagonal absorbs dependent rows, E dx ~ delta)
        hinv = block_matrix(cone, np.linalg.inv(hb))
        k = (rows @ hinv @ rows.T).tocsc()
        delta = 1e-14 * max(float(k.diagonal().max()), 1e-300)
        k = k + delta * sparse.identity(r, format="csc")
        lam = splu(k, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                   options=dict(SymmetricMode=True)).solve(-(rows @ (hinv @ grad)))
        step = hinv @ (-grad - rows.T @ lam)
        return step, float(-grad @ step)

    x, _, _, hb, steps = damped_newton(x0, lambda x: barrier(cone, x), newton_step, iters=iters,
                                       tol=tol, stop_without_decrease=True)
    return x, hb, steps
