"""Cheap dense random packings of equal spheres in a walled cube, for tests and benchmarks.

:func:`synthetic_packing` returns a :class:`~dem_reference.packing.Packing` like the ones
:func:`dem_reference.load` reads from LIGGGHTS, made in seconds instead of hours:

1. Geometry (Lubachevsky-Stillinger-like fast compression): random centres in the cube, radii
   grown from packing fraction 0.3 to ``phi`` over ``grow_sweeps`` sweeps, then up to
   ``relax_sweeps`` more (default max(120, min(1000, 2e7 / n))), until the deepest overlap is
   below ``overlap_tol`` diameters. In small boxes (n of a few hundred, side < 8 d) the walls make
   phi = 0.58 too dense for this and overlaps of ~0.1 d remain (``meta`` says how deep); use
   phi = 0.5 there when overlaps matter. A sweep
   is one Gauss-Seidel pass of pairwise overlap removal (each overlapping pair pushed apart along
   its line of centres, over-relaxed by 1.8; walls clamp the centres), in numba on a cell list.
   The result is a dense disordered packing, not a mechanically jammed one (no dynamics).
2. Contacts: the ``z_mean * n / 2`` closest pairs. All grains get the contact radius (half the
   largest contact distance), so the contacts are exactly the overlapping pairs of the returned
   radii (``r`` differs from ``radius`` by ~1e-3), as in a LIGGGHTS dump; grains overlapping a wall
   touch it.
3. Forces (``forces="balanced"``, the default): vector contact forces and wall normal forces that
   balance every grain's net force exactly (to the solver's 1e-10 relative tolerance), the
   least-squares closest to Hertz-like normal forces ``delta**1.5`` (delta = overlap). Torques
   are not balanced and a fraction of the normal forces (``meta["tensile_fraction"]``) come out
   tensile: these are test forces with the right bookkeeping, not DEM physics. ``"hertz"`` keeps
   the unbalanced normal guesses, ``"zero"`` sets every force to 0 (geometry-only tests).
   Forces are scaled so the mean normal force is ``force_scale``.
"""
from __future__ import annotations

import numpy as np
from numba import njit
from scipy import sparse
from scipy.spatial import cKDTree

from .errors import InvalidInputError
from .packing import Packing

__all__ = ["synthetic_packing", "overlapping_pairs"]

OMEGA = 1.8  # over-relaxation of the overlap-removal sweeps (1.9 diverges)


@njit(cache=True)
def _cell_of(x, lo, hi, nc):
    n = x.shape[0]
    cell = np.empty(n, np.int64)
    for i in range(n):
        c = 0
        for a in range(3):
            k = int((x[i, a] - lo[a]) / (hi[a] - lo[a]) * nc[a])
            k = min(max(k, 0), nc[a] - 1)
            c = c * nc[a] + k
        cell[i] = c
    return cell


@njit(cache=True)
def _sweep(x, head, nc, rr, lo, hi, omega):
    """One Gauss-Seidel overlap-removal sweep over x sorted by cell; returns the deepest overlap."""
    maxov = 0.0
    d2 = 4.0 * rr * rr
    for cx in range(nc[0]):
        for cy in range(nc[1]):
            for cz in range(nc[2]):
                c = (cx * nc[1] + cy) * nc[2] + cz
                for i in range(head[c], head[c + 1]):
                    for dx in range(-1, 2):
                        kx = cx + dx
                        if kx < 0 or kx >= nc[0]:
                            continue
                        for dy in range(-1, 2):
                            ky = cy + dy
                            if ky < 0 or ky >= nc[1]:
                                continue
                            for dz in range(-1, 2):
                                kz = cz + dz
                                if kz < 0 or kz >= nc[2]:
                                    continue
                                c2 = (kx * nc[1] + ky) * nc[2] + kz
                                if c2 < c:
                                    continue
                                j0 = i + 1 if c2 == c else head[c2]
                                for j in range(j0, head[c2 + 1]):
                                    ex = x[j, 0] - x[i, 0]
                                    ey = x[j, 1] - x[i, 1]
                                    ez = x[j, 2] - x[i, 2]
                                    q = ex * ex + ey * ey + ez * ez
                                    if q < d2:
                                        dist = np.sqrt(q)
                                        ov = 2.0 * rr - dist
                                        if ov > maxov:
                                            maxov = ov
                                        if dist < 1e-12:
                                            ex, ey, ez, dist = 1.0, 0.0, 0.0, 1.0
                                        f = 0.5 * omega * ov / dist
                                        x[i, 0] -= f * ex
                                        x[i, 1] -= f * ey
                                        x[i, 2] -= f * ez
                                        x[j, 0] += f * ex
                                        x[j, 1] += f * ey
                                        x[j, 2] += f * ez
                    for a in range(3):
                        if x[i, a] < lo[a] + rr:
                            x[i, a] = lo[a] + rr
                        elif x[i, a] > hi[a] - rr:
                            x[i, a] = hi[a] - rr
    return maxov


