"""The contact network of a cluster cut from a packing, as the force network ensemble needs it.

``cluster_contacts`` lists the contacts touching the cluster's grains (grain-grain and wall),
oriented from the cluster grain; ``balance_matrix`` assembles force and torque balance per grain
(sparse), ``moment_rows`` the boundary force moment (fixed-stress boundaries; ``dem_moment`` the DEM's), ``incidence`` the
grains' pressures as sums of normal forces, ``dem_variables`` the DEM's forces in the sampler's
variables (f, tau). Orientation and variables as in ``cluster`` (module docstring).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from dem_reference.cell import minimum_image
from dem_reference.checks import count

from ..errors import InvalidInputError

_WALL_NORMALS = np.array([[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1]], float)


@dataclass
class ClusterContacts:
    """Contacts of a cluster: endpoints (rows into the cluster's grains; -1 = outside or wall)."""

    a: np.ndarray            # (M,) cluster grain index of the first grain
    b: np.ndarray            # (M,) cluster grain index of the second grain, -1 if not in cluster
    normal: np.ndarray       # (M, 3) unit normal from a towards b
    ra: np.ndarray           # (M, 3) contact point - centre of a
    rb: np.ndarray           # (M, 3) contact point - centre of b (zeros when b is outside)
    point: np.ndarray        # (M, 3) contact point
    dem_force: np.ndarray    # (M, 3) DEM force on a
    boundary: np.ndarray     # (M,) bool: b outside the cluster (grain or wall)


def select_shells(packing, seed_grain: int, shells: int) -> np.ndarray:
    """Atom ids of ``seed_grain`` and the grains within ``shells`` contact steps of it."""
    seed_grain, shells = count(seed_grain, "seed_grain", 0), count(shells, "shells", 0)
    if int(seed_grain) not in set(packing.ids.tolist()):
        raise InvalidInputError(f"seed_grain {seed_grain} is not a grain id of this packing")
    return grow_shells(packing, [int(seed_grain)], shells)


def grow_shells(packing, ids, shells: int, within=None) -> np.ndarray:
    """Sorted atom ids of the grains ``ids`` and of every grain within ``shells`` contact steps
    of one of them; with ``within`` (atom ids), the steps go through those grains only (and the
    result keeps only those, besides ``ids``)."""
    shells = count(shells, "shells", 0)
    pairs = np.asarray(packing.pairs)
    if within is not None:
        keep = np.isin(pairs, np.asarray(within)).all(axis=1)
        pairs = pairs[keep]
    have = np.unique(np.asarray(ids, dtype=np.int64))
    frontier = have
    for _ in range(int(shells)):
        touch = np.isin(pairs, frontier).any(axis=1)
        new = np.setdiff1d(pairs[touch].ravel(), have)
        if new.size == 0:
            break
        have = np.union1d(have, new)
        frontier = new
    return have


def select_box(packing, box) -> np.ndarray:
    """Atom ids of the grains whose centres lie in ``box`` = ((x0, y0, z0), (x1, y1, z1)).

    The packing's interior (centres at least 3 mean diameters from every wall, as in
    ``dem_reference.analysis``) is ``packing.box.T + [[3 d], [-3 d]]`` with d = 2 mean(radii)."""
    try:
        box = np.asarray(box, float)
    except (TypeError, ValueError):
        box = np.full(0, np.nan)           # ragged or not numbers: refused below
    if box.shape != (2, 3) or not np.all(np.isfinite(box)) or np.any(box[1] <= box[0]):
        shown = box.tolist() if box.size else "not two rows of three numbers"
        raise InvalidInputError(f"box must be ((x0, y0, z0), (x1, y1, z1)) with x0 < x1, y0 < y1, "
                                f"z0 < z1, got {shown}")
    pos = np.asarray(packing.positions, float)
    inside = np.all((pos >= box[0]) & (pos <= box[1]), axis=1)
    if not inside.any():
        raise InvalidInputError(f"no grain centre lies in the box {box.tolist()} (the packing's "
                                f"walls: {np.asarray(packing.box, float).tolist()})")
    return np.asarray(packing.ids)[inside]


def _periodic_cell(packing):
    """(box, periodic, tilt) of a packing with periodic axes, or None when no axis is periodic
    (a packing without ``periodic`` has none): what ``dem_reference.cell.minimum_image`` takes."""
    periodic = np.asarray(getattr(packing, "periodic", np.zeros(3, bool)), bool)
    if not periodic.any():
        return None
    return np.asarray(packing.box, float), periodic, getattr(packing, "tilt", None)


def _periodic_arms(centre, cp, branch, cell):
    """(normal, arm to the contact point from the grain at ``centre``, arm from the other grain)
    of a contact whose minimum-image ``branch`` vector runs from the grain at ``centre`` to the
    other: the contact point is taken at its image nearest the first grain, so both arms are
    short whichever image the dump wrote it at."""
    arm = minimum_image((cp - centre)[None, :], *cell)[0]
    return branch / np.linalg.norm(branch), arm, arm - branch


def _image_offsets(n_grains, a, b, jump):
    """Per cluster grain, the box-length shift that puts it at the image joined to its cluster
    neighbours (grain b of contact c sits at ``jump[c]`` from where grain a's image sees it),
    found by walking each connected part from its first grain. A part that wraps around a
    periodic axis has no single image: its grains keep the one reached first."""
    offset = np.full((n_grains, 3), np.nan)
    neighbours = [[] for _ in range(n_grains)]
    for c in np.flatnonzero(b >= 0):
        neighbours[a[c]].append((b[c], jump[c]))
        neighbours[b[c]].append((a[c], -jump[c]))
    for start in range(n_grains):
        if not np.isnan(offset[start, 0]):
            continue
        offset[start], stack = 0.0, [start]
        while stack:
            k = stack.pop()
            for m, step in neighbours[k]:
                if np.isnan(offset[m, 0]):
                    offset[m] = offset[k] + step
                    stack.append(m)
    return offset


def _grain_contacts(packing, index, image):
    """Lists (a, b, normal, ra, rb, point, force, jump) of the grain-grain contacts touching the
    cluster (``index``: atom id -> cluster row), oriented from the cluster grain; ``jump`` is
    the periodic shift between b's stored position and its image beside a (zeros without
    ``image``, the periodic cell)."""
    pos = packing.positions
    out = [[] for _ in range(8)]
    prow = (packing.rows(packing.pairs.ravel()).reshape(-1, 2) if packing.n_contacts
            else np.zeros((0, 2), int))
    branch = packing.branch_vectors if image is not None else None
    for c, (i, j) in enumerate(packing.pairs):
        ka, kb = index.get(int(i), -1), index.get(int(j), -1)
        if ka < 0 and kb < 0:
            continue
        ri, rj = prow[c]
        f_on_i, sign = packing.force[c], 1.0
        if ka < 0:                          # orient from the cluster grain
            ka, kb, ri, rj, f_on_i, sign = kb, -1, rj, ri, -f_on_i, -1.0
        cp, jump = packing.contact_point[c], np.zeros(3)
        if image is None:
            n = pos[rj] - pos[ri]
            n /= np.linalg.norm(n)
            arm_a, arm_b = cp - pos[ri], cp - pos[rj]
        else:                               # across periodic boundaries: minimum images
            n, arm_a, arm_b = _periodic_arms(pos[ri], cp, sign * branch[c], image)
            cp, jump = pos[ri] + arm_a, pos[ri] + sign * branch[c] - pos[rj]
        arm_b = arm_b if kb >= 0 else np.zeros(3)
        for lst, v in zip(out, (ka, kb, n, arm_a, arm_b, cp, f_on_i, jump)):
            lst.append(v)
    return out


def cluster_contacts(packing, grain_ids) -> tuple[np.ndarray, ClusterContacts]:
    """Cluster grain rows and the contacts touching them (grain-grain and wall). Along the
    periodic axes of a periodic packing (``packing.periodic``) normals and arms are minimum
    images, and the contact points lie beside the cluster's grains unwrapped into one image
    (``_image_offsets``), so boundary moments see the cluster in one piece."""
    grain_ids = np.unique(np.asarray(grain_ids))
    if grain_ids.size == 0:
        raise InvalidInputError("the cluster has no grains")
    rows = packing.rows(grain_ids)       # refuses masks, fractional ids and ids not in the packing
    grain_ids = packing.ids[rows].astype(np.int64)
    index = {int(g): k for k, g in enumerate(grain_ids)}
    pos, rad = packing.positions, packing.radii
    image = _periodic_cell(packing)
    a, b, normal, ra, rb, point, force, jump = _grain_contacts(packing, index, image)
    for w, g, f in zip(packing.wall_index, packing.wall_grain, packing.wall_force):
        k = index.get(int(g), -1)
        if k < 0:
            continue
        r = rows[k]
        n = _WALL_NORMALS[int(w)]
        a.append(k)
        b.append(-1)
        normal.append(n)
        ra.append(rad[r] * n)
        rb.append(np.zeros(3))
        point.append(pos[r] + rad[r] * n)
        force.append(f)
        jump.append(np.zeros(3))
    if not a:
        raise InvalidInputError("the cluster's grains have no contacts")
    a, b, point = np.array(a), np.array(b), np.array(point)
    if image is not None:
        point = point + _image_offsets(len(rows), a, b, np.array(jump))[a]
    return rows, ClusterContacts(a, b, np.array(normal), np.array(ra), np.array(rb), point,
                                 np.array(force), b < 0)


def balance_matrix(cc: ClusterContacts, n_grains: int, mu: float, tang):
    """Sparse rows of force (3 per grain) and, with friction, torque (3 per grain) balance."""
    M = len(cc.a)
    frictional = mu > 0
    m = M * (3 if frictional else 1)
    rows, cols, vals = [], [], []

    def add(grain, sign, vec_f, mats_t, rvec):
        ok = grain >= 0
        g, cidx = grain[ok], np.flatnonzero(ok)
        for ax in range(3):                 # force rows: sign * (-f n + T tau)
            rows.append(6 * g + ax)
            cols.append(cidx)
            vals.append(-sign[ok] * vec_f[ok, ax])
            if frictional:
                for k in range(2):
                    rows.append(6 * g + ax)
                    cols.append(M + 2 * cidx + k)
                    vals.append(sign[ok] * mats_t[ok, ax, k])
        # torque rows: r x F; r x (-f n) and r x (T tau)
        rxn = np.cross(rvec[ok], vec_f[ok])
        for ax in range(3):
            rows.append(6 * g + 3 + ax)
            cols.append(cidx)
            vals.append(-sign[ok] * rxn[:, ax])
        if frictional:
            for k in range(2):
                rxt = np.cross(rvec[ok], mats_t[ok, :, k])
                for ax in range(3):
                    rows.append(6 * g + 3 + ax)
                    cols.append(M + 2 * cidx + k)
                    vals.append(sign[ok] * rxt[:, ax])

    ones = np.ones(M)
    add(cc.a, ones, cc.normal, tang, cc.ra)
    add(cc.b, -ones, cc.normal, tang, cc.rb)
    a = sparse.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(6 * n_grains, m)).tocsr()
    if not frictional:   # central forces on spheres: torque rows vanish identically
        a = a[np.sort(np.concatenate([6 * np.arange(n_grains) + k for k in range(3)]))]
    return a


