"""Force network ensemble on a cluster of grains cut from a DEM packing.

A contact is shared by two grains (Newton's third law): one force per contact, equal and opposite
on its two grains, and force and torque balance on every grain of the cluster, with torques from
the grain centre to the contact point (so polydisperse and overlapping grains are right too).
Variables per contact c: the normal force f_c >= 0 and, with friction, the tangential force in the
contact plane, |t_c| <= mu f_c (exact cones) — the single grain's layout, so the same samplers and
kernels serve (``samplers``).

Orientation: contact c joins grain a (in the cluster) and b (cluster grain, outside grain, or a
wall), n_c is the unit vector from a's centre towards b (towards the wall), and the force on a is
F = -f_c n_c + T_c tau_c, on b it is -F.

Boundary contacts (to grains outside the cluster, and walls):
- ``free``: free variables; the feasible set is a cone, total pressure ~ Gamma(dof, 1/alpha).
- ``stress``: free, but their total force moment sum_c F_c (x) x_c (x_c the contact point) fixed
  to the DEM's (its symmetric part: the antisymmetric part is the net torque, zero once the
  grains balance): the cluster feels the packing's stress (an affine set).
- ``fixed``: fixed to their DEM values (those of the balanced network nearest the DEM's; an
  affine set; the boundary forces then enter the grains' pressures as constants).
Canonical weight exp(-alpha sum_i p_i) over the cluster's grains, p_i = sum of normal forces on i.
"""
from __future__ import annotations

import dataclasses
import os
import time

import numpy as np
from scipy import sparse
from scipy.linalg import null_space

from ..errors import InfeasibleContactsError, InvalidInputError, SamplerError
from .cone import ForceCone
from .contact_network import (balance_matrix, cluster_contacts, dem_cone_excess, dem_moment,
                              dem_variables, incidence, moment_rows, select_box, select_shells)
from .feasibility import slice_interior_point
from .geometry import friction_coefficient, tangent_basis
from .local_moves import LocalDirections, local_directions
from .model import ForceModel
from .null_projector import NullProjector
from ..convex import inverse_sqrt
from .sparse_centre import analytic_centre, block_matrix

BOUNDARIES = ("free", "stress", "fixed")
#: DEM forces further outside their cone than this (relative to the mean force) count in
#: ``dem_outside``: above the DEM's own Coulomb-limit contacts (the five reference interiors: at
#: most 1.7e-3 to 4.4e-3, 10-31 of ~8000-8900 contacts beyond 1e-6).
DEM_CONE_TOLERANCE = 1e-2
#: Largest number of force variables for the dense null-space basis.
MAX_DENSE_VARIABLES = 12000


