"""Numba kernels of hit-and-run on force cones: chord ends, the exact step along a chord, chains;
(the billiard's exit times along a ray: ``billiard.first_exit``). The cone itself: ``cone``.

Pure functions on arrays. Layout of a point x (length m): normal magnitudes f_0..f_{z-1}, then,
when mu > 0, tangential coordinates tau_j (d-1 each). Units are scaled so that alpha = 1: the
density along a chord x + s u is exp(-s (c . u)), c the pressure vector (ones on the f part).

The same kernel serves the cone (density exp(-p)), the capped cone (f_j <= fmax) and the slice
{p = 1} (directions with c . u = 0, so the step is uniform on the chord): one set of chord and
step functions for every variant, and for the cluster sampler later.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .cone import INF, cone_quadratic, halfspace, soc_interval, sparse_cone_quadratic


@njit(cache=True)
def seed_kernel_rng(seed):
    """Seed numba's own generator (per thread); chains are then bitwise reproducible."""
    np.random.seed(seed)


@njit(cache=True)
def normal_inverses(directions, z):
    """1 / u_j of each row's normal part (inf where u_j = 0): a half-space bound then costs a
    multiplication, not a division."""
    q = directions.shape[0]
    inverse = np.empty((q, z))
    for i in range(q):
        for j in range(z):
            inverse[i, j] = 1.0 / directions[i, j] if directions[i, j] != 0.0 else INF
    return inverse


@njit(cache=True)
def chord(x, u, uinv, z, dm1, mu, fmax):
    """Interval [lo, hi] (lo <= 0 <= hi) of s with x + s u in the cone (capped at fmax if finite).

    ``uinv[j] = 1 / u[j]`` on the normal part (precomputed for coordinate directions: the
    half-space bounds then cost a multiplication, not a division).
    """
    lo = -INF
    hi = INF
    if mu > 0.0:
        mu2 = mu * mu
        for j in range(z):
            a, h, c = cone_quadratic(x, u, j, z, dm1, mu2)
            lo, hi = soc_interval(a, h, c, x[j], u[j], lo, hi)
    else:
        for j in range(z):           # f_j + s u_j >= 0, branch-free
            r = -x[j] * uinv[j]
            lo = max(lo, r if u[j] > 0.0 else -INF)
            hi = min(hi, r if u[j] < 0.0 else INF)
    if fmax < INF:
        for j in range(z):           # f_j + s u_j <= fmax
            r = (fmax - x[j]) * uinv[j]
            hi = min(hi, r if u[j] > 0.0 else INF)
            lo = max(lo, r if u[j] < 0.0 else -INF)
    if lo > 0.0:
        lo = 0.0
    if hi < 0.0:
        hi = 0.0
    return lo, hi


@njit(cache=True)
def chord_step(lo, hi, rate, uniform):
    """Exact draw from exp(-rate s) on [lo, hi] (a truncated exponential; uniform if rate ~ 0)."""
    width = hi - lo
    if rate == 0.0 or (width < INF and abs(rate) * width < 1e-12):
        return lo + uniform * width
    if rate > 0.0:
        # lo is finite on a pointed cone when rate > 0
        return lo - np.log1p(uniform * np.expm1(-rate * width)) / rate
    return hi + np.log1p(uniform * np.expm1(rate * width)) / (-rate)


@njit(cache=True)
def line_step(x, u, uinv, rate, z, dm1, mu, fmax):
    """One exact hit-and-run move of x along the dense direction u; returns 1 if the chord had
    zero length (the point did not move), else 0."""
    lo, hi = chord(x, u, uinv, z, dm1, mu, fmax)
    s = chord_step(lo, hi, rate, np.random.random())
    for a in range(x.shape[0]):
        x[a] += s * u[a]
    return 1 if hi - lo <= 0.0 else 0


@njit(cache=True)
def run_chain(x, directions, rates, z, dm1, mu, fmax, n_keep, thin, coordinate, project,
              anchor, pweights, out):
    """Hit-and-run: ``n_keep`` stored points, ``thin`` steps apart, written to ``out`` (n_keep, m).

    directions (q, m): rows span the move space (null space, rounded coordinates); rates (q,) their
    pressure slopes c . u. ``coordinate``: move along the rows in turn (systematic scan: each
    move is exact along its line, so the sweep leaves the target invariant; it gave twice the ESS
    per step of a random row), else along a random Gaussian combination of the rows.
    Every 1024 steps x is projected back onto its affine set anchor + span(project) (``project``
    (m, k) orthonormal) and, when ``pweights`` is not empty, rescaled to pweights . x[:z] = 1
    (the slice {p = 1}), to stop round-off drift. Returns the number of zero-length chords.
    """
    q, m = directions.shape
    inverse = normal_inverses(directions, z)
    g_dir = np.empty(m)
    g_inv = np.empty(z)
    stuck = 0
    steps = 0
    i = -1
    for it in range(n_keep):
        for _ in range(thin):
            if coordinate:
                i = i + 1 if i + 1 < q else 0    # systematic scan: twice the ESS per step of random
                u = directions[i]
                uinv = inverse[i]
                rate = rates[i]
            else:
                u = g_dir
                uinv = g_inv
                u[:] = 0.0
                rate = 0.0
                for i in range(q):
                    g = np.random.standard_normal()
                    rate += g * rates[i]
                    for a in range(m):
                        u[a] += g * directions[i, a]
                for j in range(z):
                    uinv[j] = 1.0 / u[j] if u[j] != 0.0 else INF
            stuck += line_step(x, u, uinv, rate, z, dm1, mu, fmax)
            steps += 1
            if steps & 1023 == 0:
                _reproject(x, project, anchor, pweights)
        for a in range(m):
            out[it, a] = x[a]
    return stuck


