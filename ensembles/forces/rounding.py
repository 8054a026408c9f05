"""Rounding of the slice {p = 1}: a linear map under which the slice is roughly isotropic.

Hit-and-run mixes in a number of steps that grows with the slice's aspect ratio, so thin or
elongated slices (contacts almost coplanar, t* z -> 0; tiny mu) stagnate unless rounded.
The map is found on the bounded slice, never on a capped cone (whose shape is set by the cap).

- Frictionless, z small enough: the slice is a polytope whose vertices are the positive
  dependencies of (d+1)-subsets of normals; their covariance gives the map (deterministic, cheap).
- Otherwise: a diagonal first guess (|tau| ~ mu f), then rounds of pilot hit-and-run whose sample
  covariance updates the map until it is close to isotropic.
"""
from __future__ import annotations

from itertools import combinations

import numpy as np

from .cone import ForceCone
from .kernels import run_chain, seed_kernel_rng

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


def _chol(cov):
    cov = 0.5 * (cov + cov.T)
    jitter = 1e-14 * max(np.trace(cov) / len(cov), 1e-300)
    return np.linalg.cholesky(cov + jitter * np.eye(len(cov)))


def slice_chain(cone: ForceCone, x0: np.ndarray, directions: np.ndarray, n: int, thin: int,
                coordinate: bool = True) -> np.ndarray:
    """Run slice hit-and-run from x0 (modified in place); return the n stored points (n, m)."""
    out = np.empty((n, cone.m))
    run_chain(x0, directions, np.zeros(len(directions)), cone.z, max(cone.d - 1, 1), cone.mu,
              np.inf, n, thin, coordinate, cone.null, True, out)
    return out


def round_slice(cone: ForceCone, x_start: np.ndarray, seed: int, max_rounds: int = 8,
                samples_per_dim: int = 30):
    """Rounding map L (q x q, q = dof - 1) of the slice and the last pilot points.

    Returns (directions, pilot): directions (q, m) = rows of (slice_null @ L).T, and the pilot
    points (a sample of the slice in the final map, used to start chains). ``seed`` seeds the pilot.
    """
    ns = cone.slice_null
    q = ns.shape[1]
    if q == 0:
        return np.zeros((0, cone.m)), x_start[None, :].copy()
    verts = None if cone.frictional else slice_vertices(cone)
    if verts is not None and len(verts) > q:
        w = (verts - verts.mean(axis=0)) @ ns
        chol = _chol(np.cov(w, rowvar=False).reshape(q, q))
    else:
        scale = np.ones(cone.m)
        scale[cone.z:] = min(cone.mu, 1.0)
        chol = _chol(ns.T @ (scale[:, None] ** 2 * ns))
    seed_kernel_rng(seed)
    x = x_start.copy()
    n_pilot = max(200, samples_per_dim * q)
    pilot = None
    for _ in range(max_rounds):
        directions = (ns @ chol).T.copy()
        pilot = slice_chain(cone, x, directions, n_pilot, q)
        w = pilot @ ns
        cov = np.cov(w, rowvar=False).reshape(q, q)
        inv = np.linalg.inv(chol)
        eig = np.linalg.eigvalsh(inv @ cov @ inv.T)
        if eig.min() > 0 and eig.max() / eig.min() < 6.0:
            break
        chol = _chol(cov)
    return (ns @ chol).T.copy(), pilot
