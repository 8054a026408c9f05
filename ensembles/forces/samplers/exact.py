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
from ...kernels.exact import simplex_points

_CHUNK = 1 << 16
#: From this slice dimension on the slice is triangulated by pulling (``pulling_triangulation``)
#: instead of qhull's Delaunay (kept below it: the samples there are bitwise those of before).
PULLING_MIN_DIM = 5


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
        if q == 1:   # a segment
            self.simplices = np.array([[np.argmin(w[:, 0]), np.argmax(w[:, 0])]])
            self.weights = np.ones(1)
            return
        simplices = pulling_triangulation(verts, q, w) if q >= PULLING_MIN_DIM else None
        self.method = "pulling" if simplices is not None else "delaunay"
        if simplices is None:
            try:
                simplices = Delaunay(w).simplices
            except QhullError:
                simplices = Delaunay(w, qhull_options="QJ").simplices
        edges = w[simplices[:, 1:]] - w[simplices[:, :1]]
        vol = np.abs(np.linalg.det(edges)) / factorial(q)
        keep = vol > 0
        self.simplices = simplices[keep]
        self.weights = vol[keep] / vol[keep].sum()

    @property
    def n_simplices(self) -> int:
        return len(self.simplices)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n independent uniform points of the slice, shape (n, z): per chunk, uniforms pick
        the simplices (by volume), standard exponentials give flat Dirichlet weights, and one
        kernel call (``kernels.exact.simplex_points``) writes the points."""
        z = self.vertices.shape[1]
        out = np.empty((n, z))
        cum = np.cumsum(self.weights)
        cum[-1] = 1.0
        k = self.simplices.shape[1]
        simplices = np.ascontiguousarray(self.simplices, dtype=np.int64)
        vertices = np.ascontiguousarray(self.vertices, dtype=np.float64)
        for start in range(0, n, _CHUNK):
            size = min(_CHUNK, n - start)
            uniforms = rng.random(size)
            simplex_points(cum, simplices, vertices, uniforms, rng.standard_exponential((size, k)),
                           out[start:start + size])
        return out


def pulling_triangulation(verts: np.ndarray, q: int, w: np.ndarray | None = None,
                          tol: float = 1e-12) -> np.ndarray | None:
    """Pulling triangulation (simplices (ns, q + 1), vertex indices) of the slice polytope from
    its vertices, mostly by combinatorics; None if it fails (the caller then uses qhull).

    The slice {u >= 0, balance, sum u = 1} has dimension q = z - d - 1 and its faces are its
    intersections with sets of {u_j = 0}: a face is the set of vertices zero on a set Z of
    contacts (taken as all the contacts zero on every one of them), and a facet of a face F is
    F's part on one more {u_j = 0} of dimension dim F - 1. A vertex with exactly q zeros is
    simple (its q constraints are independent): a face holding one has dimension q - |Z|. Faces
    made only of other vertices (antipodal contacts make some, f_j = f_k = 1/2) get their
    dimension from the rank of their vertices' coordinates ``w`` (slice coordinates). The pulling
    triangulation of a face is the cone from its first vertex (in index order) over the pulling
    triangulations of its facets not containing that vertex; the same order on every face makes
    the pieces fit. No qhull: in slice dimension 8 (z = 12) its Delaunay took 7-25 s, this a
    fraction of a second.
    """
    nv, z = verts.shape
    zero = verts <= tol
    nzero = zero.sum(axis=1)
    if np.any(nzero < q):
        return None
    masks = (zero.astype(np.int64) << np.arange(z, dtype=np.int64)[None, :]).sum(axis=1)
    simple = nzero == q
    if not simple.all() and w is None:
        return None
    memo = {}

    def dim(members, zset):
        if simple[members].any():
            return q - bin(zset).count("1")
        if len(members) == 1:
            return 0
        return int(np.linalg.matrix_rank(w[members[1:]] - w[members[0]]))

    def pull(zset, members, k):
        if zset in memo:
            return memo[zset]
        if k == 0:
            out = [(int(members[0]),)]
        else:
            v0 = int(members[0])
            out = []
            seen = set()
            for j in range(z):
                bit = 1 << j
                if (zset | int(masks[v0])) & bit:
                    continue
                sub = members[(masks[members] & bit) != 0]
                if len(sub) < k:
                    continue
                fset = int(np.bitwise_and.reduce(masks[sub]))
                if fset in seen or dim(sub, fset) != k - 1:
                    continue
                seen.add(fset)
                out.extend((v0,) + s for s in pull(fset, sub, k - 1))
        memo[zset] = out
        return out

    top = int(np.bitwise_and.reduce(masks))
    simplices = np.array(pull(top, np.arange(nv), q), dtype=np.int64)
    return simplices if simplices.ndim == 2 and simplices.shape[1] == q + 1 else None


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
