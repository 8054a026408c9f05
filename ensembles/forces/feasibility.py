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


def _csc(rows, cols, vals, shape):
    """CSC matrix from COO triplets (sorted here; cheaper than scipy's own conversion)."""
    order = np.lexsort((rows, cols))
    indptr = np.zeros(shape[1] + 1, dtype=np.int64)
    np.cumsum(np.bincount(cols, minlength=shape[1]), out=indptr[1:])
    return sparse.csc_matrix((vals[order], rows[order], indptr), shape=shape)


def _empty(nv):
    if nv not in _EMPTY:
        _EMPTY[nv] = sparse.csc_matrix((nv, nv))
    return _EMPTY[nv]


def _margin_problem(cone, t_max):
    """Clarabel's (A, b, cones) of max t over (x, t): the balance rows A x = 0 (or = A anchor),
    the slice p = 1 (not for an affine set), (f_j - t, tau_j / mu) in each second-order cone
    (f_j - t >= 0 frictionless) and t <= t_max when given."""
    z, d, m = cone.z, cone.d, cone.m
    it = m                          # variables: x, then t
    a = sparse.coo_matrix(cone.A)
    r = a.shape[0]
    jz = np.arange(z)
    affine = cone.affine
    n_eq = r if affine else r + 1
    n_rows = n_eq + z * (d if cone.frictional else 1) + (1 if t_max is not None else 0)
    nv = m + 1
    rows = [a.row, np.full(0 if affine else z, r)]
    cols = [a.col, np.zeros(0, dtype=np.int64) if affine else jz]
    vals = [a.data, np.zeros(0) if affine else cone.c[:z]]     # p = sum_j c_j f_j = 1
    if not cone.frictional:              # s = f_j - t >= 0
        mr = n_eq + jz
        cones = [clarabel.ZeroConeT(n_eq), clarabel.NonnegativeConeT(z)]
    else:                                # (f_j - t, tau_j / mu) in SOC
        mr = n_eq + d * jz
        tr = (mr[:, None] + 1 + np.arange(d - 1)).ravel()
        rows.append(tr)
        cols.append(z + np.arange(z * (d - 1)))
        vals.append(np.full(z * (d - 1), -1.0 / cone.mu))
        cones = [clarabel.ZeroConeT(n_eq)] + [clarabel.SecondOrderConeT(d)] * z
    rows += [mr, mr]
    cols += [jz, np.full(z, it)]
    vals += [-np.ones(z), np.ones(z)]
    b = np.zeros(n_rows)
    if affine:
        b[:r] = cone.A @ cone.anchor
    else:
        b[r] = 1.0
    if t_max is not None:                # s = t_max - t >= 0
        rows.append(np.array([n_rows - 1]))
        cols.append(np.array([it]))
        vals.append(np.array([1.0]))
        b[-1] = t_max
        cones.append(clarabel.NonnegativeConeT(1))
    a_mat = _csc(np.concatenate(rows), np.concatenate(cols), np.concatenate(vals), (n_rows, nv))
    return a_mat, b, cones


def slice_interior_point(cone: ForceCone, t_max: float | None = None) -> InteriorPoint:
    """Solve the interior-point problem for ``cone``; raise InfeasibleContactsError without interior.

    For a cone the normalisation is p = c . x = 1; for an affine set (prescribed forces,
    ``cone.anchor``) it is A x = A anchor, and ``t_max`` bounds the margin (the set may be
    unbounded).
    """
    global _SETTINGS
    if _SETTINGS is None:
        _SETTINGS = _settings()
    z, m = cone.z, cone.m
    it = m                          # variables: x, then t
    a_mat, b, cones = _margin_problem(cone, t_max)
    nv = m + 1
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
            t_star=t_star if t_star is not None else 0.0,
            point=x[:m].copy() if t_star is not None else None)
    return InteriorPoint(x[:m].copy(), t_star)


def interior_point(normals, mu: float = 0.0) -> InteriorPoint:
    """Interior point for ``normals`` (z, d; checked as ``geometry.validate_normals`` does) and
    friction ``mu`` (see module docstring)."""
    from .geometry import friction_coefficient, validate_normals
    return slice_interior_point(build_cone(validate_normals(normals), friction_coefficient(mu)))
