"""Contact geometry of one grain: validation of contact normals, tangent bases, random grains.

A grain with z contacts is described by its unit contact normals n_j (grain centre -> contact point),
an array of shape (z, d) with d = 2 or 3.
"""
from __future__ import annotations

import warnings

import numpy as np

from ..errors import ContactGeometryError, InfeasibleContactsError, InvalidInputError

#: Normals whose length differs from 1 by more than this are renormalised with a warning.
UNIT_TOLERANCE = 1e-9
#: Two normals closer than this angle (radians) are duplicates.
DUPLICATE_ANGLE = 1e-8
#: Minimum angle between contacts of equal spheres (steric exclusion).
STERIC_ANGLE = np.pi / 3
#: Largest contact number allowed by steric exclusion (kissing numbers).
STERIC_MAX_Z = {2: 6, 3: 12}


class NormalsWarning(UserWarning):
    """Normals were not unit length and have been renormalised."""


def friction_coefficient(mu) -> float:
    """``mu`` as a float, or InvalidInputError unless it is a finite number >= 0 (0: frictionless)."""
    if isinstance(mu, (bool, np.bool_)):
        raise InvalidInputError(f"mu must be a number >= 0, got {mu!r}")
    try:
        value = float(mu)
    except (TypeError, ValueError):
        raise InvalidInputError(f"mu must be a number >= 0, got {mu!r}") from None
    if not np.isfinite(value) or value < 0:
        raise InvalidInputError(f"mu must be finite and >= 0 (0 = frictionless), got {mu!r}")
    return value


def validate_normals(normals) -> np.ndarray:
    """Return the normals as a float (z, d) array of unit vectors, or raise a typed error.

    Policy for non-unit normals: they are renormalised with a :class:`NormalsWarning` (a DEM
    contact list gives branch vectors, whose lengths are not 1). Zero, NaN/inf and duplicate
    normals, a wrong shape and z <= d raise :class:`ContactGeometryError`.
    """
    try:
        n = np.asarray(normals, dtype=float)
    except (TypeError, ValueError) as exc:      # strings, ragged rows, objects
        raise ContactGeometryError(f"normals must be a (z, d) array of numbers ({exc})") from None
    if n.ndim != 2 or n.shape[1] not in (2, 3):
        raise ContactGeometryError(
            f"normals must have shape (z, d) with d = 2 or 3, got shape {n.shape}; "
            "pass one row per contact")
    z, d = n.shape
    if not np.all(np.isfinite(n)):
        raise ContactGeometryError("normals contain NaN or inf; every contact normal must be finite")
    norm = np.linalg.norm(n, axis=1)
    if np.any(norm < 1e-12):
        bad = np.flatnonzero(norm < 1e-12).tolist()
        raise ContactGeometryError(f"normals {bad} have zero length; a contact needs a direction")
    if z <= d:
        raise ContactGeometryError(
            f"a grain in {d}D needs at least {d + 1} contacts to be held by compressive forces, got z={z}")
    if np.any(np.abs(norm - 1.0) > UNIT_TOLERANCE):
        warnings.warn(f"normals were not unit vectors (lengths {norm.min():.6g}..{norm.max():.6g}); "
                      "they have been normalised", NormalsWarning, stacklevel=3)
    n = n / norm[:, None]
    gap = np.linalg.norm(n[:, None, :] - n[None, :, :], axis=2)   # chord = angle for small angles
    np.fill_diagonal(gap, np.inf)
    i, j = np.unravel_index(np.argmin(gap), gap.shape)
    if gap[i, j] < DUPLICATE_ANGLE:
        raise ContactGeometryError(
            f"normals {i} and {j} coincide (angle < {DUPLICATE_ANGLE:g} rad); merge duplicate contacts")
    return n


def tangent_basis(normals: np.ndarray) -> np.ndarray:
    """Orthonormal tangent bases, shape (z, d, d-1): columns span the plane normal to each n_j.

    In 3D the second column is n x t1, so n x t1 = t2 and n x t2 = -t1.
    """
    z, d = normals.shape
    if d == 2:
        return np.stack([-normals[:, 1], normals[:, 0]], axis=1)[:, :, None]
    axis = np.eye(3)[np.argmin(np.abs(normals), axis=1)]
    t1 = axis - np.sum(axis * normals, axis=1)[:, None] * normals
    t1 /= np.linalg.norm(t1, axis=1)[:, None]
    t2 = np.cross(normals, t1)
    return np.stack([t1, t2], axis=2)


def _as_rng(rng) -> np.random.Generator:
    from ..stats.kgamma import make_rng      # None, a seed >= 0 or a Generator; else a typed error
    return make_rng(rng)


def _uniform_directions(rng, size, d):
    v = rng.standard_normal((size, d))
    return v / np.linalg.norm(v, axis=1)[:, None]


#: Largest z for which whole sets are drawn and rejected (acceptance >~ 1e-3); above, hard-cap MC.
REJECTION_MAX_Z = {2: 5, 3: 7}


def _steric_sets(rng, z, d, cmax, batch=4096, rounds=200):
    """Whole sets of z uniform directions, rejected unless all pairs are >= 60 degrees apart."""
    for _ in range(rounds):
        cand = rng.standard_normal((batch, z, d))
        cand /= np.linalg.norm(cand, axis=2)[:, :, None]
        cos = np.einsum("bid,bjd->bij", cand, cand)
        cos[:, np.arange(z), np.arange(z)] = -1.0
        ok = np.flatnonzero(cos.max(axis=(1, 2)) <= cmax)
        if ok.size:
            return cand[ok[0]]
    return None