def _relax(x, r, lo, hi, r_start, n_grow, n_relax, tol):
    nc = np.maximum(1, ((hi - lo) / (2 * r * 1.02)).astype(np.int64))
    ncell = int(np.prod(nc))
    worst, sweeps = np.inf, 0
    for it in range(n_grow + n_relax):
        rr = r if it >= n_grow else r_start + (r - r_start) * (it + 1) / n_grow
        if it % 4 == 0:  # re-sort by cell (grains move < 0.02 d per sweep late on)
            cell = _cell_of(x, lo, hi, nc)
            order = np.argsort(cell, kind="stable")
            x = np.ascontiguousarray(x[order])
            head = np.searchsorted(cell[order], np.arange(ncell + 1))
        worst = _sweep(x, head, nc, rr, lo, hi, OMEGA)
        sweeps = it + 1
        if it >= n_grow and worst < tol * 2 * r:
            break
    return x, sweeps, worst / (2 * r)


def overlapping_pairs(positions, radii):
    """All pairs (i < j, rows) with |x_i - x_j| < r_i + r_j, sorted; the independent contact check."""
    positions = np.asarray(positions, float)
    radii = np.asarray(radii, float)
    pairs = cKDTree(positions).query_pairs(2 * radii.max(), output_type="ndarray")
    if pairs.size == 0:
        return np.zeros((0, 2), np.int64)
    d = np.linalg.norm(positions[pairs[:, 1]] - positions[pairs[:, 0]], axis=1)
    pairs = pairs[d < radii[pairs[:, 0]] + radii[pairs[:, 1]]]
    pairs = np.sort(pairs, axis=1)
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))].astype(np.int64)


@njit(cache=True)
def _pcg(indptr, indices, data, diag, b, rtol, maxiter):
    """Jacobi-preconditioned conjugate gradients for the CSR matrix (indptr, indices, data);
    written out in numba: numpy's BLAS dot is thread-bound and ~100x slower on a busy 2-core box."""
    n = b.shape[0]
    x = np.zeros(n)
    r = b.copy()
    z = r / diag
    p = z.copy()
    ap = np.empty(n)
    rz = 0.0
    bb = 0.0
    for i in range(n):
        rz += r[i] * z[i]
        bb += b[i] * b[i]
    tol2 = rtol * rtol * bb
    for it in range(maxiter):
        rr = 0.0
        for i in range(n):
            rr += r[i] * r[i]
        if rr <= tol2:
            return x, it
        pap = 0.0
        for i in range(n):
            acc = 0.0
            for k in range(indptr[i], indptr[i + 1]):
                acc += data[k] * p[indices[k]]
            ap[i] = acc
            pap += p[i] * acc
        if pap <= 0.0:
            return x, -1
        alpha = rz / pap
        rz_new = 0.0
        for i in range(n):
            x[i] += alpha * p[i]
            r[i] -= alpha * ap[i]
            z[i] = r[i] / diag[i]
            rz_new += r[i] * z[i]
        beta = rz_new / rz
        rz = rz_new
        for i in range(n):
            p[i] = z[i] + beta * p[i]
    return x, -2


