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
_EMPTY = {}


def _csc(dense):
    nz = dense.T != 0
    _, rows = np.nonzero(nz)
    indptr = np.concatenate([[0], np.cumsum(nz.sum(axis=1))])
    return sparse.csc_matrix((dense.T[nz], rows, indptr), shape=dense.shape)


def _empty(nv):
    if nv not in _EMPTY:
        _EMPTY[nv] = sparse.csc_matrix((nv, nv))
    return _EMPTY[nv]


def slice_interior_point(cone: ForceCone) -> InteriorPoint:
    """Solve the interior-point problem for ``cone``; raise InfeasibleContactsError without interior."""
    global _SETTINGS
    if _SETTINGS is None:
        _SETTINGS = _settings()
    z, d, m = cone.z, cone.d, cone.m
    it = m                          # variables: x, then t
    r = cone.A.shape[0]
    jz = np.arange(z)
    n_rows = r + 1 + z * (d if cone.frictional else 1)
    nv = m + 1
    dense = np.zeros((n_rows, nv))
    dense[:r, :m] = cone.A
    dense[r, :z] = cone.c[:z]            # p = sum_j c_j f_j = 1
    if not cone.frictional:              # s = f_j - t >= 0
        mr = r + 1 + jz
        cones = [clarabel.ZeroConeT(r + 1), clarabel.NonnegativeConeT(z)]
    else:                                # (f_j - t, tau_j / mu) in SOC
        mr = r + 1 + d * jz
        tr = (mr[:, None] + 1 + np.arange(d - 1)).ravel()
        dense[tr, z + np.arange(z * (d - 1))] = -1.0 / cone.mu
        cones = [clarabel.ZeroConeT(r + 1)] + [clarabel.SecondOrderConeT(d)] * z
    dense[mr, jz] = -1.0
    dense[mr, it] = 1.0
    a_mat = _csc(dense)
    b = np.zeros(n_rows)
    b[r] = 1.0
    p_mat = _empty(nv)
    q = np.zeros(nv)
    q[it] = -1.0
    sol = clarabel.DefaultSolver(p_mat, q, a_mat, b, cones, _SETTINGS).solve()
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