class Cluster(ForceModel):
    """A force network ensemble on grains of a packing; build it with :meth:`from_packing`."""

    @classmethod
    def from_packing(cls, packing, *, seed_grain=None, shells=1, grains=None, box=None, mu=0.5,
                     boundary="free", drop_unbalanceable=True, basis="auto"):
        """Cluster of a ``packing`` (a ``dem_reference.Packing``, or a run folder it loads) of
        ``grains`` (atom ids), of ``seed_grain`` plus ``shells`` contact shells, or of
        the grains whose centres lie in ``box`` = ((x0, y0, z0), (x1, y1, z1)) (one of the three).
        All interior non-rattler grains: ``grains=analyse(packing).select(interior=True,
        rattler=False).id`` (``dem_reference.analysis``; what ``studies.cluster_fne --interior``
        samples).

        ``boundary``: 'free', 'stress' or 'fixed' (see the module docstring).
        ``basis``: 'dense' (an orthonormal null-space basis: every sampler), 'sparse' (a sparse
        factorisation, ``null_projector``: the local sampler, ``samplers.local``, and Riemannian
        HMC, ``rhmc``, which needs only the balance rows), or 'auto' (sparse above
        ``MAX_DENSE_VARIABLES`` force variables).
        ``drop_unbalanceable``: first remove, repeatedly, cluster grains whose own contacts cannot
        hold them with compressive forces inside the cones (rattlers, grains left with one or
        two contacts by the cut); then, with free boundaries, grains held only together with
        their neighbours in a way that pins a contact force to zero in every balanced network
        (e.g. a two-contact grain whose force line leaves a three-contact neighbour no balance:
        the interior-point margin is ~1e-14, the pinned contacts' margins ~1e-17 against >= 1e-6
        for the others); per pinned contact the end grain with fewer contacts goes, and the
        cut is redone. Their ids are in ``dropped``. Raises InvalidInputError for bad
        arguments and InfeasibleContactsError for a cluster whose feasible set has no interior
        (or no degrees of freedom).

        The DEM's forces are checked, not imposed: ``dem_residual`` is their relative residual in
        the grains' force and torque balance, ``dem_cone_excess`` the largest
        distance of a DEM force outside its cone relative to the mean DEM force
        (``contact_network.dem_cone_excess``; DEM contacts sliding at the Coulomb limit sit up to
        ~4e-3 outside, so compare it with a tolerance, not zero) and ``dem_outside`` the number of
        contacts more than ``DEM_CONE_TOLERANCE`` outside. At mu = 0 on a frictional packing both
        measure how far the DEM's network is from a frictionless one. The prescribed values are
        consistent with exact balance: 'stress' fixes the symmetric part of the DEM's boundary
        force moment (``contact_network.moment_rows``), 'fixed' the boundary forces of the
        balanced network nearest the DEM's (in the variables; relative distance ``dem_shift``).
        """
        t0 = time.perf_counter()
        if isinstance(packing, (str, os.PathLike)):      # a run folder, as analyse() takes
            from dem_reference import load
            packing = load(packing)
        if not all(hasattr(packing, k) for k in ("ids", "positions", "pairs")):
            raise InvalidInputError(f"packing must be a dem_reference Packing or a run folder (str "
                                    f"or path), got {type(packing).__name__}")
        if boundary not in BOUNDARIES:
            raise InvalidInputError(f"boundary must be one of {BOUNDARIES}, got {boundary!r}")
        if basis not in ("auto", "dense", "sparse"):
            raise InvalidInputError(f"basis must be 'auto', 'dense' or 'sparse', got {basis!r}")
        mu = friction_coefficient(mu)
        grains = _cluster_grains(packing, grains, seed_grain, shells, box)
        pinned_out = np.zeros(0, dtype=np.int64)
        for _ in range(_PINNED_ROUNDS):
            try:
                self = cls._build(packing, grains, mu, boundary, drop_unbalanceable, basis, t0)
                break
            except _PinnedContacts as err:
                pinned_out = np.union1d(pinned_out, err.grains)
                grains = np.setdiff1d(grains, err.grains)
        else:
            raise InfeasibleContactsError(f"the cluster still has pinned contacts after removing "
                                          f"{pinned_out.size} grains", t_star=0.0)
        self.dropped = np.union1d(self.dropped, pinned_out).astype(np.int64)
        return self

    @classmethod
    def _build(cls, packing, grains, mu, boundary, drop_unbalanceable, basis, t0):
        self = cls()
        self.mu, self.boundary, self.f_max = float(mu), boundary, None
        self.dropped = np.zeros(0, dtype=np.int64)
        drop_pinned = bool(drop_unbalanceable) and boundary == "free"
        if drop_unbalanceable:
            grains, self.dropped = _drop_unbalanceable(packing, grains, float(mu))
        rows, cc = cluster_contacts(packing, grains)
        self.grain_ids = packing.ids[rows]
        self.contacts = cc
        tang = tangent_basis(cc.normal)
        a_full = balance_matrix(cc, len(rows), self.mu, tang)
        x_dem = dem_variables(cc, tang, self.mu)
        x_dem = self._check_dem(cc, a_full, x_dem)
        M = len(cc.a)
        keep_c = ~cc.boundary if boundary == "fixed" else np.ones(M, bool)
        var_keep = np.concatenate([keep_c] + ([np.repeat(keep_c, 2)] if self.mu > 0 else []))
        a = a_full[:, var_keep]
        self.fixed_values = None
        if boundary == "fixed":
            rhs = -(a_full[:, ~var_keep] @ x_dem[~var_keep])
            self.fixed_values = x_dem[~var_keep]   # boundary contacts' f, then their tau pairs
            self.fixed_pressure = np.bincount(cc.a[cc.boundary], weights=x_dem[:M][cc.boundary],
                                              minlength=len(rows))
        else:
            rhs = np.zeros(a.shape[0])
            self.fixed_pressure = np.zeros(len(rows))
        if boundary == "stress":
            mom = moment_rows(cc, tang, self.mu)
            a = sparse.vstack([a, mom]).tocsr()
            rhs = np.concatenate([rhs, dem_moment(cc)])
        x_var_dem = x_dem[var_keep]
        n_c = int(keep_c.sum())
        # prescribed boundaries bound the margin by the DEM's mean force (none without contacts:
        # then there is no freedom, reported below)
        t_max = float(np.mean(np.abs(x_var_dem[:n_c]))) if boundary != "free" and n_c else None
        c = np.zeros(a.shape[1])
        c[:n_c] = np.where(cc.b[keep_c] >= 0, 2.0, 1.0)   # grains of the cluster at the contact
        self._incidence = incidence(cc, keep_c, len(rows))
        self._ends = (cc.a[keep_c], cc.b[keep_c])
        self.local_radius = 2
        self._local = None
        self.projector = None
        if basis == "dense" and a.shape[1] > MAX_DENSE_VARIABLES:
            raise SamplerError(f"{a.shape[1]} force variables exceed the dense null-space limit "
                               f"({MAX_DENSE_VARIABLES}); use basis='sparse' (or 'auto')")
        if basis == "sparse" or (basis == "auto" and a.shape[1] > MAX_DENSE_VARIABLES):
            self._build_sparse(a, c, tang[keep_c], cc.normal[keep_c], rhs, x_var_dem, t_max,
                               drop_pinned)
            self.setup_seconds = time.perf_counter() - t0
            return self
        self._build_dense(a.toarray(), c, tang[keep_c], cc.normal[keep_c], rhs, x_var_dem, t_max,
                          drop_pinned)
        self.setup_seconds = time.perf_counter() - t0
        return self

    def _check_dem(self, cc, a_full, x_dem):
        """The DEM forces' cone excess and balance residual (``from_packing``); returns the
        DEM's variables, with a fixed boundary those of the balanced network nearest them."""
        excess = dem_cone_excess(cc, self.mu)
        self.dem_cone_excess = float(excess.max())
        self.dem_outside = int(np.count_nonzero(excess > DEM_CONE_TOLERANCE))
        self.dem_residual = float(np.linalg.norm(a_full @ x_dem) /
                                  max(np.linalg.norm(np.abs(a_full) @ np.abs(x_dem)), 1e-300))
        self.dem_shift = 0.0
        if self.boundary == "fixed":
            # the boundary forces take their values from the balanced network nearest the DEM's
            # (which balances only to dem_residual), so every grain of every sample is balanced
            # exactly, not to the DEM's residual
            x_bal = NullProjector(a_full, np.ones(a_full.shape[1])).restore(x_dem.copy())
            self.dem_shift = float(np.linalg.norm(x_bal - x_dem) / max(np.linalg.norm(x_dem), 1e-300))
            x_dem = x_bal
        return x_dem

    def _build_dense(self, dense, c, tang, normal, rhs, x_var_dem, t_max, drop_pinned):
        """The cone on a dense orthonormal null-space basis of the rows ``dense``."""
        null = null_space(dense, rcond=1e-10)
        anchor = None
        if self.boundary != "free":
            # a point of the affine set (its right-hand side is consistent): the nearest to the DEM's
            anchor = x_var_dem - null @ (null.T @ x_var_dem)
            anchor = anchor + np.linalg.lstsq(dense, rhs - dense @ anchor, rcond=None)[0]
            anchor -= null @ (null.T @ anchor)
            slice_null = np.zeros((dense.shape[1], 0))
        else:
            slice_null = null_space(np.vstack([dense, c]), rcond=1e-10)
        self._check_dof(null.shape[1])
        self.cone = ForceCone(normal, self.mu, tang, dense, c, null, slice_null, anchor=anchor,
                              single=False)
        self.interior = self._interior(t_max, drop_pinned)

    def _check_dof(self, dof):
        if dof == 0:
            raise InfeasibleContactsError(
                f"the cluster ({len(self.grain_ids)} grains, boundary={self.boundary}) has no force "
                "degrees of freedom: its forces are determined (isostatic); nothing to sample",
                t_star=0.0)

    def _interior(self, t_max, drop_pinned=False):
        try:
            return slice_interior_point(self.cone, t_max=t_max)
        except InfeasibleContactsError as err:
            pinned = _pinned_grains(self, err.point) if drop_pinned else None
            if pinned is not None:
                raise _PinnedContacts(self.grain_ids[pinned]) from None
            raise InfeasibleContactsError(
                f"the cluster's feasible set ({len(self.grain_ids)} grains, {self.cone.z} contacts, "
                f"boundary={self.boundary}) has no interior: no force network with every contact "
                f"strictly compressive and strictly inside its friction cone (margin t* = "
                f"{err.t_star:.3g}){_no_interior_hint(self.boundary, self.mu)}",
                t_star=err.t_star) from None

    def _build_sparse(self, a, c, tang, normals, rhs, x_dem, t_max, drop_pinned):
        """Cone without a dense basis: interior point from clarabel (sparse already), the
        analytic centre (``sparse_centre``), and the projector in the Dikin metric there
        (``null_projector``)."""
        anchor = None
        if self.boundary != "free":   # the affine set's point nearest the DEM's, as in the dense path
            anchor = NullProjector(a, np.ones(a.shape[1])).restore(x_dem.copy(), rhs)
        self.cone = ForceCone(normals, self.mu, tang, a, c, None, None, anchor=anchor, single=False)
        self.interior = self._interior(t_max, drop_pinned)
        slice_row = None if anchor is not None else c
        x, blocks, self.centre_steps = analytic_centre(self.cone, self.interior.x, slice_row)
        self.projector = NullProjector(a, block_matrix(self.cone, inverse_sqrt(blocks)),
                                       slice_row=slice_row)
        x = self.projector.restore(x.copy(), None if anchor is None else a @ anchor)
        self.centre = x / (c @ x) if anchor is None else x   # chains start here
        self._check_dof(self.projector.dim)
        self.cone = dataclasses.replace(self.cone, n_dof=self.projector.dim)

    def local_moves(self) -> LocalDirections:
        """Sparse local move directions (``local_moves``) of radius ``local_radius``, built once."""
        if self._local is None or self._local.radius != self.local_radius:
            t0 = time.perf_counter()
            x = self.centre if self.projector is not None else self.interior.x
            self._local = local_directions(self.cone, *self._ends, self.n_grains, x,
                                           radius=self.local_radius, on_slice=not self.cone.affine)
            self.setup_seconds += time.perf_counter() - t0
        return self._local

    def mixing_values(self, samples) -> np.ndarray:
        """Per sample and grain, what the chain itself moves: with free boundaries the shares
        p_i / P (P ~ Gamma(dof) is drawn exactly and independently per sample, so p_i looks
        nearly iid even when the chain has not moved: 3389 grains, ESS of p_i 367 of 500 while
        the shares kept their start values to 0.1%); otherwise p_i. Judge mixing (ESS, R-hat)
        on these."""
        if self.boundary == "free":
            return samples.grain_pressure / samples.pressure[:, None]
        return samples.grain_pressure

    @property
    def n_grains(self) -> int:
        return len(self.grain_ids)

    @property
    def contact_ends(self) -> tuple[np.ndarray, np.ndarray]:
        """(a, b): the cluster-grain index at each end of each sampled contact, in the cone's
        contact order; b = -1 where the contact leaves the cluster (a wall or an outside grain).
        Read-only views."""
        views = tuple(e.view() for e in self._ends)
        for v in views:
            v.flags.writeable = False
        return views

    def __repr__(self):
        return (f"Cluster(grains={self.n_grains}, contacts={self.cone.z}, mu={self.mu:g}, "
                f"boundary={self.boundary}, dof={self.dof})")

    def moment_rows(self):
        """Rows (6, m) of the boundary contacts' force moment (symmetric part) in the variables
        (``contact_network.moment_rows``); free and stress boundaries."""
        return moment_rows(self.contacts, self.cone.tangents, self.mu)

    def grain_pressures(self, normal) -> np.ndarray:
        """Per sample and grain, p_i from the sampled normal forces (n, contacts): the incidence
        of the free contacts plus the fixed boundary forces' share."""
        return (self._incidence @ normal.T).T + self.fixed_pressure