def _balance(n, pairs, normal, f0, wall_grain, wall_axis, wall_sign, g0):
    """Closest (least squares) forces to the guesses (f0 per contact, vector; g0 per wall contact,
    along the wall normal) with zero net force on every grain. Axis by axis the normal equations
    are a graph Laplacian (+ wall terms), solved by conjugate gradients to 1e-12 relative."""
    f = f0.copy()
    g = g0.copy()
    i, j = pairs[:, 0], pairs[:, 1]
    m = len(pairs)
    for a in range(3):
        w = wall_axis == a
        rows = np.concatenate([i, j, wall_grain[w]])
        cols = np.concatenate([np.arange(m), np.arange(m), m + np.flatnonzero(w)])
        vals = np.concatenate([np.ones(m), -np.ones(m), wall_sign[w].astype(float)])
        B = sparse.csr_matrix((vals, (rows, cols)), shape=(n, m + len(g0)))
        x0 = np.concatenate([f0[:, a], np.where(w, g0, 0.0)])
        rhs = B @ x0
        A = (B @ B.T).tocsr()
        diag = A.diagonal().copy()
        iso = diag == 0  # grains without contacts: rhs 0 there, keep the matrix regular
        A = (A + sparse.diags(iso.astype(float))).tocsr()
        diag[iso] = 1.0
        scale = np.abs(rhs).max() or 1.0
        y, info = _pcg(A.indptr.astype(np.int64), A.indices.astype(np.int64), A.data, diag,
                       rhs / scale, 1e-12, 20 * n + 100)
        if info < 0:
            raise RuntimeError(f"force balance: conjugate gradients did not converge ({info})")
        x = x0 - B.T @ (y * scale)
        f[:, a] = x[:m]
        g[w] = x[m:][w]
    return f, g


def _contact_radius(x, r, z_mean):
    """The radius at which the z_mean n / 2 closest pairs of centres x touch: half the distance
    between the m-th and the (m+1)-th pair distances."""
    n = len(x)
    m = int(round(z_mean * n / 2))
    cand = cKDTree(x).query_pairs(2.2 * r, output_type="ndarray")
    dist = np.linalg.norm(x[cand[:, 1]] - x[cand[:, 0]], axis=1)
    if len(cand) <= m:
        raise InvalidInputError(f"z_mean={z_mean} asks for {m} contacts but only {len(cand)} pairs "
                                "are within 2.2 r: lower z_mean or raise phi")
    part = np.argpartition(dist, m)
    d_m, d_next = np.sort(dist[part[:m]])[-1], dist[part[m]]
    return 0.25 * (d_m + d_next)


def _wall_contacts(x, lo, hi, rc):
    """Grains whose centre lies closer to a wall than rc: (grain, wall index 2 axis + is_hi,
    axis, sign of the wall's push along it, overlap), sorted by grain and wall."""
    gap = np.concatenate([x - lo, hi - x], axis=1)  # columns xlo ylo zlo xhi yhi zhi
    wg, wc = np.nonzero(gap < rc)
    axis = wc % 3
    is_hi = wc >= 3
    wall_index = 2 * axis + is_hi
    sign = np.where(is_hi, -1, 1)
    wdelta = rc - gap[wg, wc]
    o = np.lexsort((wall_index, wg))
    return wg[o], wall_index[o], axis[o], sign[o], wdelta[o]


def _imbalance(n, pairs, f_on_i, fn_scalar, wg, wall_force):
    """The largest net force on a grain over the mean contact force (None without forces)."""
    net = np.zeros((n, 3))
    for a in range(3):
        net[:, a] = (np.bincount(pairs[:, 0], f_on_i[:, a], n) - np.bincount(pairs[:, 1], f_on_i[:, a], n)
                     + np.bincount(wg, wall_force[:, a], n))
    mean_f = np.abs(fn_scalar).mean() if len(fn_scalar) else 0.0
    return float(np.linalg.norm(net, axis=1).max() / mean_f) if mean_f > 0 else None


def _check_arguments(n, phi, forces, z_mean):
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise InvalidInputError(f"n must be an int >= 2, got {n!r}")
    if not 0.3 < phi <= 0.62:
        raise InvalidInputError(f"phi must lie in (0.3, 0.62] (dense but below random close "
                                f"packing for this cheap algorithm), got {phi!r}")
    if forces not in ("balanced", "hertz", "zero"):
        raise InvalidInputError(f"forces must be 'balanced', 'hertz' or 'zero', got {forces!r}")
    if not 0 < z_mean < 12:
        raise InvalidInputError(f"z_mean must lie in (0, 12), got {z_mean!r}")


def _contact_forces(forces, n, pairs, nrm, fn0, wg, axis, sign, gw0):
    """(force on grain i of each pair, wall force magnitudes): zero, the Hertz-like overlap
    forces, or those balanced by least squares (``_balance``)."""
    f_on_i = -fn0[:, None] * nrm  # repulsive: grain i pushed away from j
    if forces == "zero":
        return np.zeros_like(f_on_i), np.zeros_like(gw0)
    if forces == "hertz":
        return f_on_i, gw0
    return _balance(n, pairs, nrm, f_on_i, wg, axis, sign, gw0)


