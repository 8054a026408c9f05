"""Rounding of the slice {p = 1}: a linear map under which the slice is roughly isotropic.

Hit-and-run mixes in a number of steps that grows with the slice's aspect ratio, so thin or
elongated slices (contacts almost coplanar, t* z -> 0; tiny mu) stagnate unless rounded.
The map is found on the bounded slice, never on a capped cone (whose shape is set by the cap).

- Frictionless, z small enough: the slice is a polytope whose vertices are the positive
  dependencies of (d+1)-subsets of normals; their covariance gives the map (deterministic, cheap).
- Otherwise: the Dikin ellipsoid of the log barrier at the slice's analytic centre (a few damped
  Newton steps from the interior point), an ellipsoid inside the slice shaped like it.
For the Dikin map, pilot hit-and-run then checks it (its sample covariance must be isotropic up to noise) and,
where it is not, updates it from that covariance, for a few rounds.
"""
from __future__ import annotations

from itertools import combinations

import numpy as np

from .barrier import barrier, block_matrix
from .cone import ForceCone
from ..convex import GROSS_ANISOTROPY, damped_newton, jittered_cholesky
from ..kernels.hit_and_run import run_chain, seed_kernel_rng

#: Frictionless vertex enumeration is used up to this many (d+1)-subsets.
MAX_SUBSETS = 20000


def slice_vertices(cone: ForceCone) -> np.ndarray | None:
    """Vertices (nv, z) of the frictionless slice, or None when there are too many subsets."""
    z, d = cone.z, cone.d
    subsets = np.array(list(combinations(range(z), d + 1))) if _n_subsets(z, d) <= MAX_SUBSETS else None
    if subsets is None:
        return None
    mats = np.ones((len(subsets), d + 1, d + 1))
    mats[:, :d, :] = np.transpose(cone.normals[subsets], (0, 2, 1))
    det = np.linalg.det(mats)
    ok = np.abs(det) > 1e-13
    rhs = np.zeros(d + 1)
    rhs[-1] = 1.0
    lam = np.linalg.solve(mats[ok], np.broadcast_to(rhs, (ok.sum(), d + 1))[..., None])[..., 0]
    pos = np.all(lam >= -1e-12, axis=1)
    verts = np.zeros((pos.sum(), z))
    rows = np.repeat(np.arange(pos.sum()), d + 1)
    verts[rows, subsets[ok][pos].ravel()] = np.clip(lam[pos], 0.0, None).ravel()
    return verts


def _n_subsets(z, d):
    from math import comb
    return comb(z, d + 1)


def uniform_chain(cone: ForceCone, x0: np.ndarray, directions: np.ndarray, n: int,
                  thin: int) -> np.ndarray:
    """Uniform hit-and-run from x0 (modified in place) on the slice {c . x = 1} of a cone, or on
    the affine set of a cone with prescribed forces; return the n stored points (n, m)."""
    out = np.empty((n, cone.m))
    if cone.affine:
        anchor, pweights = cone.anchor, np.zeros(0)
    else:
        anchor, pweights = np.zeros(cone.m), cone.c[:cone.z].copy()
    run_chain(x0, directions, np.zeros(len(directions)), cone.z, max(cone.d - 1, 1), cone.mu,
              np.inf, n, thin, True, cone.null, anchor, pweights, out)
    return out


def _barrier(cone: ForceCone, x: np.ndarray):
    """Value, gradient and dense Hessian of the log barrier of the cone at x (inf outside)."""
    val, grad, blocks = barrier(cone, x)
    if not np.isfinite(val):
        return np.inf, np.zeros(cone.m), np.zeros((cone.m, cone.m))
    return val, grad, block_matrix(cone, blocks).toarray()


def analytic_centre(cone: ForceCone, x0: np.ndarray, basis: np.ndarray, iters: int = 50):
    """Analytic centre of {x0 + basis y} in the cone (damped Newton from x0,
    ``convex.damped_newton``) and the barrier Hessian there in the coordinates y (q x q)."""
    def newton_step(x, grad, hess):
        gw = basis.T @ grad
        step = np.linalg.solve(basis.T @ hess @ basis, -gw)
        return basis @ step, float(-gw @ step)     # step in x, Newton decrement squared
    x, _, _, hess, _ = damped_newton(x0, lambda x: _barrier(cone, x), newton_step, iters=iters,
                                     tol=1e-10)
    return x, basis.T @ hess @ basis


def round_slice(cone: ForceCone, x_start: np.ndarray, seed: int):
    """Rounding map of the slice and points of the slice to start chains from.

    Returns (directions, starts): directions (q, m), q = dof - 1, the rows of (slice_null @ L).T
    with L the rounding map in slice coordinates; starts, interior points of the slice (the last
    pilot chain, or points between the vertex centroid and the vertices). ``seed`` seeds the pilot.
    """
    ns = cone.slice_null
    q = ns.shape[1]
    if q == 0:
        return np.zeros((0, cone.m)), x_start[None, :].copy()
    verts = slice_vertices(cone) if cone.single and not cone.frictional else None
    if verts is not None and len(verts) > q:
        # the polytope's own vertices fix its shape: no pilot needed. Chain starts: points halfway
        # between the vertex centroid and each vertex (interior, distinct).
        centre = verts.mean(axis=0)
        chol = jittered_cholesky(np.cov((verts - centre) @ ns, rowvar=False).reshape(q, q))
        return (ns @ chol).T.copy(), 0.5 * (centre + verts)
    return _dikin_and_pilot(cone, x_start, ns, seed)


def round_affine(cone: ForceCone, x_start: np.ndarray, seed: int):
    """Rounding map and start points of an affine set {A x = b} in the cone (prescribed forces)."""
    if cone.null.shape[1] == 0:
        return np.zeros((0, cone.m)), x_start[None, :].copy()
    return _dikin_and_pilot(cone, x_start, cone.null, seed)


def _dikin_and_pilot(cone, x_start, basis, seed, max_rounds=6, samples_per_dim=10):
    """Dikin map at the analytic centre, checked (and refined) by pilot chains."""
    q = basis.shape[1]
    x, hw = analytic_centre(cone, x_start, basis)
    chol = jittered_cholesky(np.linalg.inv(hw))
    seed_kernel_rng(seed)
    n_pilot = min(max(100, samples_per_dim * q), 1000)   # large clusters: cap the pilot cost
    pilot = None
    for _ in range(max_rounds):
        directions = (basis @ chol).T.copy()
        pilot = uniform_chain(cone, x, directions, n_pilot, q)
        cov = np.cov(pilot @ basis, rowvar=False).reshape(q, q)
        inv = np.linalg.inv(chol)
        eig = np.linalg.eigvalsh(inv @ cov @ inv.T)
        if eig.min() > 0 and eig.max() < GROSS_ANISOTROPY * eig.min():
            break                               # isotropic up to the noise of a short pilot
        chol = jittered_cholesky(cov)
    return (basis @ chol).T.copy(), pilot
