"""Numba kernel of the billiard walk's path (``ensembles.forces.samplers.billiard.BilliardChain``): straight flight through
the product of cones, specular reflection at the cone it leaves, until the path length is used.

Coordinates as in ``billiard``: y-space direction w (unit), force-space velocity u = S w with S
block diagonal (``blocks[j]`` on contact j's variables ``idx[j]``, ``inverse[j]`` its inverse);
the kernel carries u only. The reflection at contact j needs the projector's columns at j's
variables, S P E_j (``cache[slot]``, (m, width)) and P_jj (``pjj[slot]``): the kernel stops
and returns when contact j's slot is not filled (``slot_of[j] < 0``); the caller fills it and
calls again with the reflection pending, or reflects itself with one projection.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .cone import cone_gradient
from .hit_and_run import first_hit

#: Status codes of ``billiard_path``.
DONE, TOO_MANY, NEED_COLUMNS, DEGENERATE = 0, 1, 2, 3
#: Reflections in a row with zero flight after which a path is refused.
MAX_STALLED = 100


@njit(cache=True)
def section_normal(x, j, idx, blocks, mu):
    """h = S_j grad g_j: contact j's block of the y-space normal of its cone's section at x (the
    outward normal is -h; zero outside j's variables)."""
    width = idx.shape[1]
    g = np.empty(width)
    cone_gradient(x, j, idx, mu, g)
    h = np.zeros(width)
    for a in range(width):
        for b in range(width):
            h[a] += blocks[j, a, b] * g[b]
    return h


@njit(cache=True)
def normal_dot(u, j, h, idx, inverse):
    """w . n for the y-space direction w = S^-1 u and n = P E_j h: w_j . h (P symmetric, w = P w),
    w_j = S_j^-1 u_j from contact j's inverse block."""
    width = idx.shape[1]
    wn = 0.0
    for a in range(width):
        t = 0.0
        for b in range(width):
            t += inverse[j, a, b] * u[idx[j, b]]
        wn += t * h[a]
    return wn


@njit(cache=True)
def _reflect(x, u, j, cols, pjj, idx, blocks, inverse, mu):
    """u reflected at contact j's cone through x, from the cached columns S P E_j (``cols``, (m,
    width)) and P's block P_jj: n . n = h . P_jj h, u -= 2 (w . n) / (n . n) S n. False when n
    vanishes (a degenerate section: the caller refuses the path)."""
    width = idx.shape[1]
    h = section_normal(x, j, idx, blocks, mu)
    nn = 0.0
    for a in range(width):
        for b in range(width):
            nn += h[a] * pjj[a, b] * h[b]
    if not nn > 0.0:
        return False
    coef = 2.0 * normal_dot(u, j, h, idx, inverse) / nn
    for i in range(u.shape[0]):
        t = 0.0
        for b in range(width):
            t += cols[i, b] * h[b]
        u[i] -= coef * t
    return True


@njit(cache=True)
def billiard_path(x, u, ell, k, max_k, last, pending, idx, blocks, inverse, z, dm1, mu, slot_of,
                  cache, pjj):
    """Advance the path from x with force-space velocity u = S w (both updated in place) for
    y-space length ``ell``.

    ``k``: reflections so far, ``max_k``: the most allowed; ``last``: the contact x lies on (-1:
    none); ``pending``: a contact to reflect at first, its columns in ``cache[slot_of[pending]]``
    (-1: none). Returns (status, ell left, k, last, contact): DONE (x is the end point), TOO_MANY,
    DEGENERATE (refuse the path), or NEED_COLUMNS: x is on the cone of ``contact``, whose columns
    are not in the cache; the caller reflects there (or fills a slot and calls again with
    ``pending`` = contact). A path that makes more than ``MAX_STALLED`` reflections in a row
    without moving is DEGENERATE too (a property of the path and of its reverse alike)."""
    stalled = 0
    while True:
        if pending >= 0:
            sl = slot_of[pending]
            if not _reflect(x, u, pending, cache[sl], pjj[sl], idx, blocks, inverse, mu):
                return DEGENERATE, ell, k, last, pending
            last = pending
            pending = -1
        s, j = first_hit(x, u, z, dm1, mu, last)
        stalled = stalled + 1 if s == 0.0 else 0
        if stalled > MAX_STALLED:          # held at a corner (or just outside a cone) by round-off
            return DEGENERATE, ell, k, last, j
        if s >= ell:
            for i in range(x.shape[0]):
                x[i] += ell * u[i]
            return DONE, 0.0, k, last, -1
        if k >= max_k:
            return TOO_MANY, ell, k, last, -1
        for i in range(x.shape[0]):
            x[i] += s * u[i]
        ell -= s
        k += 1
        if slot_of[j] < 0:
            return NEED_COLUMNS, ell, k, last, j
        pending = j