def _no_interior_hint(boundary, mu):
    if boundary == "free":
        return ""
    if mu == 0:
        return ("; frictionless contacts alone cannot carry the DEM's prescribed boundary with every "
                "contact compressive: try boundary='free', or mu > 0")
    return ("; with prescribed boundaries, contacts at the Coulomb limit pin the DEM solution: try "
            "boundary='free' or a smaller cluster")


_PINNED_ROUNDS = 20
#: A contact whose margin at the interior-point optimum is below this fraction of the median
#: margin counts as pinned to zero (observed: 1e-13 of the median, next contact 0.03).
_PINNED_MARGIN = 1e-6


class _PinnedContacts(Exception):
    def __init__(self, grains):
        self.grains = np.asarray(grains, dtype=np.int64)


def _pinned_grains(cluster, point):
    """Rows of the grains to drop for contacts pinned at zero force, or None if none stand out."""
    if point is None:
        return None
    cone, (a, b) = cluster.cone, cluster._ends
    f = point[:cone.z]
    margin = f if not cone.frictional else \
        f - np.linalg.norm(point[cone.z:].reshape(cone.z, -1), axis=1) / cone.mu
    pinned = np.flatnonzero(margin < _PINNED_MARGIN * np.median(margin))
    if pinned.size == 0 or pinned.size > 0.01 * cone.z + 2:
        return None
    count = np.bincount(np.concatenate([a, b[b >= 0]]), minlength=cluster.n_grains)
    out = [a[k] if b[k] < 0 or count[a[k]] <= count[b[k]] else b[k] for k in pinned]
    return np.unique(out)