def dem_variables(cc: ClusterContacts, tang, mu):
    """DEM forces in the variables (f, tau): f = -F . n, tau = T^T F."""
    f = -np.sum(cc.dem_force * cc.normal, axis=1)
    if mu == 0:
        return f
    tau = np.einsum("cak,ca->ck", tang, cc.dem_force)
    return np.concatenate([f, tau.ravel()])


def dem_cone_excess(cc: ClusterContacts, mu: float) -> np.ndarray:
    """Per contact, how far the DEM's force lies outside the model's cone, relative to the mean
    DEM force: max(0, -f, |t| - mu f) / mean |F| (f the normal, t the tangential part). Zero
    inside the cone; at mu = 0 every DEM tangential force counts as outside."""
    f = -np.sum(cc.dem_force * cc.normal, axis=1)
    t = np.linalg.norm(cc.dem_force + f[:, None] * cc.normal, axis=1)
    scale = max(float(np.mean(np.linalg.norm(cc.dem_force, axis=1))), 1e-300)
    return np.maximum(0.0, np.maximum(-f, t - mu * f)) / scale


#: The symmetric pairs (a, b), a <= b, of the boundary moment's components.
_SYM = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]


def moment_rows(cc, tang, mu):
    """Rows of the boundary force moment's symmetric part, (M_ab + M_ba) / 2 for (a, b) in
    ``_SYM`` with M = sum_c F_c (x) (x_c - x0) (F_c on the cluster grain, x_c the contact point,
    x0 = ``moment_origin``), in the variables (6 rows). Its antisymmetric part is the boundary
    forces' net torque, zero for every balanced network (frictional; frictionless up to the
    contact point's offset from the line of centres), so fixing it would add dependent or
    inconsistent rows. For a balanced network (sum_c F_c = 0) M does not depend on x0; the
    DEM's (``dem_moment``) does, by its small net force, so x0 is the boundary contacts' mean:
    then that error is of the cluster's size, not of the distance to the coordinates' origin."""
    M = len(cc.a)
    m = M * (3 if mu > 0 else 1)
    rows, cols, vals = [], [], []
    bnd = np.flatnonzero(cc.boundary)
    x = cc.point[bnd] - moment_origin(cc)
    for r, (ai, bi) in enumerate(_SYM):
        rows.append(np.full(bnd.size, r))
        cols.append(bnd)
        vals.append(-0.5 * (cc.normal[bnd, ai] * x[:, bi] + cc.normal[bnd, bi] * x[:, ai]))
        if mu > 0:
            for k in range(2):
                rows.append(np.full(bnd.size, r))
                cols.append(M + 2 * bnd + k)
                vals.append(0.5 * (tang[bnd, ai, k] * x[:, bi] + tang[bnd, bi, k] * x[:, ai]))
    return sparse.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(len(_SYM), m)).tocsr()


def moment_origin(cc) -> np.ndarray:
    """The point moments are taken about: the mean of the boundary contact points."""
    return cc.point[cc.boundary].mean(axis=0) if cc.boundary.any() else np.zeros(3)


def dem_moment(cc) -> np.ndarray:
    """The DEM's boundary force moment's symmetric part in ``moment_rows``' order, from the
    DEM's whole forces (their tangential parts too, also when the model is frictionless)."""
    F, x = cc.dem_force[cc.boundary], cc.point[cc.boundary] - moment_origin(cc)
    return np.array([0.5 * np.sum(F[:, a] * x[:, b] + F[:, b] * x[:, a]) for a, b in _SYM])


def incidence(cc, keep_c, n_grains):
    """Sparse (grains x kept contacts) matrix: p_i = incidence @ f."""
    idx = np.flatnonzero(keep_c)
    a, b = cc.a[keep_c], cc.b[keep_c]
    k = np.arange(len(idx))
    inner = b >= 0
    rows = np.concatenate([a, b[inner]])
    cols = np.concatenate([k, k[inner]])
    return sparse.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_grains, len(idx)))
