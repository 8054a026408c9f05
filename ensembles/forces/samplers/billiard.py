"""Billiard walk on a cluster's slice {p = 1}, in rounded coordinates adapted during burn-in.

Target (free boundaries, units alpha = 1): uniform on the slice {A x = 0, c . x = 1, x in K};
the total p ~ Gamma(dof) is drawn exactly afterwards, as in the factorised sampler.

One step (Gryazina & Polyak 2014): a random direction w, uniform on the unit sphere of the
slice's tangent space (a projected Gaussian), and a path length l drawn independently of the
state; the point moves straight along w and reflects specularly where it meets a cone, until
it has travelled l. The billiard flow preserves volume and |w| and is reversible (w -> -w), so
the uniform law is invariant; a path with more than ``max_reflections`` reflections is refused
(the point stays), which keeps reversibility because the reversed path has as many.

The geometry is the null-space projector's (``null_projector.NullProjector``): coordinates
y = S^-1 x with S block diagonal (one block per contact), directions w in y-space, x moves
along S w, and the reflection at contact j uses the normal n = P E_j S_j grad g_j of the
section, which needs only P's columns at contact j's variables: computed once per metric by a
sparse solve per column at the contact's first reflection and cached (``cache_bytes``), a
reflection costs O(m) in a numba kernel (``ensembles.kernels.billiard``) instead of a pair of triangular
solves (1184 grains: ~80 us against ~1.4 ms, records/benchmarks/RESULTS.md). S is where mixing is won or
lost: at the analytic centre's Dikin metric, contacts whose typical force differs from their
centre value by 20x (a 175-grain cluster) mix 10x slower than the rest. So during burn-in S is
re-estimated ``rounds`` times from the chain's own per-contact covariance (S_j = C_j^(1/2)),
then frozen (each estimate shrunk towards the previous metric): the kept samples come from a
fixed, valid Markov chain.

Why billiards: Riemannian HMC in the barrier metric (``rhmc``) needs a sparse factorisation, a
selected inverse and several CG solves per integrator step (0.6 s at 1184 grains, ~20 steps
per trajectory); a reflection here is a pass over the cached columns once the cache is warm.
Measured on the 55.5 Pa packing before the cache (records/benchmarks/RESULTS.md): on 175 grains 5-17x
rhmc's worst-grain and ~4x its median share ESS per second, on 1184 grains 2x both. Not for
prescribed boundary forces (density exp(-alpha p) on an affine set: rhmc).
"""
from __future__ import annotations

import contextlib
import functools
import time

import numpy as np

from ...convex import inverse_sqrt
from ...errors import InvalidInputError, SamplerError
from ...kernels.billiard import (DONE, NEED_COLUMNS, billiard_path, component_major, normal_dot,
                                 section_normal)
from ..barrier import barrier, block_indices, block_matrix
from ..barrier_metric import constraint_rows
from ..cone import to_force_units
from ..null_projector import NullProjector
from .billiard_cache import ColumnCache
from .billiard_group import run_group
from .billiard_options import BilliardOptions
from .chains import run_chains, signature

__all__ = ["BilliardOptions", "BilliardChain", "sample_billiard", "dikin_blocks"]


def _sqrt_blocks(cov, previous):
    """C^(1/2) per contact block (symmetric positive semi-definite C, eigenvalues floored at 1e-12
    of the largest); a block whose C is zero or not finite keeps its ``previous`` one."""
    ok = np.all(np.isfinite(cov), axis=(1, 2))
    lam, vec = np.linalg.eigh(np.where(ok[:, None, None], cov, 0.0))
    ok &= lam.max(axis=1) > 0
    lam = np.maximum(lam, 1e-12 * lam.max(axis=1, keepdims=True))
    new = np.einsum("cij,cj,ckj->cik", vec, np.sqrt(np.maximum(lam, 0.0)), vec)
    return np.where(ok[:, None, None], new, previous)


