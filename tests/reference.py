"""Independent slow references for the force-ensemble sampler tests.

Nothing here uses ``ensembles.forces``: the constraint sets are rebuilt from the geometry with
plain numpy (a grain's slice {p = 1} from its normals; a cluster's affine set from the packing's
pairs, centres, contact points and forces), bounded with scipy's LP solver (HiGHS), and sampled
exactly by rejection from a bounding box in a frame aligned with LP extreme points; an
exponential density exp(-tilt . x) (prescribed boundaries: exp(-alpha P)) by a second rejection.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import null_space
from scipy.optimize import linprog


def _tangents(n):
    if n.shape[1] == 2:
        return np.stack([-n[:, 1], n[:, 0]], axis=1)[:, :, None]
    out = []
    for v in n:
        a = np.eye(3)[np.argmin(np.abs(v))]
        t1 = a - (a @ v) * v
        t1 /= np.linalg.norm(t1)
        out.append(np.stack([t1, np.cross(v, t1)], axis=1))
    return np.array(out)


def _cross_matrix(v):
    """The matrix of w -> v x w."""
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


class ConeSetReference:
    """{eq x = rhs, f_j >= 0, |t_j| <= mu f_j} in variables (f, tangential vectors t_j in R^d),
    with density exp(-tilt . x) (uniform when tilt is None). With friction the rows t_j . n_j = 0
    are added here. Exact samples by rejection (``sample``)."""

    def __init__(self, normals, mu, eq, rhs, tilt=None):
        n = np.asarray(normals, float)
        self.n, self.mu = n / np.linalg.norm(n, axis=1)[:, None], float(mu)
        z, d = n.shape
        self.z, self.d = z, d
        self.m = z if mu == 0 else z + z * d
        eq = np.asarray(eq, float).reshape(-1, self.m)
        rhs = np.asarray(rhs, float)
        if mu > 0:
            perp = np.zeros((z, self.m))
            for j in range(z):
                perp[j, z + j * d: z + (j + 1) * d] = self.n[j]
            eq, rhs = np.vstack([eq, perp]), np.concatenate([rhs, np.zeros(z)])
        self.eq, self.rhs = eq, rhs
        self.tilt = None if tilt is None else np.asarray(tilt, float)
        # outer polytope for LPs: f >= 0 and |t_ja| <= mu f_j componentwise
        ub = []
        if mu > 0:
            for j in range(z):
                for a in range(d):
                    for s in (1, -1):
                        row = np.zeros(self.m)
                        row[z + j * d + a] = s
                        row[j] = -mu
                        ub.append(row)
        self.a_ub = np.array(ub) if ub else None
        self.bounds = [(0, None)] * z + [(None, None)] * (self.m - z)
        self.x0 = self._extreme(np.zeros(self.m))
        self.basis = null_space(eq)

    def _extreme(self, c):
        res = linprog(c, A_ub=self.a_ub, b_ub=None if self.a_ub is None else np.zeros(len(self.a_ub)),
                      A_eq=self.eq, b_eq=self.rhs, bounds=self.bounds, method="highs")
        assert res.status == 0, res.message
        return res.x

    def inside(self, x):
        f = x[:, :self.z]
        if self.mu == 0:
            return np.all(f >= 0, axis=1)
        t = x[:, self.z:].reshape(len(x), self.z, self.d)
        return np.all(f >= 0, axis=1) & np.all(np.linalg.norm(t, axis=2) <= self.mu * f, axis=1)

    def sample(self, n, rng, n_dirs=None, batch=200_000, max_batches=2000):
        """n exact samples (rows: f then t vectors): uniform in an LP-bounded box, kept inside
        the cones, then (with a tilt) kept with probability exp(-tilt . (x - x_min))."""
        q = self.basis.shape[1]
        dirs = rng.standard_normal((n_dirs or 6 * q + 10, self.m)) @ self.basis @ self.basis.T
        ext = np.array([self._extreme(c) for c in np.vstack([dirs, -dirs])])
        centre = ext.mean(axis=0)
        w = (ext - centre) @ self.basis
        _, _, vt = np.linalg.svd(w, full_matrices=False)
        frame = self.basis @ vt.T                    # (m, q), orthonormal, PCA-aligned
        lo = np.array([self._extreme(frame[:, i]) @ frame[:, i] for i in range(q)]) - centre @ frame
        hi = np.array([self._extreme(-frame[:, i]) @ frame[:, i] for i in range(q)]) - centre @ frame
        low = None if self.tilt is None else self.tilt @ self._extreme(self.tilt)  # <= min on the set
        out, got, tried = [], 0, 0
        for _ in range(max_batches):
            y = lo + (hi - lo) * rng.random((batch, q))
            x = centre + y @ frame.T
            keep = x[self.inside(x)]
            if low is not None:
                keep = keep[rng.random(len(keep)) < np.exp(-(keep @ self.tilt - low))]
            out.append(keep)
            got += len(keep)
            tried += batch
            if got >= n:
                break
        assert got >= n, f"rejection acceptance too low ({got}/{tried})"
        self.acceptance = got / tried
        return np.vstack(out)[:n]

    def split(self, x):
        """Normal forces (n, z) and tangential vectors (n, z, d) (None when frictionless)."""
        f = x[:, :self.z]
        return f, None if self.mu == 0 else x[:, self.z:].reshape(len(x), self.z, self.d)

    def interval(self, j):
        """Range of f_j on the set (min, max) from two LPs."""
        c = np.zeros(self.m)
        c[j] = 1.0
        return self._extreme(c)[j], self._extreme(-c)[j]


class SliceReference(ConeSetReference):
    """A single grain's slice {sum f = 1, balance, cones} in variables (f, tangential vectors t_j
    in R^d).

    Tangential forces are full d-vectors here with t_j . n_j = 0 as an extra constraint, a
    different parametrisation from the library's tangent-plane coordinates.
    """

    def __init__(self, normals, mu=0.0):
        n = np.asarray(normals, float)
        n = n / np.linalg.norm(n, axis=1)[:, None]
        z, d = n.shape
        if mu == 0:
            eq = np.vstack([n.T, np.ones((1, z))])
        else:
            m = z + z * d
            force = np.zeros((d, m))
            force[:, :z] = n.T
            torque = np.zeros((3 if d == 3 else 1, m))
            for j in range(z):
                force[:, z + j * d: z + (j + 1) * d] = np.eye(d)
                if d == 3:   # n x t as a matrix acting on t
                    torque[:, z + j * d: z + (j + 1) * d] = _cross_matrix(n[j])
                else:
                    torque[0, z + j * d: z + (j + 1) * d] = [-n[j, 1], n[j, 0]]
            sumf = np.zeros((1, m))
            sumf[0, :z] = 1
            eq = np.vstack([force, torque, sumf])
        rhs = np.zeros(len(eq))
        rhs[-1] = 1.0
        super().__init__(n, mu, eq, rhs)
        # the slice row last
        order = np.r_[np.arange(len(eq) - 1), len(eq) + np.arange(len(self.eq) - len(eq)), len(eq) - 1]
        self.eq, self.rhs = self.eq[order], self.rhs[order]

    def ratios(self, x):
        """f_j / p (p = 1 on the slice) and |t_j| / (mu f_j) (None when frictionless)."""
        f, t = self.split(x)
        if t is None:
            return f, None
        return f, np.linalg.norm(t, axis=2) / (self.mu * f)


class ClusterReference(ConeSetReference):
    """A cluster's force networks with prescribed boundaries, from the packing alone.

    Contacts: the packing's pairs touching a cluster grain, in the packing's order; pair (i, j)
    has n from i's centre to j's and the force on i is packing.force[c] = -f n + t (on j its
    opposite). Rows: force and (mu > 0) torque balance of every cluster grain about its centre,
    torque arms to the packing's contact points; ``boundary='stress'``: the symmetric part of
    sum over boundary contacts of F (x) x_c equal to the packing's; ``'fixed'``: every boundary
    contact's f and t equal to the packing's; ``'free'``: free boundary contacts, the slice
    {P = 1} with the uniform law (that of the shares f_c / P, p_i / P of the canonical ensemble).
    Density exp(-alpha P) otherwise, P = sum of the grains' pressures (a contact between two
    cluster grains counts twice).
    """

    def __init__(self, packing, grains, mu, boundary, alpha):
        pos = np.asarray(packing.positions, float)
        row = {int(g): k for k, g in enumerate(packing.ids)}
        inside = {row[int(g)] for g in grains}
        pairs = np.array([[row[int(i)], row[int(j)]] for i, j in packing.pairs])
        touch = [c for c, (i, j) in enumerate(pairs) if i in inside or j in inside]
        self.pairs = np.asarray(touch)
        pr = pairs[touch]
        n = pos[pr[:, 1]] - pos[pr[:, 0]]
        n /= np.linalg.norm(n, axis=1)[:, None]
        point = np.asarray(packing.contact_point, float)[touch]
        force = np.asarray(packing.force, float)[touch]
        z, d = len(touch), 3
        m = z if mu == 0 else z + z * d
        on = np.array([[i in inside, j in inside] for i, j in pr])
        self.boundary = ~on.all(axis=1)
        grain_rows = sorted(inside)
        self.grain_of = {g: k for k, g in enumerate(grain_rows)}
        rows = []
        for g in grain_rows:                    # force and torque on grain g
            fr = np.zeros((3, m))
            tr = np.zeros((3, m))
            for c, (i, j) in enumerate(pr):
                s = 1.0 if i == g else -1.0 if j == g else 0.0
                if s == 0:
                    continue
                arm = _cross_matrix(point[c] - pos[g])
                fr[:, c] = -s * n[c]
                tr[:, c] = -s * arm @ n[c]
                if mu > 0:
                    fr[:, z + 3 * c: z + 3 * c + 3] = s * np.eye(3)
                    tr[:, z + 3 * c: z + 3 * c + 3] = s * arm
            rows += [fr] + ([tr] if mu > 0 else [])
        eq = np.vstack(rows)
        rhs = np.zeros(len(eq))
        f_dem = -np.einsum("ca,ca->c", force, n)
        t_dem = force + f_dem[:, None] * n
        if boundary == "stress":                # symmetric boundary moment, force on the cluster grain
            sym = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]
            mom = np.zeros((6, m))
            target = np.zeros(6)
            for c in np.flatnonzero(self.boundary):
                s = 1.0 if on[c, 0] else -1.0
                for r, (a, b) in enumerate(sym):
                    mom[r, c] = -s * 0.5 * (n[c, a] * point[c, b] + n[c, b] * point[c, a])
                    if mu > 0:
                        mom[r, z + 3 * c + a] += s * 0.5 * point[c, b]
                        mom[r, z + 3 * c + b] += s * 0.5 * point[c, a]
                    target[r] += s * 0.5 * (force[c, a] * point[c, b] + force[c, b] * point[c, a])
            eq, rhs = np.vstack([eq, mom]), np.concatenate([rhs, target])
        elif boundary == "fixed":
            fix, val = [], []
            for c in np.flatnonzero(self.boundary):
                e = np.zeros(m)
                e[c] = 1.0
                fix.append(e)
                val.append(f_dem[c])
                if mu > 0:
                    for a in range(3):
                        e = np.zeros(m)
                        e[z + 3 * c + a] = 1.0
                        fix.append(e)
                        val.append(t_dem[c, a])
            eq, rhs = np.vstack([eq, fix]), np.concatenate([rhs, val])
        elif boundary == "free":                # the slice {P = 1}, uniform: the shares' law
            total = np.zeros((1, m))
            total[0, :z] = on.sum(axis=1)
            eq, rhs = np.vstack([eq, total]), np.concatenate([rhs, [1.0]])
        else:
            raise ValueError(f"boundary must be 'stress', 'fixed' or 'free', got {boundary!r}")
        self.weight = on.sum(axis=1).astype(float)      # cluster grains at each contact
        tilt = None
        if boundary != "free":
            tilt = np.zeros(m)
            tilt[:z] = alpha * self.weight
        super().__init__(n, mu, eq, rhs, tilt)
        self.incidence = np.zeros((len(grain_rows), z))
        for c, (i, j) in enumerate(pr):
            for g in (i, j):
                if g in inside:
                    self.incidence[self.grain_of[g], c] = 1.0

    def pressure(self, x):
        """Total P = sum of the grains' pressures, per sample."""
        return x[:, :self.z] @ self.weight

    def grain_pressures(self, x):
        """(n, grains) pressures p_i, grains in the packing's row order."""
        return x[:, :self.z] @ self.incidence.T
