"""Numba kernel of the billiard walk's path (``ensembles.forces.samplers.billiard.BilliardChain``): straight flight through
the product of cones, specular reflection at the cone it leaves, until the path length is used.

Coordinates as in ``billiard``: y-space direction w (unit), force-space velocity u = S w with S
block diagonal (``blocks[j]`` on contact j's variables ``idx[j]``, ``inverse[j]`` its inverse);
the kernel carries u only. Inside the kernel a point is **component-major**: position a z + j
holds component a of contact j (a = 0: the normal force f_j, a >= 1: its tangential
coordinates), so that the sweep over the contacts' exit times (``first_exit``), the flight and
the reflection are loops over contiguous arrays that vectorise (``component_major`` gives the
permutation from the library's layout, ``ensembles.kernels.cone``). The reflection at contact j
needs the projector's columns at j's variables, S P E_j, as ``cache[slot]`` (width, m), rows in
component-major order, and P_jj (``pjj[slot]``): the kernel stops and returns when contact j's
slot is not filled (``slot_of[j] < 0``); the caller fills it and calls again with the reflection
pending, or reflects itself with one projection.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .cone import INF, VECTOR_FLAGS, cone_gradient, exit_time

#: Status codes of ``billiard_path``.
DONE, TOO_MANY, NEED_COLUMNS, DEGENERATE = 0, 1, 2, 3
#: Reflections in a row with zero flight after which a path is refused.
MAX_STALLED = 100


def component_major(z, width):
    """The permutation p with x[p] component-major for a point x in the library's layout (f_0 ..
    f_{z-1}, then each contact's width - 1 tangential coordinates in turn); width 1 (mu = 0) and
    2 (d = 2) are the identity. ``idx`` of the kernel's contacts is then j + z * arange(width)."""
    if width <= 2:
        return np.arange(z * width)
    tau = z + (width - 1) * np.arange(z)[None, :] + np.arange(width - 1)[:, None]
    return np.concatenate([np.arange(z), tau.ravel()])


@njit(cache=True, fastmath=VECTOR_FLAGS, error_model="numpy")
def exit_times(x, u, z, width, mu, out):
    """out[j]: the s >= 0 at which x + s u leaves contact j's cone (inf: never), x inside the
    cones and both component-major; ``width`` 1 (mu = 0), 2 or 3."""
    if width == 1:
        for j in range(z):
            b = u[j]
            out[j] = max(-x[j] / b, 0.0) if b < 0.0 else INF
        return
    mu2 = mu * mu
    if width == 2:
        for j in range(z):
            f, b, t, v = x[j], u[j], x[z + j], u[z + j]
            out[j] = exit_time(mu2 * b * b - v * v, mu2 * f * b - t * v,
                               max(mu2 * f * f - t * t, 0.0), f, b)
        return
    for j in range(z):
        f, b = x[j], u[j]
        t1, t2, v1, v2 = x[z + j], x[2 * z + j], u[z + j], u[2 * z + j]
        out[j] = exit_time(mu2 * b * b - v1 * v1 - v2 * v2, mu2 * f * b - t1 * v1 - t2 * v2,
                           max(mu2 * f * f - t1 * t1 - t2 * t2, 0.0), f, b)


@njit(cache=True, fastmath=VECTOR_FLAGS, error_model="numpy")
def first_exit(x, u, z, width, mu, last, out):
    """Smallest s >= 0 at which x + s u leaves the product of cones, and the contact whose cone it
    leaves (-1: never, s = inf); component-major x, u; ``out`` (z,) scratch. ``last``: a contact x
    lies on the boundary of (just reflected from, -1 if none): its constraint is taken as exactly
    active there, so that round-off in its margin cannot stop the path at s = 0."""
    exit_times(x, u, z, width, mu, out)
    if last >= 0:
        b = u[last]
        if width == 1:
            out[last] = 0.0 if b < 0.0 else INF
        else:
            f = x[last]
            a = mu * mu * b * b
            h = mu * mu * f * b
            for k in range(1, width):
                a -= u[k * z + last] ** 2
                h -= x[k * z + last] * u[k * z + last]
            out[last] = exit_time(a, h, 0.0, f, b)
    best = INF
    for j in range(z):
        best = min(best, out[j])
    if best == INF:
        return INF, -1
    for j in range(z):
        if out[j] == best:
            return best, j
    return INF, -1


