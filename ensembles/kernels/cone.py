"""The Coulomb cone of one contact, for compiled code: its one home in the kernels.

Contact j's variables in a point x (length m): the normal magnitude f_j = x[j] and, when mu > 0,
the tangential coordinates tau_j = x[z + j (d-1) : z + (j+1)(d-1)]. The cone is
g_j = mu^2 f_j^2 - |tau_j|^2 >= 0 with f_j >= 0 (the nappe), or f_j >= 0 alone when mu = 0.
Along a line x + s u, g_j is the quadratic a s^2 + 2 h s + c (``cone_quadratic``) and the set
of s inside the cone is an interval or half-line (``soc_interval``). The numpy side of the same
cone (log barrier, its Hessian blocks) is ``ensembles.forces.cone``.
"""
from __future__ import annotations

import numpy as np
from numba import njit

INF = np.inf


@njit(cache=True, inline="always")
def halfspace(value, rate, lo, hi):
    """Keep value + s * rate >= 0."""
    if rate > 0.0:
        b = -value / rate
        if b > lo:
            lo = b
    elif rate < 0.0:
        b = -value / rate
        if b < hi:
            hi = b
    return lo, hi


@njit(cache=True, inline="always")
def soc_interval(a, h, c, f, b, lo, hi):
    """Intersect [lo, hi] with {s : a s^2 + 2 h s + c >= 0, f + s b >= 0} (one friction cone).

    For the cone |tau| <= mu f along x + s u: a = mu^2 b^2 - |dtau|^2, h = mu^2 f b - tau . dtau,
    c = mu^2 f^2 - |tau|^2 >= 0 at the current point. Roots from the cancellation-free formula;
    a > 0 (direction inside the double cone) gives a half-line, a < 0 a bounded interval.
    """
    if c < 0.0:
        c = 0.0                      # round-off: the current point is on the boundary
    disc = h * h - a * c
    if a < 0.0:                      # concave: a bounded interval around 0
        qq = -(h + np.sqrt(disc)) if h >= 0.0 else -(h - np.sqrt(disc))
        if qq == 0.0:
            return 0.0, 0.0
        r1 = qq / a
        r2 = c / qq
        lo = max(lo, min(r1, r2))
        hi = min(hi, max(r1, r2))
        return lo, hi
    if a > 0.0 and disc > 0.0:       # a half-line, on the side where f grows
        qq = -(h + np.sqrt(disc)) if h >= 0.0 else -(h - np.sqrt(disc))
        r1 = qq / a
        r2 = c / qq if qq != 0.0 else 0.0
        # the end towards the other nappe is the root nearer 0 where g falls that way; where g
        # rises that way (only by round-off: a line through the apex) it is where f reaches 0,
        # as in exit_time (the roots would put the end at 0 and shorten the chord)
        if b > 0.0:
            lo = max(lo, max(r1, r2) if h > 0.0 else -f / b)
        else:
            hi = min(hi, min(r1, r2) if h < 0.0 else -f / b)
        return lo, hi
    if a == 0.0 and h != 0.0:        # g linear
        lo, hi = halfspace(c, 2.0 * h, lo, hi)
    return halfspace(f, b, lo, hi)  # only the nappe condition binds


#: fastmath flags of the vectorised loops (``exit_time`` and its callers): contraction and
#: reassociation only; not nnan / ninf, since exit times are inf where a ray never leaves.
VECTOR_FLAGS = {"nsz", "contract", "reassoc"}


@njit(cache=True, inline="always", fastmath=VECTOR_FLAGS, error_model="numpy")
def exit_time(a, h, c, f, b):
    """The s >= 0 at which x + s u first leaves contact j's cone, from the coefficients of its g
    along the ray (``cone_quadratic``: g = a s^2 + 2 h s + c, c >= 0 with x inside), its normal
    force f and rate b = u_j; inf if it never does. Without branches on the data, so that a loop
    over contacts vectorises. ``soc_interval``'s upper end (tested to agree), including where a
    ray moves towards the other nappe with g rising (round-off; stopping it at 0 stalled billiard
    paths):

    - a < 0 (concave, a bounded chord): the positive root, c / (sqrt(h^2 - a c) - h) for h < 0,
      (h + sqrt(h^2 - a c)) / (-a) for h >= 0 (cancellation-free);
    - a >= 0, b > 0 (a direction inside the cone, into its nappe): never;
    - a >= 0, b <= 0 (towards the other nappe): the smaller positive root when g falls (h < 0)
      and has real roots, else where f reaches 0 (-f / b: g never falls there, or only by
      round-off, as for a contact whose velocity is round-off or a ray through the apex).
    """
    disc = h * h - a * c
    sq = np.sqrt(max(disc, 0.0))
    neg = h < 0.0
    r = (c if neg else h + sq) / (sq - h if neg else -a)
    if a < 0.0:
        return r
    if b > 0.0:
        return INF
    nappe = f / (-b) if b < 0.0 else INF
    root = min(r, (sq - h) / a) if (neg and disc > 0.0) else INF
    return max(min(root, nappe), 0.0)


@njit(cache=True, inline="always")
def cone_quadratic(x, u, j, z, dm1, mu2):
    """Coefficients (a, h, c) of mu^2 f^2 - |tau|^2 = a s^2 + 2 h s + c along x + s u, contact j."""
    f = x[j]
    b = u[j]
    a = mu2 * b * b
    h = mu2 * f * b
    c = mu2 * f * f
    k0 = z + j * dm1
    for i in range(k0, k0 + dm1):
        a -= u[i] * u[i]
        h -= x[i] * u[i]
        c -= x[i] * x[i]
    return a, h, c


@njit(cache=True, inline="always")
def sparse_cone_quadratic(x, blk, k, j, z, dm1, mu2):
    """cone_quadratic() along a sparse direction: its (f, tau) components on contact j are
    blk[k, 0] and blk[k, 1:]."""
    f = x[j]
    b = blk[k, 0]
    a = mu2 * b * b
    h = mu2 * f * b
    c = mu2 * f * f
    k0 = z + j * dm1
    for t in range(dm1):
        a -= blk[k, 1 + t] * blk[k, 1 + t]
        h -= x[k0 + t] * blk[k, 1 + t]
        c -= x[k0 + t] * x[k0 + t]
    return a, h, c


@njit(cache=True, inline="always")
def cone_gradient(x, j, idx, mu, out):
    """Gradient of g_j = mu^2 f_j^2 - |tau_j|^2 (of f_j when mu = 0) on contact j's variables
    ``idx[j]`` = (f_j, tau_j), written to ``out`` (width,): the inward normal of the cone at x."""
    if mu == 0.0:
        out[0] = 1.0
        return
    out[0] = 2.0 * mu * mu * x[idx[j, 0]]
    for a in range(1, idx.shape[1]):
        out[a] = -2.0 * x[idx[j, a]]


@njit(cache=True)
def tangential_vectors(x, z, tangents, out):
    """out[i, j] = T_j tau_j of each stored point x[i] (rows of length m: f, then tau):
    the contact's tangential force in lab coordinates. tangents (z, d, d-1): T_j's columns;
    out (n, z, d)."""
    d = tangents.shape[1]
    b = tangents.shape[2]
    for i in range(x.shape[0]):
        for j in range(z):
            base = z + j * b
            for a in range(d):
                s = 0.0
                for k in range(b):
                    s += tangents[j, a, k] * x[i, base + k]
                out[i, j, a] = s
