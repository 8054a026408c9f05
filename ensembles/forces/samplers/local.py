"""The local sampler: hit-and-run along sparse null vectors of each grain's neighbourhood.

On a cluster with a dense null-space basis every sweep moves along the sparse local directions
and then along the dense rounded rows (``hit_and_run``, one kernel call per chunk). Without a
dense basis (clusters beyond ``cluster.MAX_DENSE_VARIABLES``):

Each sweep moves along every sparse local direction (``local_moves``; kernel
``run_local_chain`` with no dense rows) and then along ``global_moves`` directions drawn by
projecting Gaussians onto the null space with one sparse factorisation (``NullProjector``):
the local vectors keep local forces mixing, the projected ones reach the extended self-stress
modes the regions do not span, so the chain is irreducible on the whole cone. Every move is
exact along its line (a truncated exponential, or uniform on the slice). Every 16 sweeps the
point is put back onto its constraint set (round-off) and, on the slice, rescaled to p = 1.
Even chains start at the analytic centre (``sparse_centre``, at most 25 Newton steps), where the
local moves and the projection metric are rounded, odd ones at the clarabel interior point.

Free boundaries: the chain runs on the slice {p = 1} and p ~ Gamma(dof, 1/alpha) is drawn
exactly (the factorised sampler's law). Prescribed boundaries (an affine set): the chain runs
on the set itself with density exp(-alpha p).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from tqdm.auto import tqdm

from ...errors import InvalidInputError
from ...kernels.hit_and_run import run_chain, run_local_chain, seed_kernel_rng
from ..cone import to_force_units

_RESTORE_EVERY = 16


@dataclass(frozen=True)
class LocalOptions:
    """``global_moves``: projected Gaussian moves per sweep on a cluster without a dense basis
    (``basis='sparse'``); a dense cluster moves along its rounded rows instead."""

    global_moves: int = 8

    def __post_init__(self):
        g = self.global_moves
        if isinstance(g, bool) or int(g) != g or g < 1:
            raise InvalidInputError(f"global_moves must be an integer >= 1, got {g!r}")


def run_sparse_chain(x, local, projector, cone, rng, n_keep, sweeps, global_moves, rhs, out):
    """Store ``n_keep`` points, ``sweeps`` sweeps apart, in ``out``; x in units alpha = 1 (see
    the module docstring). Returns the number of zero-length chords."""
    z, dm1, mu = cone.z, max(cone.d - 1, 1), cone.mu
    m = cone.m
    no_rows, no_rates = np.zeros((0, m)), np.zeros(0)
    no_basis = np.zeros((m, 0))
    pweights = np.zeros(0) if cone.affine else cone.c[:z].copy()
    anchor = np.zeros(m)
    scratch = np.empty((1, m))
    stuck, done = 0, 0
    for it in range(n_keep):
        for _ in range(sweeps):
            if local.n:
                stuck += run_local_chain(x, local.cptr, local.con, local.blk, local.rates, no_rows,
                                         no_rates, z, dm1, mu, np.inf, 1, 1, no_basis, anchor,
                                         pweights, scratch)
            block = np.ascontiguousarray(projector.direction(rng.standard_normal((m, global_moves))).T)
            rates = block @ cone.c if cone.affine else np.zeros(global_moves)
            # one pass along the block's rows in turn (run_chain's systematic scan)
            stuck += run_chain(x, block, rates, z, dm1, mu, np.inf, 1, global_moves, True,
                               no_basis, anchor, pweights, scratch)
            done += 1
            if done % _RESTORE_EVERY == 0:
                projector.restore(x, rhs)
                if not cone.affine:
                    x /= cone.c[:z] @ x[:z]
        out[it] = x
    return stuck


def sample_sparse(ens, alpha, n, chains, ss, chain_seeds, thin, burn, progress, total_pressure,
                  options=None):
    """Samples of a sparse cluster ``ens`` (a Cluster with ``projector``); see module docstring.
    Returns (stored points in force units, seconds, set-up seconds, steps, stuck)."""
    global_moves = (options or LocalOptions()).global_moves
    cone, projector = ens.cone, ens.projector
    t_setup = time.perf_counter()
    local = ens.local_moves()
    setup = time.perf_counter() - t_setup
    per_chain = n // chains
    thin = 1 if thin is None else int(thin)
    burn = max(50, per_chain // 10) if burn is None else int(burn)
    rhs = None if not cone.affine else alpha * (cone.A @ cone.anchor)
    stored = np.empty((n, cone.m))
    stuck = 0
    t0 = time.perf_counter()
    bar = tqdm(total=n, disable=not progress, desc=f"sparse local dof={ens.dof}", unit="sample")
    for c in range(chains):
        # even chains start at the analytic centre, odd ones at the clarabel point (two
        # different starts, so that R-hat across chains can show a chain that has not mixed)
        x = (ens.centre if c % 2 == 0 else ens.interior.x) * (alpha if cone.affine else 1.0)
        seed_kernel_rng(chain_seeds[c])
        rng = np.random.default_rng(chain_seeds[c])
        block = stored[c * per_chain:(c + 1) * per_chain]
        if burn:
            stuck += run_sparse_chain(x, local, projector, cone, rng, burn, thin, global_moves, rhs,
                                      np.empty((burn, cone.m)))
        done = 0
        while done < per_chain:
            size = min(max(1, per_chain // 50), per_chain - done)
            stuck += run_sparse_chain(x, local, projector, cone, rng, size, thin, global_moves, rhs,
                                      block[done:done + size])
            done += size
            bar.update(size)
    bar.close()
    to_force_units(stored, cone, ens.dof, alpha, ss, total_pressure, "sparse local sampler")
    steps = (burn + per_chain) * thin * chains * (local.n + global_moves)
    return stored, time.perf_counter() - t0, setup, steps, stuck