def synthetic_packing(n: int = 2000, phi: float = 0.58, *, radius: float = 0.5, z_mean: float = 4.5,
                      forces: str = "balanced", force_scale: float = 1.0, seed=0,
                      grow_sweeps: int = 80, relax_sweeps: int | None = None,
                      overlap_tol: float = 1e-3) -> Packing:
    """A dense random packing of ``n`` equal spheres in a walled cube (see the module docstring).

    ``phi``: packing fraction of the grown radius ``radius`` in the box (0.3 < phi <= 0.62; at
    0.58 and the default sweeps the deepest remaining overlap is ~1e-3 d). ``z_mean``: grain-grain
    contacts per grain. ``forces``: "balanced", "hertz" or "zero". ``meta`` records the
    parameters, sweeps done, deepest overlap before contacts were set, force imbalance and the
    tensile fraction.
    """
    _check_arguments(n, phi, forces, z_mean)
    if relax_sweeps is None:  # cheap for small n, where convergence is slower
        relax_sweeps = int(max(120, min(1000, 2e7 // n)))
    rng = np.random.default_rng(seed)
    r = float(radius)
    side = (n * 4.0 / 3.0 * np.pi * r**3 / phi) ** (1.0 / 3.0)
    lo, hi = np.zeros(3), np.full(3, side)
    x = rng.uniform(r, side - r, (n, 3))
    r0 = r * (min(0.3, phi) / phi) ** (1.0 / 3.0)
    x, sweeps, worst = _relax(x, r, lo, hi, r0, grow_sweeps, relax_sweeps, overlap_tol)
    x = x[rng.permutation(n)]  # ids in random spatial order, like a LIGGGHTS dump sorted by id

    rc = _contact_radius(x, r, z_mean)
    radii = np.full(n, rc)
    pairs = overlapping_pairs(x, radii)
    bvec = x[pairs[:, 1]] - x[pairs[:, 0]]
    blen = np.linalg.norm(bvec, axis=1)
    nrm = bvec / blen[:, None]  # from grain i to grain j
    delta = 2 * rc - blen

    wg, wall_index, axis, sign, wdelta = _wall_contacts(x, lo, hi, rc)

    fn0 = np.maximum(delta, 0.0) ** 1.5
    gw0 = np.maximum(wdelta, 0.0) ** 1.5
    scale = force_scale / fn0.mean() if fn0.size and fn0.mean() > 0 else force_scale
    fn0, gw0 = fn0 * scale, gw0 * scale
    f_on_i, gw = _contact_forces(forces, n, pairs, nrm, fn0, wg, axis, sign, gw0)
    imbalance = None
    wall_force = np.zeros((len(wg), 3))
    wall_force[np.arange(len(wg)), axis] = sign * gw
    fn_scalar = -np.einsum("ij,ij->i", f_on_i, nrm)  # > 0 compressive
    force_normal = -fn_scalar[:, None] * nrm
    if forces != "zero":
        imbalance = _imbalance(n, pairs, f_on_i, fn_scalar, wg, wall_force)
    ids = np.arange(1, n + 1)
    contact_point = x[pairs[:, 0]] + (rc - 0.5 * delta)[:, None] * nrm
    meta = {"source": "dem_reference.synthetic.synthetic_packing",
            "parameters": {"n": n, "phi": phi, "radius": r, "z_mean": z_mean, "forces": forces,
                           "force_scale": force_scale, "seed": seed if isinstance(seed, int) else None,
                           "grow_sweeps": grow_sweeps, "relax_sweeps": relax_sweeps,
                           "overlap_tol": overlap_tol},
            "sweeps": sweeps, "deepest_overlap_over_d_after_relaxation": worst,
            "contact_radius": rc, "phi_contact_radius": n * 4 / 3 * np.pi * rc**3 / side**3,
            "tensile_fraction": float(np.mean(fn_scalar < 0)) if forces == "balanced" else 0.0,
            "max_force_imbalance_over_mean_force": imbalance}
    return Packing(ids=ids, positions=x, radii=radii, pairs=ids[pairs],
                   force=f_on_i, force_normal=force_normal,
                   force_tangential=f_on_i - force_normal, contact_point=contact_point,
                   wall_index=wall_index.astype(np.int64), wall_grain=ids[wg], wall_force=wall_force,
                   box=np.column_stack([lo, hi]), meta=meta)