def _dense_start(z, d, rng):
    """A steric configuration of z normals for large z: a random subset of a kissing configuration."""
    if d == 2:
        ang = np.arange(6) * (np.pi / 3)
        base = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    else:
        g = (1 + 5 ** 0.5) / 2
        base = np.array([[0, s1, s2 * g] for s1 in (-1, 1) for s2 in (-1, 1)]
                        + [[s1, s2 * g, 0] for s1 in (-1, 1) for s2 in (-1, 1)]
                        + [[s2 * g, 0, s1] for s1 in (-1, 1) for s2 in (-1, 1)], dtype=float)
        base /= np.linalg.norm(base, axis=1)[:, None]
    q, _ = np.linalg.qr(rng.standard_normal((d, d)))
    return base[rng.choice(len(base), z, replace=False)] @ q.T


def _relax(n, rng, sweeps, cmax):
    """Hard-cap Monte Carlo on the sphere: local moves that keep every pair >= 60 degrees apart.

    It leaves the uniform-with-exclusion law invariant, so it decorrelates a dense start.
    """
    z, d = n.shape
    step = 0.3
    for _ in range(sweeps):
        for j in range(z):
            trial = n[j] + step * rng.standard_normal(d)
            trial /= np.linalg.norm(trial)
            others = np.delete(n, j, axis=0)
            if np.all(others @ trial <= cmax):
                n[j] = trial
    return n


def holds_grain(normals, mu=0.0) -> float:
    """t* of the interior-point problem: > 0 iff the contacts can hold the grain (see feasibility)."""
    from .feasibility import interior_point
    try:
        return interior_point(normals, mu).t_star
    except InfeasibleContactsError as err:
        return err.t_star if err.t_star is not None else 0.0


def random_grain(z: int, d: int = 3, *, steric: bool = True, mu: float = 0.0, rng=None,
                 max_tries: int = 10000) -> np.ndarray:
    """Random contact normals of a grain that its contacts can hold, shape (z, d).

    Normals are uniform on the sphere (circle), conditioned on steric exclusion of equal spheres
    (all pairs at least 60 degrees apart) when ``steric``, and on the existence of a strictly
    compressive force balance (with friction coefficient ``mu``). For z <= REJECTION_MAX_Z[d]
    whole sets are drawn and rejected (exact). Above, where rejection is hopeless (z close to the
    kissing number), a random subset of a kissing configuration (hexagon, icosahedron), randomly
    rotated, is decorrelated by 50 sweeps of hard-cap Monte Carlo, whose stationary law is the
    same uniform-with-exclusion law (approximate after finitely many sweeps; in 2D z=6 only the
    rotated hexagon exists).
    """
    rng = _as_rng(rng)
    mu = friction_coefficient(mu)
    if d not in (2, 3):
        raise InvalidInputError(f"d must be 2 or 3, got {d}")
    if int(z) != z or z <= d:
        raise InvalidInputError(f"z must be an integer > d = {d} (a grain needs d+1 contacts), got {z}")
    z = int(z)
    if steric and z > STERIC_MAX_Z[d]:
        raise InvalidInputError(
            f"steric exclusion allows at most {STERIC_MAX_Z[d]} contacts in {d}D, got z={z}; "
            "pass steric=False for non-steric normals")
    cmax = np.cos(STERIC_ANGLE) + 1e-12
    for _ in range(max_tries):
        if not steric:
            n = _uniform_directions(rng, z, d)
        elif z <= REJECTION_MAX_Z[d]:
            n = _steric_sets(rng, z, d, cmax)
        else:
            n = _relax(_dense_start(z, d, rng), rng, 50, cmax)
        if n is not None and holds_grain(n, mu) > 0:
            return n
    raise InfeasibleContactsError(
        f"no random {d}D grain with z={z} that its contacts can hold was found in {max_tries} tries")


def near_degenerate_grain(z: int, d: int = 3, t_star_z: float = 1e-6, *, rng=None) -> np.ndarray:
    """A frictionless grain whose origin lies close to the boundary of the normals' hull.

    Starts from a random steric grain and tilts every normal toward a random direction e,
    n_j(l) = normalise(n_j + l e), with l found by bisection so that the interior-point margin
    t* z equals ``t_star_z`` (within 10 %). A hard case for hit-and-run: the slice is very thin.
    """
    rng = _as_rng(rng)
    if not 0 < t_star_z < 1:
        raise InvalidInputError(f"t_star_z must be in (0, 1), got {t_star_z}")
    base = random_grain(z, d, rng=rng)
    e = _uniform_directions(rng, 1, d)[0]

    def tilt(lam):
        n = base + lam * e
        return n / np.linalg.norm(n, axis=1)[:, None]

    lo, hi = 0.0, 1.0
    while holds_grain(tilt(hi)) > 0:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        tz = holds_grain(tilt(mid)) * z
        if tz <= 0 or tz < t_star_z / 1.1:
            hi = mid
        elif tz > t_star_z * 1.1:
            lo = mid
        else:
            return tilt(mid)
    raise InfeasibleContactsError(f"could not reach t* z = {t_star_z:g} by tilting (last {tz:g})")
