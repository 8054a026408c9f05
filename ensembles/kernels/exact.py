"""Numba kernel of the exact (iid) slice sampler: points of a triangulated polytope.

``simplex_points`` turns uniforms (the simplex choice) and standard exponentials (a flat
Dirichlet point, normalised here) into points of the simplices, written straight into the
output rows: no (n, k, z) corner array, no einsum. The random numbers come from the caller's
numpy generator (the same draws, in the same order, as the numpy code it replaces).
"""
from __future__ import annotations

from numba import njit


@njit(cache=True)
def simplex_points(cum, simplices, vertices, uniforms, expo, out):
    """out[i] = sum_a b_a vertices[simplices[s_i, a]], s_i the first index with
    cum[s_i] > uniforms[i] (``searchsorted(cum, u, side='right')``) and b = expo[i] / sum(expo[i]).

    cum (ns,): cumulative simplex weights, cum[-1] = 1; simplices (ns, k) vertex indices;
    vertices (nv, z); uniforms (n,); expo (n, k); out (n, z).
    """
    ns = cum.shape[0]
    k = simplices.shape[1]
    z = vertices.shape[1]
    for i in range(uniforms.shape[0]):
        u = uniforms[i]
        lo = 0
        hi = ns
        while lo < hi:                   # first cum[idx] > u
            mid = (lo + hi) >> 1
            if cum[mid] <= u:
                lo = mid + 1
            else:
                hi = mid
        idx = min(lo, ns - 1)
        total = 0.0
        for a in range(k):
            total += expo[i, a]
        for c in range(z):
            out[i, c] = 0.0
        for a in range(k):
            b = expo[i, a] / total
            v = simplices[idx, a]
            for c in range(z):
                out[i, c] += b * vertices[v, c]
