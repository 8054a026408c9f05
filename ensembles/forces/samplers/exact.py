"""Exact iid sampling of a frictionless slice {p = 1}: triangulate the polytope, pick simplices.

The frictionless slice is a polytope whose vertices are known (``rounding.slice_vertices``). A
Delaunay triangulation of its vertices (qhull, in rounded slice coordinates) splits it into
simplices; a simplex drawn with probability proportional to its volume and a flat Dirichlet point
in it give an exactly uniform point of the slice. No Markov chain: every sample is independent.
Worth it while the triangulation is small: low slice dimension (z close to d + 1).
"""
from __future__ import annotations

import time
from math import factorial

import numpy as np
from scipy.spatial import Delaunay, QhullError

from ...errors import SamplerError
from ..cone import ForceCone
from ..rounding import slice_vertices

_CHUNK = 1 << 16


class SliceTriangulation:
    """Simplices of the frictionless slice with their volumes; ``sample`` draws uniform points."""

    def __init__(self, cone: ForceCone):
        if cone.frictional:
            raise SamplerError("the exact slice sampler needs a polytope: frictionless grains only")
        verts = slice_vertices(cone)
        if verts is None:
            raise SamplerError("too many contacts to enumerate the slice's vertices")
        verts = _unique_rows(verts)
        q = cone.dof - 1
        self.vertices = verts
        if q == 0:
            self.simplices = np.zeros((1, 1), dtype=np.int64)
            self.weights = np.ones(1)
            return
        w = (verts - verts.mean(axis=0)) @ cone.slice_null
        # whiten so that thin (near-degenerate) slices are triangulated in well-scaled coordinates
        u, s, vt = np.linalg.svd(w, full_matrices=False)
        w = u * (s / s[0] > 1e-14)[None, :]
        w = w[:, :q]
        try:
            tri = Delaunay(w) if q > 1 else None
        except QhullError:
            tri = Delaunay(w, qhull_options="QJ")
        if tri is None:   # a segment
            self.simplices = np.array([[np.argmin(w[:, 0]), np.argmax(w[:, 0])]])
            self.weights = np.ones(1)
            return
        edges = w[tri.simplices[:, 1:]] - w[tri.simplices[:, :1]]
        vol = np.abs(np.linalg.det(edges)) / factorial(q)
        keep = vol > 0
        self.simplices = tri.simplices[keep]
        self.weights = vol[keep] / vol[keep].sum()

    @property
    def n_simplices(self) -> int:
        return len(self.simplices)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n independent uniform points of the slice, shape (n, z)."""
        z = self.vertices.shape[1]
        out = np.empty((n, z))
        cum = np.cumsum(self.weights)
        cum[-1] = 1.0
        k = self.simplices.shape[1]
        for start in range(0, n, _CHUNK):
            size = min(_CHUNK, n - start)
            idx = np.searchsorted(cum, rng.random(size), side="right")
            bary = rng.standard_exponential((size, k))
            bary /= bary.sum(axis=1)[:, None]
            corners = self.vertices[self.simplices[idx]]          # (size, k, z)
            out[start:start + size] = np.einsum("nk,nkz->nz", bary, corners)
        return out


def _unique_rows(v, tol=1e-12):
    """Drop vertices repeated by degenerate (d+1)-subsets."""
    keep = []
    for i, row in enumerate(v):
        if all(np.max(np.abs(row - v[j])) > tol for j in keep):
            keep.append(i)
    return v[keep]


def triangulation(model) -> SliceTriangulation:
    """The frictionless slice's triangulation, computed once per model; its time counts in
    ``model.setup_seconds``."""
    if "triangulation" not in model.cache:
        t0 = time.perf_counter()
        model.cache["triangulation"] = SliceTriangulation(model.cone)
        model.setup_seconds += time.perf_counter() - t0
    return model.cache["triangulation"]


def sample(model, alpha, n, ss):
    """n iid samples in force units: u uniform on the slice, p ~ Gamma(dof, 1/alpha).
    Returns (points (n, m), seconds)."""
    tri = triangulation(model)
    t0 = time.perf_counter()
    rng = np.random.default_rng(ss)
    x = tri.sample(n, rng)
    x *= rng.gamma(model.dof, 1.0 / alpha, size=n)[:, None]
    return x, time.perf_counter() - t0