@njit(cache=True)
def _reproject(x, basis, anchor, pweights):
    """x onto anchor + span(basis) (skipped for a basis without columns: the caller projects,
    as the sparse sampler does), then rescaled to pweights . x = 1 if pweights is not empty."""
    m, k = basis.shape
    if k > 0:
        y = np.zeros(k)
        for a in range(m):
            for b in range(k):
                y[b] += basis[a, b] * (x[a] - anchor[a])
        for a in range(m):
            acc = anchor[a]
            for b in range(k):
                acc += basis[a, b] * y[b]
            x[a] = acc
    if pweights.shape[0] > 0:
        p = 0.0
        for j in range(pweights.shape[0]):
            p += pweights[j] * x[j]
        for a in range(m):
            x[a] /= p


@njit(cache=True)
def sparse_chord(x, cptr, con, blk, i, z, dm1, mu, fmax):
    """chord() for sparse direction i: contacts con[cptr[i]:cptr[i+1]], with (f, tau) components
    blk[k, 0] and blk[k, 1:] on contact con[k]; only those contacts can bound the chord."""
    lo = -INF
    hi = INF
    mu2 = mu * mu
    for k in range(cptr[i], cptr[i + 1]):
        j = con[k]
        f = x[j]
        b = blk[k, 0]
        if mu > 0.0:
            a, h, c = sparse_cone_quadratic(x, blk, k, j, z, dm1, mu2)
            lo, hi = soc_interval(a, h, c, f, b, lo, hi)
        else:
            lo, hi = halfspace(f, b, lo, hi)
        if fmax < INF:
            lo, hi = halfspace(fmax - f, -b, lo, hi)
    if lo > 0.0:
        lo = 0.0
    if hi < 0.0:
        hi = 0.0
    return lo, hi


@njit(cache=True)
def run_local_chain(x, cptr, con, blk, local_rates, directions, rates, z, dm1, mu, fmax, n_keep,
                    sweeps, project, anchor, pweights, out):
    """Hit-and-run with sparse (local) and dense directions: one sweep moves along every sparse
    direction, then every dense row, in turn (systematic scan, each move exact along its line).

    Sparse directions (clusters: null vectors of the balance rows of a few grains' contacts) cost
    only their support per move, so they keep local forces mixing while the dense (rounded, global)
    rows move the modes no local vector spans. ``sweeps`` sweeps between stored samples; drift is
    projected out as in run_chain. Returns the number of zero-length chords.
    """
    q_local = cptr.shape[0] - 1
    q, m = directions.shape
    inverse = normal_inverses(directions, z)
    stuck = 0
    steps = 0
    for it in range(n_keep):
        for _ in range(sweeps):
            for i in range(q_local):
                lo, hi = sparse_chord(x, cptr, con, blk, i, z, dm1, mu, fmax)
                if hi - lo <= 0.0:
                    stuck += 1
                s = chord_step(lo, hi, local_rates[i], np.random.random())
                for k in range(cptr[i], cptr[i + 1]):
                    j = con[k]
                    x[j] += s * blk[k, 0]
                    if mu > 0.0:
                        for t in range(dm1):
                            x[z + j * dm1 + t] += s * blk[k, 1 + t]
            for i in range(q):
                stuck += line_step(x, directions[i], inverse[i], rates[i], z, dm1, mu, fmax)
            steps += 1
            if steps & 15 == 0:
                _reproject(x, project, anchor, pweights)
        for a in range(m):
            out[it, a] = x[a]
    return stuck