class BilliardChain:
    """One chain: its point on the slice, its metric blocks (z, w, w) and counters."""

    def __init__(self, cone, x, blocks, length, burn, options=None):
        self.cone = cone
        self.options = options or BilliardOptions()
        self._idx = block_indices(cone)
        z, width = self._idx.shape
        self._perm = component_major(z, width)        # the kernel's layout (kernels.billiard)
        self._unperm = np.argsort(self._perm)
        self._kidx = np.arange(z)[:, None] + z * np.arange(width)[None, :]
        self.x = np.asarray(x, dtype=float).copy()
        self.length = float(length)
        self.burn = int(burn)
        self.trajectories = self.accepted = self.rejected = self.reflections = 0
        self.max_reflections = self.options.max_reflections_burn
        self.shared = False        # True: a group re-rounds the metric (billiard_group), not the chain
        self._lock = contextlib.nullcontext()    # around the projector's solves (threads share it)
        self._reset_window()   # reflections, paths, sum x_j, sum x_j x_j^T, hits per contact since the last rounding
        if blocks is not None:     # None: a metric comes later (restart, adopt_metric)
            self._set_metric(blocks)

    def _set_metric(self, blocks, hot=None):
        """Metric blocks (z, w, w), its projector and an empty column cache
        (``billiard_cache.ColumnCache``), prefilled with every contact when all fit, else
        (``hot``: reflections per contact) with those hit most."""
        if not np.all(np.isfinite(blocks)):
            raise SamplerError("the billiard's metric is not finite; report this cluster")
        self.blocks = np.ascontiguousarray(blocks, dtype=float)
        cone, opt = self.cone, self.options
        self.proj = NullProjector(cone.A, block_matrix(cone, self.blocks), slice_row=cone.c)
        self._s = self.proj.metric
        self._inverse = np.linalg.inv(self.blocks)
        self.cache = None                                   # the previous metric's memory back
        self.cache = ColumnCache(self.proj, self._idx, self._perm, opt.cache_slots(cone), opt)
        if opt.prefill and self.cache.slots == cone.z:
            self.cache.fill_all()
        elif opt.prefill and hot is not None:
            self.cache.admit_hottest(hot)

    def _reset_window(self):
        z, w = self._idx.shape
        self._window = [0, 0, np.zeros((z, w)), np.zeros((z, w, w)), np.zeros(z, dtype=np.int64)]

    def _reflect_here(self, x, u, j):
        """Reflect u at contact j when its columns have no room in the cache: n = P E_j h from
        one projection (as many solves as one column); x, u component-major."""
        h = section_normal(x, j, self._kidx, self.blocks, self.cone.mu)
        e = np.zeros(self.cone.m)
        e[self._idx[j]] = h
        with self._lock:
            n = self.proj.project(e)
        nn = n @ n
        if not nn > 0.0:
            return False
        u -= (2.0 * normal_dot(u, j, h, self._kidx, self._inverse) / nn) * (self._s @ n)[self._perm]
        return True

    def _path(self, w, ell):
        """Follow the billiard from self.x along y-direction w for length ell
        (``ensembles.kernels.billiard.billiard_path``). Returns (end point or None if refused, reflections)."""
        cone, cache = self.cone, self.cache
        x = self.x[self._perm]                  # component-major in the kernel
        u = (self._s @ w)[self._perm]
        k, last, pending = 0, -1, -1
        while True:
            status, ell, k, last, j = billiard_path(
                x, u, ell, k, self.max_reflections, last, pending, self._kidx, self.blocks,
                self._inverse, cone.z, cone.mu, cache.slot_of, cache.columns, cache.pjj,
                self._window[4])
            pending = -1
            if status == DONE:
                return x[self._unperm], k
            if status != NEED_COLUMNS:
                return None, k
            slot = cache.slot_for(j, may_admit=not self.shared)
            if slot >= 0:           # fill the slot, then the kernel reflects
                cache.fill(j, slot)
                pending = j
            elif self._reflect_here(x, u, j):
                last = j
            else:
                return None, k

    def step(self, rng, adapt=False):
        g = rng.standard_normal(self.cone.m)
        with self._lock:
            w = self.proj.project(g)
        w /= np.linalg.norm(w)
        x, k = self._path(w, self.length * rng.uniform(0.5, 1.5))
        self.trajectories += 1
        self.reflections += k
        if x is not None and not np.all(np.isfinite(x)):
            raise SamplerError("a billiard path produced non-finite forces; report this cluster")
        if x is None:
            self.rejected += 1
        else:
            self.accepted += 1
            with self._lock:
                if self.proj.residual(x) > self.options.restore_above:
                    self.proj.restore(x)
            self.x = x / (self.cone.c @ x)
        if adapt:
            self._adapt(k)
            if self.trajectories >= 5:
                mean_k = self.reflections / self.trajectories
                opt = self.options
                self.max_reflections = int(min(opt.max_reflections_burn,
                                               max(1000, 2 * opt.max_reflection_factor * mean_k)))

    def _adapt(self, k):
        """Collect this window's per-contact moments; re-round at the window's end (a chain
        in a group leaves that to the group: ``billiard_group``)."""
        win = self._window
        win[0] += k
        win[1] += 1
        xb = self.x[self._idx]
        win[2] += xb
        win[3] += xb[:, :, None] * xb[:, None, :]
        if not self.shared and self.round_due():
            self.reround([win])

    def round_due(self):
        """Whether the metric is re-estimated now: at equal intervals of the burn-in's first 3/4,
        ``rounds`` times, when the window holds at least ``min_window`` paths."""
        t, opt = self.trajectories, self.options
        every = max(1, (3 * self.burn) // (4 * max(opt.rounds, 1)))
        return bool(opt.rounds and t % every == 0 and t // every <= opt.rounds
                    and self._window[1] >= opt.min_window)

    def reround(self, windows):
        """A new metric from the per-contact covariance of the pooled ``windows`` (this chain's,
        or a group's), shrunk towards the current one by ``min_window`` pseudo-paths; the windows
        start afresh."""
        n = sum(w[1] for w in windows)
        mean = sum(w[2] for w in windows) / n
        cov = sum(w[3] for w in windows) / n - mean[:, :, None] * mean[:, None, :]
        prior = np.einsum("cij,ckj->cik", self.blocks, self.blocks)      # S_prev^2
        m0 = self.options.min_window
        hot = sum(w[4] for w in windows) if self.shared else None
        self._set_metric(_sqrt_blocks((n * cov + m0 * prior) / (n + m0), self.blocks), hot)
        self._reset_window()

    _METRIC = ("blocks", "proj", "_s", "_inverse", "cache")

    def drop_metric(self):
        """Let go of the metric's projector and cache (a group's chains, before the first sets
        the next metric: otherwise two caches would be held at once)."""
        self.proj = self.cache = None

    def adopt_metric(self, other):
        """Use ``other``'s metric, projector and column cache (the same objects: one cache for
        a group); the chain's window is left as it is."""
        for name in self._METRIC:
            setattr(self, name, getattr(other, name))

    def end_adaptation(self):
        win = self._window
        if not self.trajectories:          # no burn-in: the burn-in cap stays
            return
        mean_k = win[0] / win[1] if win[1] else self.reflections / self.trajectories
        opt = self.options
        self.max_reflections = int(min(opt.max_reflections_burn,
                                       max(1000, opt.max_reflection_factor * mean_k)))

    _COUNTERS = ("trajectories", "accepted", "rejected", "reflections", "max_reflections")

    def state(self):
        win = self._window
        return {**{k: getattr(self, k) for k in self._COUNTERS}, "blocks": self.blocks.tolist(),
                "window": [win[0], win[1], win[2].tolist(), win[3].tolist(), win[4].tolist()],
                **self.cache.state()}

    def restart(self, x, state, metric=True):
        """Counters, window, metric (unless ``metric`` is False: a group's chains share the
        first's) and point from ``state()``."""
        for k in self._COUNTERS:
            setattr(self, k, state[k])
        if metric:
            self._set_metric(np.array(state["blocks"]))
        win = state["window"]
        self._window = [win[0], win[1], np.array(win[2]), np.array(win[3]),
                        np.array(win[4] if len(win) > 4 else np.zeros(self.cone.z), dtype=np.int64)]
        if metric:
            self.cache.restore(state)
        self.x = np.asarray(x, dtype=float).copy()

    def summary(self):
        return {"trajectories": self.trajectories, "rejected": self.rejected,
                "reflections_per_step": self.reflections / max(self.trajectories, 1),
                "max_reflections": self.max_reflections, "length": self.length}


def dikin_blocks(cone, x):
    """S blocks of the Dikin metric H(x)^(-1/2) (the first metric, at the analytic centre)."""
    _, _, hb = barrier(cone, x)
    if hb is None:
        raise SamplerError("the billiard's start point is not strictly inside the cones")
    return inverse_sqrt(hb)


def _make_chain(cone, starts, blocks, ell, burn, options, c, with_metric=True):
    return BilliardChain(cone, starts[c % 2], blocks if with_metric else None, ell, burn, options)


def sample_billiard(ens, alpha, n, chains, ss, chain_seeds, thin, burn, progress, total_pressure,
                    options=None, checkpoint=None):
    """Samples of a free-boundary cluster ``ens`` by the billiard walk (module docstring).
    Returns (stored points in force units, seconds, set-up seconds, reflections, refused paths,
    chain summaries). ``checkpoint``: see ``chains.run_chains``."""
    options = options or BilliardOptions()
    cone = ens.cone
    if cone.affine:
        raise InvalidInputError("the billiard sampler runs on the slice of free-boundary clusters; "
                                "with prescribed boundary forces use method='rhmc'")
    t_setup = time.perf_counter()
    _, _, _, starts = constraint_rows(ens)
    blocks = dikin_blocks(cone, starts[0])
    setup = time.perf_counter() - t_setup
    thin = 1 if thin is None else int(thin)
    burn = max(40, (n // chains) // 5) if burn is None else int(burn)
    ell = 5.0 * np.sqrt(ens.dof) if options.length is None else float(options.length)
    sig = signature(ens, alpha, n, chains, chain_seeds, thin, burn, sampler="billiard", length=ell,
                    rounds=options.rounds, max_reflection_factor=options.max_reflection_factor,
                    prefill=options.prefill, fill_batch=options.fill_batch,
                    cache_dtype=options.cache_dtype,
                    **({"share_metric": True} if options.share_metric else {}))

    make_chain = functools.partial(_make_chain, cone, tuple(starts[:2]), blocks, ell, burn * thin,
                                   options)
    run = run_group if options.share_metric else run_chains
    stored, seconds, summaries = run(make_chain, cone.m, n, chains, chain_seeds, thin, burn,
                                     sig=sig, name=f"billiard dof={ens.dof}", progress=progress,
                                     checkpoint=checkpoint, workers=options.workers)
    to_force_units(stored, cone, ens.dof, alpha, ss, total_pressure, "billiard sampler")
    reflections = sum(s["reflections_per_step"] * s["trajectories"] for s in summaries)
    rejected = sum(s["rejected"] for s in summaries)
    return stored, seconds, setup, int(round(reflections)), rejected, summaries
