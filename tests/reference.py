"""Independent slow references for the single-grain sampler tests.

Nothing here uses ``ensembles.forces``: the slice {p = 1} of a grain's force cone is rebuilt from
the normals with plain numpy, bounded with scipy's LP solver (HiGHS), and sampled exactly by
rejection from a bounding box in a frame aligned with LP extreme points.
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


class SliceReference:
    """The slice {sum f = 1, balance, cones} in variables (f, tangential vectors t_j in R^d).

    Tangential forces are full d-vectors here with t_j . n_j = 0 as an extra constraint, a
    different parametrisation from the library's tangent-plane coordinates.
    """

    def __init__(self, normals, mu=0.0):
        n = np.asarray(normals, float)
        self.n, self.mu = n / np.linalg.norm(n, axis=1)[:, None], mu
        z, d = n.shape
        self.z, self.d = z, d
        if mu == 0:
            eq = np.vstack([self.n.T, np.ones((1, z))])
            self.m = z
        else:
            self.m = z + z * d
            rows = []
            force = np.zeros((d, self.m))
            force[:, :z] = self.n.T
            for j in range(z):
                force[:, z + j * d: z + (j + 1) * d] = np.eye(d)
            rows.append(force)
            torque = np.zeros((3 if d == 3 else 1, self.m))
            for j in range(z):
                nj = self.n[j]
                if d == 3:   # n x t as a matrix acting on t
                    torque[:, z + j * d: z + (j + 1) * d] = np.array(
                        [[0, -nj[2], nj[1]], [nj[2], 0, -nj[0]], [-nj[1], nj[0], 0]])
                else:
                    torque[0, z + j * d: z + (j + 1) * d] = [-nj[1], nj[0]]
            rows.append(torque)
            perp = np.zeros((z, self.m))
            for j in range(z):
                perp[j, z + j * d: z + (j + 1) * d] = self.n[j]
            rows.append(perp)
            sumf = np.zeros((1, self.m))
            sumf[0, :z] = 1
            rows.append(sumf)
            eq = np.vstack(rows)
        self.eq = eq
        self.rhs = np.zeros(len(eq))
        self.rhs[-1] = 1.0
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
        return np.all(np.linalg.norm(t, axis=2) <= self.mu * f, axis=1)

    def sample(self, n, rng, n_dirs=None, batch=200_000, max_batches=2000):
        """n exact uniform samples of the slice (rows: f then t vectors)."""
        q = self.basis.shape[1]
        dirs = rng.standard_normal((n_dirs or 6 * q + 10, self.m)) @ self.basis @ self.basis.T
        ext = np.array([self._extreme(c) for c in np.vstack([dirs, -dirs])])
        centre = ext.mean(axis=0)
        w = (ext - centre) @ self.basis
        _, _, vt = np.linalg.svd(w, full_matrices=False)
        frame = self.basis @ vt.T                    # (m, q), orthonormal, PCA-aligned
        lo = np.array([self._extreme(frame[:, i]) @ frame[:, i] for i in range(q)]) - centre @ frame
        hi = np.array([self._extreme(-frame[:, i]) @ frame[:, i] for i in range(q)]) - centre @ frame
        out, got, tried = [], 0, 0
        for _ in range(max_batches):
            y = lo + (hi - lo) * rng.random((batch, q))
            x = centre + y @ frame.T
            keep = x[self.inside(x)]
            out.append(keep)
            got += len(keep)
            tried += batch
            if got >= n:
                break
        assert got >= n, f"rejection acceptance too low ({got}/{tried})"
        self.acceptance = got / tried
        return np.vstack(out)[:n]

    def ratios(self, x):
        """f_j / p (p = 1 on the slice) and |t_j| / (mu f_j) (None when frictionless)."""
        f = x[:, :self.z]
        if self.mu == 0:
            return f, None
        t = x[:, self.z:].reshape(len(x), self.z, self.d)
        return f, np.linalg.norm(t, axis=2) / (self.mu * f)

    def interval(self, j):
        """Range of f_j on the slice (min, max) from two LPs."""
        c = np.zeros(self.m)
        c[j] = 1.0
        return self._extreme(c)[j], self._extreme(-c)[j]