def _drop_unbalanceable(packing, grains, mu):
    """Remove (iteratively) grains whose contacts in the packing cannot hold them on their own."""
    from .cone import build_cone
    grains = np.unique(np.asarray(grains, dtype=np.int64))
    dropped = []
    while grains.size:
        _, cc = cluster_contacts(packing, grains)
        bad = []
        for k, g in enumerate(grains):
            n = np.concatenate([cc.normal[cc.a == k], -cc.normal[cc.b == k]])
            try:
                ok = len(n) >= 2 and slice_interior_point(build_cone(n, mu)).t_star > 0
            except InfeasibleContactsError:
                ok = False
            if not ok:
                bad.append(g)
        if not bad:
            break
        dropped.extend(bad)
        grains = np.setdiff1d(grains, bad)
    if grains.size == 0:
        raise InfeasibleContactsError("no grain of the cluster can be held by its contacts", t_star=0.0)
    return grains, np.array(sorted(dropped), dtype=np.int64)


def _cluster_grains(packing, grains, seed_grain, shells, box):
    """The atom ids of a cluster given by exactly one of ``grains``, ``seed_grain`` (with
    ``shells``) or ``box`` (``Cluster.from_packing``)."""
    given = [name for name, v in (("grains", grains), ("seed_grain", seed_grain), ("box", box))
             if v is not None]
    if len(given) != 1:
        raise InvalidInputError(f"give one of grains=ids, seed_grain=id (with shells) or "
                                f"box=(lo, hi); got {given or 'none'}")
    if box is not None:
        return select_box(packing, box)
    if grains is None:
        return select_shells(packing, seed_grain, shells)
    grains = np.unique(np.asarray(grains))    # masks, fractional ids and ids not in the packing:
    if grains.size == 0:                      # refused here
        raise InvalidInputError("grains is empty: give the atom ids of the cluster's grains")
    return packing.ids[packing.rows(grains)]
