"""Local (sparse) move directions for cluster force networks.

A hit-and-run move along a dense null-space direction touches every contact of the cluster. Most
of a packing's force freedom is local, though: around each grain, the forces on the contacts of
the grains within ``radius`` contact steps can change in ways that keep every grain balanced.
Those ways are the null space of the balance rows restricted to that region's contacts (a small
dense SVD per region), and a move along one costs only the region's support. The regions' null
vectors do not span the whole null space (near-isostatic networks have extended self-stress
states: on a 175-grain cluster of the 55.5 Pa packing, radius-2 regions spanned 330 of 393
dimensions), so the sampler always adds global directions as well: the dense rounded rows
(``kernels.run_local_chain``) or, for clusters without a dense basis, Gaussians projected onto
the null space (``samplers.local``); the local moves are extra mixing at a small cost, not a
replacement.

Each region's basis is rounded by the log-barrier Hessian at the cluster's interior point (the
local Dikin ellipsoid), so near-degenerate contacts get short steps and the rest long ones.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.linalg import block_diag

from .barrier import barrier
from .cone import ForceCone


@dataclass(frozen=True)
class LocalDirections:
    """Sparse directions in contact blocks: direction i moves contacts con[cptr[i]:cptr[i+1]] by
    blk[k, 0] (normal) and blk[k, 1:] (tangential coordinates); rates[i] = c . u_i."""

    cptr: np.ndarray
    con: np.ndarray
    blk: np.ndarray
    rates: np.ndarray
    radius: int

    @property
    def n(self) -> int:
        return len(self.cptr) - 1

    @property
    def mean_support(self) -> float:
        return float(np.diff(self.cptr).mean()) if self.n else 0.0


def _variables(contacts: np.ndarray, cone: ForceCone) -> np.ndarray:
    """Column indices of the contacts' variables, in contact-block order (f, tau_1, .., tau_{d-1})."""
    if not cone.frictional:
        return contacts.copy()
    dm1 = cone.d - 1
    tau = cone.z + dm1 * contacts[:, None] + np.arange(dm1)[None, :]
    return np.concatenate([contacts[:, None], tau], axis=1).ravel()


def regions(ends_a: np.ndarray, ends_b: np.ndarray, n_grains: int, radius: int) -> list[np.ndarray]:
    """Per grain g, the contacts with an end among the grains within ``radius`` contact steps of g
    (contact graph of the cluster's own grains; ends_b = -1 for boundary contacts)."""
    inner = ends_b >= 0
    nbr = [[] for _ in range(n_grains)]
    for a, b in zip(ends_a[inner], ends_b[inner]):
        nbr[a].append(b)
        nbr[b].append(a)
    touching = [[] for _ in range(n_grains)]
    for c, (a, b) in enumerate(zip(ends_a, ends_b)):
        touching[a].append(c)
        if b >= 0:
            touching[b].append(c)
    out = []
    for g in range(n_grains):
        seen, frontier = {g}, {g}
        for _ in range(radius):
            frontier = {h for f in frontier for h in nbr[f]} - seen
            seen |= frontier
        out.append(np.unique(np.concatenate([touching[h] for h in seen]).astype(np.int64)))
    return out


def local_directions(cone: ForceCone, ends_a: np.ndarray, ends_b: np.ndarray, n_grains: int,
                     x: np.ndarray, radius: int = 2, on_slice: bool = True) -> LocalDirections:
    """Rounded local null vectors of every grain's region (see the module docstring).

    ``cone.A`` holds the cluster's constraint rows (balance, and the boundary moment rows for
    fixed stress); ``on_slice`` adds the pressure row (moves that keep p fixed, for the factorised
    sampler); ``x`` is a strictly feasible point (the interior point) for the local rounding.
    """
    w = 1 + (cone.d - 1 if cone.frictional else 0)
    rows_all = sparse.vstack([sparse.csr_matrix(cone.A)] +
                             ([sparse.csr_matrix(cone.c[None, :])] if on_slice else [])).tocsc()
    _, _, hess_blocks = barrier(cone, x)    # per contact, on (f, tau_1, .., tau_{d-1})
    cptr, cons, blks = [0], [], []
    seen = set()
    for contacts in regions(ends_a, ends_b, n_grains, radius):
        key = contacts.tobytes()
        if contacts.size == 0 or contacts.size == cone.z or key in seen:
            continue    # empty, the whole cluster (the dense rows do that), or a repeat
        seen.add(key)
        var = _variables(contacts, cone)
        sub = rows_all[:, var]
        sub = sub[np.unique(sub.indices)].toarray()          # the rows these variables touch
        _, s, vt = np.linalg.svd(sub)
        rank = int(np.sum(s > 1e-10 * s[0])) if s.size else 0
        basis = vt[rank:].T                                   # (len(var), r) orthonormal
        if basis.shape[1] == 0:
            continue
        hw = basis.T @ block_diag(*hess_blocks[contacts]) @ basis
        try:   # local Dikin map: columns basis @ chol(hw^-1)
            basis = basis @ np.linalg.cholesky(np.linalg.inv(0.5 * (hw + hw.T)))
        except np.linalg.LinAlgError:
            pass
        for col in basis.T:
            blk = col.reshape(len(contacts), w)
            keep = np.any(blk != 0.0, axis=1)
            cons.append(contacts[keep])
            blks.append(blk[keep])
            cptr.append(cptr[-1] + int(keep.sum()))
    if len(cptr) == 1:
        return LocalDirections(np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros((0, w)),
                               np.zeros(0), radius)
    con = np.concatenate(cons).astype(np.int64)
    blk = np.ascontiguousarray(np.vstack(blks))
    rates = (np.zeros(len(cptr) - 1) if on_slice else   # slice moves: c . u = 0 by construction
             np.add.reduceat(blk[:, 0] * cone.c[con], np.array(cptr[:-1])))
    return LocalDirections(np.array(cptr, np.int64), con, blk, rates, radius)
