"""The linear structure of the force cone of one grain.

Variables x = (f_1..f_z, tau_1..tau_z): normal force magnitudes, then (when mu > 0) the tangential
forces in tangent-plane coordinates, t_j = T_j tau_j with T_j an orthonormal basis of the plane
normal to n_j (so |t_j| = |tau_j|). Force balance sum_j f_j n_j + T_j tau_j = 0 and, with friction,
torque balance sum_j n_j x T_j tau_j = 0 are the rows of ``A`` (A x = 0). The cone is
{A x = 0, f_j >= 0 (mu = 0) or |tau_j| <= mu f_j (mu > 0)}, the pressure is p = c . x with
c = (1, .., 1, 0, .., 0), and the slice is the cone's section {p = 1}. A cluster of grains
(``cluster``) has the same layout with one variable set per contact, pressure weights c = number
of cluster grains touching the contact, and, with prescribed boundary forces, an affine set
{A x = b} (``anchor``: a particular solution) instead of a cone.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SamplerError
from .geometry import tangent_basis
from ..kernels.cone import tangential_vectors


def _null_space(a: np.ndarray, m: int, rtol: float = 1e-10) -> np.ndarray:
    if a.shape[0] == 0:
        return np.eye(m)
    _, s, vt = np.linalg.svd(a)
    rank = int(np.sum(s > rtol * s[0]))
    return vt[rank:].T.copy()


@dataclass(frozen=True)
class ForceCone:
    normals: np.ndarray      # (z, d) unit normals
    mu: float
    tangents: np.ndarray     # (z, d, d-1) tangent bases, empty use when mu = 0
    A: np.ndarray            # (r, m) balance rows (scipy.sparse for a sparse cluster)
    c: np.ndarray            # (m,) pressure vector
    null: np.ndarray | None  # (m, k) orthonormal basis of {A x = 0}; None: sparse (see n_dof)
    slice_null: np.ndarray | None   # (m, k-1) orthonormal basis of {A x = 0, c . x = 0}
    anchor: np.ndarray | None = None   # affine sets {A x = A anchor}: a particular solution
    single: bool = True      # one grain (A = force and torque rows of one grain's contacts)
    n_dof: int | None = None  # dimension of {A x = 0} when there is no dense basis

    @property
    def sparse(self) -> bool:
        """No dense null-space basis (large clusters: ``null_projector`` instead)."""
        return self.null is None

    @property
    def affine(self) -> bool:
        return self.anchor is not None

    @property
    def z(self) -> int:
        return self.normals.shape[0]

    @property
    def d(self) -> int:
        return self.normals.shape[1]

    @property
    def m(self) -> int:
        return self.A.shape[1]

    @property
    def dof(self) -> int:
        return self.null.shape[1] if self.null is not None else int(self.n_dof)

    @property
    def frictional(self) -> bool:
        return self.mu > 0

    def split(self, x: np.ndarray):
        """Normal magnitudes (..., z) and tangential vectors (..., z, d) (None if frictionless)."""
        z, d = self.normals.shape
        f = x[..., :z]
        if not self.frictional:
            return f, None
        flat = np.ascontiguousarray(x.reshape(-1, x.shape[-1]))
        t = np.empty((flat.shape[0], z, d))
        tangential_vectors(flat, z, np.ascontiguousarray(self.tangents), t)   # t_j = T_j tau_j
        return f, t.reshape(x.shape[:-1] + (z, d))


def build_cone(normals: np.ndarray, mu: float) -> ForceCone:
    """Balance matrix, pressure vector and null-space bases for unit ``normals`` and friction ``mu``."""
    z, d = normals.shape
    tang = tangent_basis(normals)
    if mu > 0:
        m = z * d
        a_force = np.zeros((d, m))
        a_force[:, :z] = normals.T
        for j in range(z):
            a_force[:, z + j * (d - 1): z + (j + 1) * (d - 1)] = tang[j]
        if d == 3:
            # n x t1 = t2 and n x t2 = -t1 (tangent_basis convention)
            a_torque = np.zeros((3, m))
            for j in range(z):
                a_torque[:, z + 2 * j] = tang[j][:, 1]
                a_torque[:, z + 2 * j + 1] = -tang[j][:, 0]
        else:
            a_torque = np.zeros((1, m))
            a_torque[0, z:] = 1.0   # n x t for t = tau (-n_y, n_x) is tau
        a = np.vstack([a_force, a_torque])
    else:
        m = z
        a = normals.T.copy()
    c = np.zeros(m)
    c[:z] = 1.0
    null = _null_space(a, m)
    slice_null = _null_space(np.vstack([a, c]), m)
    return ForceCone(normals, float(mu), tang, a, c, null, slice_null)


def to_force_units(stored, cone, dof, alpha, ss, total_pressure, sampler):
    """Chain points (units alpha = 1) in place to force units: on a cone the chain ran on the slice
    {p = 1}, so each point is scaled by p ~ Gamma(dof) drawn exactly (child of the SeedSequence
    ``ss``) or by ``total_pressure``; then / alpha. Non-finite forces raise SamplerError naming
    ``sampler``."""
    if not cone.affine:
        p = (np.random.default_rng(ss.spawn(1)[0]).gamma(dof, 1.0, size=len(stored))
             if total_pressure is None else np.full(len(stored), total_pressure * alpha))
        stored *= p[:, None]
    if not np.all(np.isfinite(stored)):
        raise SamplerError(f"the {sampler} produced non-finite forces")
    stored /= alpha
    return stored