@njit(cache=True)
def constraint_chord(x, u, G, h, soc_ptr, soc_a, soc_b, soc_c, soc_d, lo, hi):
    """Intersect [lo, hi] with the chord of x + s u in {G x <= h} and in the cones
    ||A_k x + b_k|| <= c_k . x + d_k (rows soc_ptr[k]:soc_ptr[k+1] of soc_a, soc_b): the same
    quadratic and interval as a Coulomb cone (``cone.soc_interval``)."""
    m = x.shape[0]
    for i in range(G.shape[0]):
        gx = 0.0
        gu = 0.0
        for a in range(m):
            gx += G[i, a] * x[a]
            gu += G[i, a] * u[a]
        lo, hi = halfspace(h[i] - gx, -gu, lo, hi)
    for k in range(soc_d.shape[0]):
        sig = soc_d[k]
        beta = 0.0
        for a in range(m):
            sig += soc_c[k, a] * x[a]
            beta += soc_c[k, a] * u[a]
        qa = beta * beta
        qh = sig * beta
        qc = sig * sig
        for r in range(soc_ptr[k], soc_ptr[k + 1]):
            rx = soc_b[r]
            ru = 0.0
            for a in range(m):
                rx += soc_a[r, a] * x[a]
                ru += soc_a[r, a] * u[a]
            qa -= ru * ru
            qh -= rx * ru
            qc -= rx * rx
        lo, hi = soc_interval(qa, qh, qc, sig, beta, lo, hi)
    return lo, hi


@njit(cache=True)
def run_conditioned_chain(x, directions, rates, z, dm1, mu, G, h, soc_ptr, soc_a, soc_b, soc_c,
                          soc_d, n_keep, thin, project, anchor, out):
    """Hit-and-run (systematic scan over the rows of ``directions``) on the force cone cut by
    the user's constraints (``constraint_chord``), density exp(-rate s) along each row; every
    1024 moves x is projected back onto anchor + span(project). Returns zero-length chords."""
    q, m = directions.shape
    inverse = normal_inverses(directions, z)
    stuck = 0
    steps = 0
    i = -1
    for it in range(n_keep):
        for _ in range(thin):
            i = i + 1 if i + 1 < q else 0
            u = directions[i]
            lo, hi = chord(x, u, inverse[i], z, dm1, mu, INF)
            lo, hi = constraint_chord(x, u, G, h, soc_ptr, soc_a, soc_b, soc_c, soc_d, lo, hi)
            if lo > 0.0:
                lo = 0.0
            if hi < 0.0:
                hi = 0.0
            s = chord_step(lo, hi, rates[i], np.random.random())
            for a in range(m):
                x[a] += s * u[a]
            if hi - lo <= 0.0:
                stuck += 1
            steps += 1
            if steps & 1023 == 0:
                _reproject(x, project, anchor, np.zeros(0))
        for a in range(m):
            out[it, a] = x[a]
    return stuck


@njit(cache=True)
def run_slice_chain(x, directions, z, dm1, mu, n_keep, thin, project, pweights, scale, out):
    """run_chain() specialised to the factorised sampler's moves: uniform (rate 0) along the
    rows of ``directions`` in turn (systematic scan), no cap. Per row it precomputes what depends
    on the row alone: 1 / u_j (frictionless) or the cone quadratic's a_j = mu^2 u_j^2 - |du_t,j|^2
    (frictional), so a move costs the h, c of each contact, its roots and the update of x. The
    same arithmetic in the same order and the same random numbers as run_chain(coordinate=True,
    rates = 0, fmax = inf): bitwise the same chain. Stored points are multiplied by ``scale[it]``
    (the factorised sampler's pressures) when ``scale`` is not empty. Returns the number of
    zero-length chords."""
    q, m = directions.shape
    pre = np.empty((q, z))
    mu2 = mu * mu
    for i in range(q):
        for j in range(z):
            b = directions[i, j]
            if mu > 0.0:
                a = mu2 * b * b
                k0 = z + j * dm1
                for t in range(k0, k0 + dm1):
                    a -= directions[i, t] * directions[i, t]
                pre[i, j] = a
            else:
                pre[i, j] = 1.0 / b if b != 0.0 else INF
    zero = np.zeros(m)
    stuck = 0
    steps = 0
    i = -1
    for it in range(n_keep):
        for _ in range(thin):
            i = i + 1 if i + 1 < q else 0
            lo = -INF
            hi = INF
            if mu > 0.0:
                for j in range(z):
                    f = x[j]
                    b = directions[i, j]
                    h = mu2 * f * b
                    c = mu2 * f * f
                    k0 = z + j * dm1
                    for t in range(k0, k0 + dm1):
                        h -= x[t] * directions[i, t]
                        c -= x[t] * x[t]
                    lo, hi = soc_interval(pre[i, j], h, c, f, b, lo, hi)
            else:
                for j in range(z):
                    r = -x[j] * pre[i, j]
                    lo = max(lo, r if directions[i, j] > 0.0 else -INF)
                    hi = min(hi, r if directions[i, j] < 0.0 else INF)
            if lo > 0.0:
                lo = 0.0
            if hi < 0.0:
                hi = 0.0
            s = lo + np.random.random() * (hi - lo)
            for a in range(m):
                x[a] += s * directions[i, a]
            if hi - lo <= 0.0:
                stuck += 1
            steps += 1
            if steps & 1023 == 0:
                _reproject(x, project, zero, pweights)
        if scale.shape[0] > 0:
            p = scale[it]
            for a in range(m):
                out[it, a] = x[a] * p
        else:
            for a in range(m):
                out[it, a] = x[a]
    return stuck