@njit(cache=True, fastmath=VECTOR_FLAGS, error_model="numpy")
def flight(x, u, s):
    """x += s u."""
    for i in range(x.shape[0]):
        x[i] += s * u[i]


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


@njit(cache=True, fastmath=VECTOR_FLAGS, error_model="numpy")
def add_columns(u, cols, weights):
    """u -= sum_b weights[b] cols[b] (cols: (width, m) rows, float64 or float32)."""
    for b in range(cols.shape[0]):
        wb = weights[b]
        row = cols[b]
        for i in range(u.shape[0]):
            u[i] -= wb * row[i]


@njit(cache=True)
def _reflect(x, u, j, cols, pjj, idx, blocks, inverse, mu):
    """u reflected at contact j's cone through x, from the cached columns S P E_j (``cols``,
    (width, m)) and P's block P_jj: n . n = h . P_jj h, u -= 2 (w . n) / (n . n) S n. False when n
    vanishes (a degenerate section: the caller refuses the path)."""
    width = idx.shape[1]
    h = section_normal(x, j, idx, blocks, mu)
    nn = 0.0
    for a in range(width):
        for b in range(width):
            nn += h[a] * pjj[a, b] * h[b]
    if not nn > 0.0:
        return False
    add_columns(u, cols, (2.0 * normal_dot(u, j, h, idx, inverse) / nn) * h)
    return True


@njit(cache=True, nogil=True)
def billiard_path(x, u, ell, k, max_k, last, pending, idx, blocks, inverse, z, mu, slot_of,
                  cache, pjj, hits):
    """Advance the path from x with force-space velocity u = S w (both component-major, updated
    in place) for y-space length ``ell``; ``idx`` the contacts' component-major positions.

    ``k``: reflections so far, ``max_k``: the most allowed; ``last``: the contact x lies on (-1:
    none); ``pending``: a contact to reflect at first, its columns in ``cache[slot_of[pending]]``
    (-1: none). Returns (status, ell left, k, last, contact): DONE (x is the end point), TOO_MANY,
    DEGENERATE (refuse the path), or NEED_COLUMNS: x is on the cone of ``contact``, whose columns
    are not in the cache; the caller reflects there (or fills a slot and calls again with
    ``pending`` = contact); ``hits[j]`` counts the reflections at contact j (columns cached
    or not: the caller's choice of what to cache). A path that makes more than ``MAX_STALLED`` reflections in a row
    without moving is DEGENERATE too (a property of the path and of its reverse alike). Releases
    the GIL: chains in threads share one cache (``samplers.billiard_group``)."""
    width = idx.shape[1]
    out = np.empty(z)
    stalled = 0
    while True:
        if pending >= 0:
            sl = slot_of[pending]
            if not _reflect(x, u, pending, cache[sl], pjj[sl], idx, blocks, inverse, mu):
                return DEGENERATE, ell, k, last, pending
            last = pending
            pending = -1
        s, j = first_exit(x, u, z, width, mu, last, out)
        stalled = stalled + 1 if s == 0.0 else 0
        if stalled > MAX_STALLED:          # held at a corner (or just outside a cone) by round-off
            return DEGENERATE, ell, k, last, j
        if s >= ell:
            flight(x, u, ell)
            return DONE, 0.0, k, last, -1
        if k >= max_k:
            return TOO_MANY, ell, k, last, -1
        flight(x, u, s)
        ell -= s
        k += 1
        hits[j] += 1
        if slot_of[j] < 0:
            return NEED_COLUMNS, ell, k, last, j
        pending = j
