"""Interior point of the force cone's slice {p = 1}, from clarabel (its own API: this is a hot path).

Problem: maximise t subject to balance A x = 0, sum_j f_j = 1 and, per contact,
f_j >= t (frictionless) or |tau_j| <= mu (f_j - t) (frictional, an exact second-order cone).
t* > 0 iff the contacts can hold the grain with strictly compressive forces; t* z runs from 0 (the
origin on the boundary of the normals' hull: degenerate) to 1. The optimiser is the point of the
slice farthest from its boundary in this sense, a good start for hit-and-run.
"""
from __future__ import annotations

from dataclasses import dataclass

import clarabel
import numpy as np
from scipy import sparse

from ..errors import InfeasibleContactsError
from .cone import ForceCone, build_cone

#: t* at or below this counts as "no interior".
T_STAR_TOLERANCE = 1e-11


@dataclass(frozen=True)
class InteriorPoint:
    x: np.ndarray    # (m,) point of the slice, p = 1
    t_star: float


def _settings():
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = 1e-12
    s.tol_gap_rel = 1e-12
    s.tol_feas = 1e-12
    s.max_iter = 200
    return s


_SETTINGS = None


def slice_interior_point(cone: ForceCone) -> InteriorPoint:
    """Solve the interior-point problem for ``cone``; raise InfeasibleContactsError without interior."""
    global _SETTINGS
    if _SETTINGS is None:
        _SETTINGS = _settings()
    z, d, m = cone.z, cone.d, cone.m
    nv = m + 1                      # x then t
    it = m
    r = cone.A.shape[0]
    rows, cols, vals = [], [], []

    def put(i, j, v):
        rows.append(i)
        cols.append(j)
        vals.append(v)

    ai, aj = np.nonzero(cone.A)
    rows.extend(ai.tolist())
    cols.extend(aj.tolist())
    vals.extend(cone.A[ai, aj].tolist())
    for j in range(z):              # sum f = 1
        put(r, j, 1.0)
    n_eq = r + 1
    b = [0.0] * r + [1.0]
    cones = [clarabel.ZeroConeT(n_eq)]
    row = n_eq
    if not cone.frictional:
        for j in range(z):          # s = f_j - t >= 0
            put(row, j, -1.0)
            put(row, it, 1.0)
            row += 1
        b += [0.0] * z
        cones.append(clarabel.NonnegativeConeT(z))
    else:
        for j in range(z):          # (f_j - t, tau_j / mu) in SOC
            put(row, j, -1.0)
            put(row, it, 1.0)
            for a in range(d - 1):
                put(row + 1 + a, z + j * (d - 1) + a, -1.0 / cone.mu)
            row += d
            b += [0.0] * d
            cones.append(clarabel.SecondOrderConeT(d))
    a_mat = sparse.csc_matrix((vals, (rows, cols)), shape=(row, nv))
    p_mat = sparse.csc_matrix((nv, nv))
    q = np.zeros(nv)
    q[it] = -1.0
    sol = clarabel.DefaultSolver(p_mat, q, a_mat, np.array(b), cones, _SETTINGS).solve()
    status = str(sol.status)
    x = np.asarray(sol.x)
    t_star = float(x[it]) if x.size == nv and np.all(np.isfinite(x)) else None
    if "Solved" not in status or t_star is None or t_star <= T_STAR_TOLERANCE:
        shown = "undefined" if t_star is None else f"{t_star:.3g}"
        raise InfeasibleContactsError(
            f"these {z} contacts cannot hold the grain with compressive forces"
            f"{' within the friction cones (mu=%g)' % cone.mu if cone.frictional else ''}: "
            f"interior-point margin t* = {shown} (solver status {status}); "
            "the origin must lie strictly inside the contacts' cone of admissible forces",
            t_star=t_star if t_star is not None else 0.0)
    return InteriorPoint(x[:m].copy(), t_star)


def interior_point(normals, mu: float = 0.0) -> InteriorPoint:
    """Interior point for unit ``normals`` (z, d) and friction ``mu`` (see module docstring)."""
    return slice_interior_point(build_cone(np.asarray(normals, dtype=float), mu))
