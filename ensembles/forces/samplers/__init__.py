"""Sampling machinery shared by every force network ensemble: one grain, or a cluster.

A ``ForceEnsemble`` holds a force cone (``cone.ForceCone``: balance rows, pressure weights, null
spaces) or, for clusters with prescribed boundary forces, an affine section of one, with an
interior point. Its ``sample`` runs one of these samplers; the hit-and-run chains share one
kernel (``kernels.run_chain``):

- ``exact`` (default for frictionless single grains without a cap whose slice has dimension
  <= 4): p ~ Gamma(dof, 1/alpha) and u uniform on the slice drawn independently from a
  triangulation of the slice polytope (``exact.SliceTriangulation``): iid samples, no chain.
- ``factorised`` (default otherwise for cones without a cap): exact theory says
  p ~ Gamma(dof, 1/alpha) independently of u = x / p, which is uniform on the slice {p = 1}.
  p is drawn exactly, u by hit-and-run on the rounded slice.
- ``rounded`` (default with a cap f_j <= f_max, or on an affine set): hit-and-run on the cone in
  coordinates (p, p w), w the rounded slice coordinates (the slice's rounding extended
  radially); on an affine set, in its Dikin-rounded coordinates.
- ``local`` (default for clusters larger than a few neighbourhoods): the factorised sampler (free boundaries) or the rounded
  affine chain (prescribed boundaries) with, in every sweep, moves along sparse local null
  vectors of each grain's neighbourhood before the dense rounded rows (``local_moves``). On a
  cluster without a dense basis (``Cluster.from_packing(basis='sparse')``, automatic above
  ``cluster.MAX_DENSE_VARIABLES``) the dense rows are replaced by Gaussians projected onto the
  null space with a sparse factorisation (``sparse_sampler``, ``null_projector``); it is the
  only sampler there.
- ``plain``: hit-and-run in orthonormal null-space coordinates (the textbook method; it
  stagnates on near-degenerate grains and is kept as a reference).

- ``rhmc`` (default for large clusters with prescribed boundary forces): Riemannian HMC in the
  metric of the cones' log barrier (``rhmc``).
- ``billiard`` (default for large free-boundary clusters): the billiard walk on the slice in
  coordinates rounded from the chain's own burn-in (``billiard``); p ~ Gamma(dof) exactly.

Every step is drawn exactly from the density along its chord (a truncated exponential).
Internally forces are in units of 1/alpha, so alpha and force scales over many decades are alike.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from tqdm.auto import tqdm

from ..errors import InvalidInputError, SamplerError
from ..stats.mcmc import ess as _ess
from .exact import EXACT_MAX_DIM, SliceTriangulation
from ..kernels.hit_and_run import run_chain, run_local_chain, seed_kernel_rng
from .rounding import round_affine, round_slice
from .billiard import sample_billiard
from .rhmc import sample_rhmc
from .sparse_sampler import GLOBAL_MOVES, sample_sparse

METHODS = ("auto", "exact", "factorised", "rounded", "local", "rhmc", "billiard", "plain")
#: Clusters with prescribed boundary forces and at least this many force degrees of freedom (and
#: every sparse-basis cluster) sample under 'auto' with rhmc: on 175 grains (dof 393) of the 55.5 Pa
#: packing rhmc gave 1.6x the worst grain's share ESS/s of the local sampler and split R-hat <=
#: 1.04 (local: 2.24); on 15 grains (dof 41) the local sampler was 7x faster than rhmc. Free-boundary
#: clusters (slice dimension >= 1, no cap) take the billiard walk at every size: 5.1x the local
#: sampler's worst-grain share ESS/s on 15 grains, 360x on 175 (benchmarks/RESULTS.md).
RHMC_MIN_DOF = 300
_CHUNK = 1 << 15


@dataclass
class ForceSamples:
    """Samples of contact forces (rows = samples, chains concatenated in order).

    For a cluster, ``pressure`` is the total sum_i p_i over its grains (internal contacts count
    twice) and ``grain_pressure`` holds each grain's p_i.
    """

    normal: np.ndarray                 # (n, z) normal force magnitudes f_j
    tangential: np.ndarray | None      # (n, z, d) tangential force vectors t_j, None if mu = 0
    pressure: np.ndarray               # (n,) p = sum_j f_j
    chains: int
    seconds: float                     # sampling wall time (set-up excluded, see setup_seconds)
    setup_seconds: float
    method: str
    alpha: float
    dof: int
    thin: int
    steps: int                         # hit-and-run steps taken, pilot and burn-in included
    seed: int | None
    ess: dict = field(default_factory=dict)
    grain_pressure: np.ndarray | None = None   # (n, grains) per-grain pressures (clusters only)

    @property
    def n(self) -> int:
        return self.pressure.shape[0]

    @property
    def ratios(self) -> np.ndarray:
        """Slice coordinates f_j / p, shape (n, z)."""
        return self.normal / self.pressure[:, None]

    def per_chain(self, values: np.ndarray) -> np.ndarray:
        """Reshape per-sample values (n, ...) to (chains, n / chains, ...)."""
        return values.reshape((self.chains, -1) + values.shape[1:])


def _check_positive(name, value, allow_none=False):
    if value is None and allow_none:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise InvalidInputError(f"{name} must be finite and > 0, got {value!r}")
    return v


class ForceEnsemble:
    """Base of SingleGrain and Cluster: subclasses set ``cone``, ``interior``, ``f_max``,
    ``setup_seconds`` and call ``_init_caches()``."""

    cone = None
    interior = None
    f_max = None

    def _init_caches(self):
        self._rounding = None
        self._triangulation = None

    @property
    def z(self) -> int:
        return self.cone.z

    @property
    def d(self) -> int:
        return self.cone.d

    @property
    def dof(self) -> int:
        """Dimension of the force cone: z - d frictionless, 3z - 6 (3D) or 2z - 3 (2D) frictional."""
        return self.cone.dof

    @property
    def t_star(self) -> float:
        return self.interior.t_star

    def rounding(self, seed: int = 0):
        """(directions, start points) of the rounded slice (of the affine set for prescribed
        boundary forces), computed once."""
        if self._rounding is None:
            t0 = time.perf_counter()
            rounder = round_affine if self.cone.affine else round_slice
            self._rounding = rounder(self.cone, self.interior.x, seed)
            self.setup_seconds += time.perf_counter() - t0
        return self._rounding

    def triangulation(self) -> SliceTriangulation:
        """Triangulation of the frictionless slice (exact sampler), computed once per grain."""
        if self._triangulation is None:
            t0 = time.perf_counter()
            self._triangulation = SliceTriangulation(self.cone)
            self.setup_seconds += time.perf_counter() - t0
        return self._triangulation

    def _local_pays(self) -> bool:
        """Clusters: local moves pay when a grain's neighbourhood is a small part of the cluster
        (on a 15-grain cluster the dense rows alone gave 2.6x the worst-grain ESS/s, on 86 grains
        local moves gave 9x; benchmarks/cluster.py)."""
        lm = self.local_moves()
        return lm.n > 0 and lm.mean_support < 0.25 * self.cone.z

    def _large_cluster_method(self):
        """auto on large clusters: the billiard walk on slices (free boundaries), rhmc on affine
        sets (prescribed boundary forces)."""
        return "rhmc" if self.cone.affine else "billiard"

    def method_for(self, method: str = "auto") -> str:
        """The sampler ``sample(method=method)`` runs on this grain or cluster (resolves 'auto';
        raises InvalidInputError where ``sample`` would)."""
        return self._resolve_method(method)

    def _resolve_method(self, method):
        if method not in METHODS:
            raise InvalidInputError(f"method must be one of {METHODS}, got {method!r}")
        if method == "billiard" and self.cone.affine:
            raise InvalidInputError("the billiard sampler runs on the slice of free-boundary "
                                    "clusters; with prescribed boundary forces use method='rhmc'")
        if method in ("local", "rhmc", "billiard") and self.cone.single:
            raise InvalidInputError(f"the {method} sampler is for clusters; a single grain has "
                                    "exact and factorised samplers (use method='auto')")
        if self.cone.sparse:
            if method not in ("auto", "local", "rhmc", "billiard"):
                raise InvalidInputError(
                    f"this cluster has no dense null-space basis (basis='sparse', {self.cone.m} "
                    f"force variables): only the local, rhmc and billiard samplers run on it, "
                    f"got method={method!r}")
            return self._large_cluster_method() if method == "auto" else method
        if method == "auto":
            if not self.cone.single and self.f_max is None and not self.cone.affine and self.dof >= 2:
                return "billiard"
            if not self.cone.single and self.f_max is None and self.dof >= RHMC_MIN_DOF:
                return self._large_cluster_method()
            if not self.cone.single and self.f_max is None and self._local_pays():
                return "local"
            if self.f_max is not None or self.cone.affine:
                return "rounded"
            small = (self.cone.single and not self.cone.frictional
                     and self.dof - 1 <= EXACT_MAX_DIM)
            return "exact" if small else "factorised"
        if method == "local" and self.f_max is not None:
            raise InvalidInputError("the local sampler needs scale invariance (no force cap); use "
                                    "method='rounded' or 'plain'")
        if method in ("exact", "factorised") and (self.f_max is not None or self.cone.affine):
            raise InvalidInputError(f"the {method} sampler needs scale invariance (no cap, no "
                                    "prescribed forces); use method='rounded' or 'plain'")
        if method == "exact" and (self.cone.frictional or not self.cone.single):
            raise InvalidInputError("the exact sampler needs a single grain's polytope slice "
                                    "(mu = 0); otherwise use method='factorised'")
        return method

    def sample(self, alpha: float, n: int, *, seed=None, chains: int = 1, progress: bool = False,
               method: str = "auto", thin: int | None = None, burn: int | None = None,
               direction: str = "coordinate", total_pressure: float | None = None,
               global_moves: int | None = None, checkpoint=None) -> ForceSamples:
        """Draw ``n`` samples (split equally over ``chains``) at angoricity 1/``alpha``.

        ``total_pressure``: microcanonical at fixed total p instead (cones without a cap or
        prescribed forces, sampled by the factorised or local samplers: the uniform slice scaled
        to p; alpha then only sets the units of the chain).

        ``thin``: steps between stored samples (default: one sweep, dof steps; for the local
        sampler: sweeps, default 1; for rhmc: trajectories, default 1). ``burn``: stored
        samples discarded per chain (default: 10% of n per chain, at least 50; rhmc: at least
        20, during which its step size adapts; billiard: 20%, at least 40, during which its
        metric is re-rounded). For rhmc and billiard ``thin`` counts trajectories or paths
        (default 1). ``method='rhmc'``: Riemannian HMC in the barrier
        metric (``rhmc``; clusters, dense or sparse basis). ``direction``:
        'coordinate' (a random rounded coordinate per step) or 'gaussian' (random direction).
        ``global_moves``: the local sampler of sparse clusters (``basis='sparse'``,
        ``method='local'``): projected Gaussian moves per sweep (default
        ``sparse_sampler.GLOBAL_MOVES``). ``method='billiard'``: the billiard walk on the slice
        (``billiard``; free-boundary clusters). ``method='auto'`` is billiard on free-boundary
        clusters (dof >= 2, no cap) and rhmc with prescribed boundaries on sparse clusters and on
        clusters with ``RHMC_MIN_DOF`` or more degrees of freedom (``method_for`` says which).
        ``checkpoint``: rhmc and billiard only, a file the run saves itself to every few minutes
        and resumes from (``chains.run_chains``).
        Same seed, same arguments: bitwise the same samples.
        """
        alpha = _check_positive("alpha", alpha)
        if int(n) != n or n < 1:
            raise InvalidInputError(f"n must be a positive integer, got {n!r}")
        if int(chains) != chains or chains < 1 or n % chains:
            raise InvalidInputError(f"chains must be a positive integer dividing n={n}, got {chains!r}")
        if direction not in ("coordinate", "gaussian"):
            raise InvalidInputError(f"direction must be 'coordinate' or 'gaussian', got {direction!r}")
        if (thin is not None and (int(thin) != thin or thin < 1)) or \
                (burn is not None and (int(burn) != burn or burn < 0)):
            raise InvalidInputError(f"thin must be >= 1 and burn >= 0 (integers), got thin={thin}, burn={burn}")
        method = self._resolve_method(method)
        if method in ("local", "rhmc", "billiard") and direction != "coordinate":
            raise InvalidInputError(f"the {method} sampler chooses its own directions: leave "
                                    "direction='coordinate' (the default)")
        if total_pressure is not None:
            total_pressure = _check_positive("total_pressure", total_pressure)
            if method not in ("factorised", "local", "rhmc", "billiard") or self.cone.affine:
                raise InvalidInputError("fixed total pressure needs the factorised, local, rhmc or "
                                        "billiard sampler on a cone (no cap, no prescribed boundary "
                                        f"forces); got method={method!r}")
        if global_moves is not None and (not self.cone.sparse or method != "local"
                                         or int(global_moves) != global_moves or global_moves < 1):
            raise InvalidInputError("global_moves is for sparse clusters' local sampler "
                                    "(basis='sparse', method='local') and must be an integer >= 1, "
                                    f"got {global_moves!r} with method={method!r}")
        if checkpoint is not None and method not in ("rhmc", "billiard"):
            raise InvalidInputError("checkpoint is for method='rhmc' or 'billiard' (long runs), got "
                                    f"method={method!r}")
        n, chains = int(n), int(chains)
        per_chain = n // chains
        ss = np.random.SeedSequence(seed)
        setup_seed, *chain_seeds = [int(s.generate_state(1)[0]) for s in ss.spawn(chains + 1)]
        k = self.dof
        if method in ("rhmc", "billiard"):
            run = sample_rhmc if method == "rhmc" else sample_billiard
            x, seconds, setup, steps, refused, chains_info = run(
                self, alpha, n, chains, ss, chain_seeds, thin, burn, progress, total_pressure,
                checkpoint=None if checkpoint is None else str(checkpoint))
            # stuck: refused trajectories or paths (left the cones, no convergence, too many
            # reflections) per trajectory or path; steps: integrator steps or reflections
            out = self._package(x, chains, seconds, self.setup_seconds + setup, method, alpha,
                                1 if thin is None else int(thin), steps, seed, refused,
                                attempts=sum(c["trajectories"] for c in chains_info))
            out.ess[f"{method}_chains"] = chains_info
            return out
        if self.cone.sparse:
            moves = GLOBAL_MOVES if global_moves is None else int(global_moves)
            x, seconds, setup, steps, stuck = sample_sparse(
                self, alpha, n, chains, ss, chain_seeds, thin, burn, progress, moves, total_pressure)
            return self._package(x, chains, seconds, self.setup_seconds + setup, "local", alpha,
                                 1 if thin is None else int(thin), steps, seed, stuck)
        if method == "exact":
            return self._sample_exact(alpha, n, chains, ss, seed)
        t_setup = time.perf_counter()
        q_dirs, pilot = self.rounding(setup_seed)
        fmax = np.inf if self.f_max is None else self.f_max * alpha
        cone = self.cone
        pweights = np.zeros(0)
        local = None
        if method == "local":
            local = self.local_moves()
            directions = q_dirs
            rates = q_dirs @ cone.c if cone.affine else np.zeros(len(q_dirs))
            if not cone.affine:
                pweights = cone.c[:cone.z].copy()
        elif method == "factorised":
            directions, rates, pweights = q_dirs, np.zeros(len(q_dirs)), cone.c[:cone.z].copy()
        elif method == "rounded" and not cone.affine:
            u0 = self.interior.x
            directions = np.vstack([u0[None, :], math.sqrt(k) * q_dirs])
            rates = directions @ cone.c
        elif method == "rounded":
            directions, rates = q_dirs, q_dirs @ cone.c
        else:
            directions = cone.null.T.copy()
            rates = directions @ cone.c
        anchor = cone.anchor * alpha if cone.affine else np.zeros(cone.m)
        if thin is None:
            thin = 1 if local is not None else max(1, len(directions))
        burn = max(50, per_chain // 10) if burn is None else int(burn)
        setup = time.perf_counter() - t_setup
        t0 = time.perf_counter()
        scale_free = method == "factorised" or (local is not None and not cone.affine)
        rng_p = np.random.default_rng(ss.spawn(1)[0]) if scale_free else None
        stored = np.empty((n, self.cone.m))
        stuck = 0
        bar = tqdm(total=n, disable=not progress, desc=f"{method} dof={k}", unit="sample")
        for c in range(chains):
            x = self._start(pilot, c, method, k, fmax, alpha)
            seed_kernel_rng(chain_seeds[c])
            block = stored[c * per_chain:(c + 1) * per_chain]
            todo = [(None, burn)] + [(i, min(_CHUNK, per_chain - i)) for i in range(0, per_chain, _CHUNK)]
            for start, size in todo:
                if local is not None:
                    out = np.empty((size, self.cone.m)) if start is None else block[start:start + size]
                    stuck += run_local_chain(x, local.cptr, local.con, local.blk, local.rates,
                                             directions, rates, cone.z, max(cone.d - 1, 1), cone.mu,
                                             fmax, size, thin, cone.null, anchor, pweights, out)
                    if start is not None:
                        bar.update(size)
                    continue
                if len(directions) == 0:   # dof 1: the slice is one point
                    if start is not None:
                        block[start:start + size] = x
                    continue
                out = np.empty((size, self.cone.m)) if start is None else block[start:start + size]
                stuck += run_chain(x, directions, rates, cone.z, max(cone.d - 1, 1), cone.mu, fmax,
                                   size, thin, direction == "coordinate", cone.null, anchor,
                                   pweights, out)
                if start is not None:
                    bar.update(size)
        bar.close()
        if scale_free:
            p = rng_p.gamma(k, 1.0, size=n) if total_pressure is None else np.full(n, total_pressure * alpha)
            stored *= p[:, None]
        if not np.all(np.isfinite(stored)):
            raise SamplerError("hit-and-run produced non-finite forces; report this grain's normals")
        stored /= alpha
        seconds = time.perf_counter() - t0
        steps = (burn + per_chain) * thin * chains
        if local is not None:
            steps *= local.n + len(directions)
        return self._package(stored, chains, seconds, self.setup_seconds + setup, method, alpha,
                             thin, steps, seed, stuck)

    def _package(self, x, chains, seconds, setup, method, alpha, thin, steps, seed, stuck=0,
                 attempts=None):
        """ForceSamples from stored points x (n, m) in force units; ``stuck`` of ``attempts``
        moves (default: ``steps``) did not move."""
        f, t = self.cone.split(x)
        samples = ForceSamples(f.copy(), t, x[:, :self.cone.z] @ self.cone.c[:self.cone.z], chains,
                               seconds, setup, method, alpha, self.dof, thin, steps, seed)
        samples.ess = _summary_ess(samples)
        samples.ess["stuck_fraction"] = stuck / max(steps if attempts is None else attempts, 1)
        return samples

    def _sample_exact(self, alpha, n, chains, ss, seed):
        tri = self.triangulation()
        t0 = time.perf_counter()
        rng = np.random.default_rng(ss)
        x = tri.sample(n, rng)
        x *= rng.gamma(self.dof, 1.0 / alpha, size=n)[:, None]
        seconds = time.perf_counter() - t0
        return self._package(x, chains, seconds, self.setup_seconds, "exact", alpha, 1, 0, seed)

    def _start(self, pilot, chain, method, k, fmax, alpha):
        """Chain start: a start point (distinct per chain), scaled for cone methods."""
        x = pilot[(len(pilot) - 1 - chain * max(1, len(pilot) // 8)) % len(pilot)].copy()
        if self.cone.affine:
            return x * alpha
        if method not in ("factorised", "local"):
            fmax_x = x[:self.z].max()
            x *= min(float(k), 0.5 * fmax / fmax_x) if np.isfinite(fmax) else float(k)
        return x


def _summary_ess(s: ForceSamples) -> dict:
    """ESS of p, of u = f_1/p, and the smallest over all f_j/p (multi-chain estimator)."""
    def one(v):
        try:
            return float(_ess(s.per_chain(v)))
        except InvalidInputError:      # a constant: determined exactly (e.g. a one-point slice)
            return float(v.shape[0])
    ratios = s.ratios
    out = {"pressure": one(s.pressure), "f1_over_p": one(ratios[:, 0])}
    out["min_f_over_p"] = min(one(ratios[:, j]) for j in range(ratios.shape[1]))
    return out
