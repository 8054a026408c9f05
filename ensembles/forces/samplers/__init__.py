"""Samplers of the force network ensemble: one module each, one entry point, one rule for 'auto'.

Every hit-and-run and billiard move is drawn exactly from the density exp(-alpha p) along its
line or path (rhmc: an implicit integrator solved to 1e-8 with a Metropolis test, approximately
exact; see its module), in units where alpha = 1 (so force scales over many decades are alike):

| method | module | for | what |
|---|---|---|---|
| ``exact`` | ``exact`` | frictionless grain, no cap, slice dim <= 4 (<= 8 from 1e5 samples) | iid: p ~ Gamma(dof), u uniform from a triangulation of the slice |
| ``factorised`` | ``hit_and_run`` | cones without a cap | p ~ Gamma(dof) exactly, u by hit-and-run on the rounded slice |
| ``rounded`` | ``hit_and_run`` | a cap f_j <= f_max, or prescribed boundary forces | hit-and-run on the cone (or affine set) in rounded coordinates |
| ``plain`` | ``hit_and_run`` | never by 'auto' | hit-and-run in orthonormal null-space coordinates (a reference) |
| ``local`` | ``local`` | small prescribed-boundary clusters; sparse clusters | sparse moves of each grain's neighbourhood, then dense rows (or projected Gaussians) |
| ``billiard`` | ``billiard`` | free-boundary clusters | billiard walk on the slice, metric re-rounded in burn-in; p ~ Gamma(dof) |
| ``rhmc`` | ``rhmc`` | prescribed boundaries, dof >= ``RHMC_MIN_DOF`` | Riemannian HMC in the barrier metric |
| ``conditioned`` | ``conditioned`` | ``constraints=`` given | hit-and-run on the cone cut by cvxpy constraints (``forces.conditioning``) |

The chain samplers (``billiard``, ``rhmc``) follow the chains protocol (``chains.run_chains``:
a chain object with ``step``, ``end_adaptation``, ``state``/``restart`` and ``summary``; long
runs checkpoint and resume). Each sampler has its own options object (``OPTIONS[method]``),
passed as ``sample(..., options=...)``.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ...errors import InvalidInputError
from ..samples import ForceSamples, package

METHODS = ("auto", "exact", "factorised", "rounded", "local", "rhmc", "billiard", "plain",
           "conditioned")
#: Clusters with prescribed boundary forces and at least this many force degrees of freedom (and
#: every sparse-basis cluster) sample under 'auto' with rhmc: on 175 grains (dof 393) of the 55.5 Pa
#: packing rhmc gave 1.6x the worst grain's share ESS/s of the local sampler and split R-hat <=
#: 1.04 (local: 2.24); on 15 grains (dof 41) the local sampler was 7x faster than rhmc
#: (records/benchmarks/RESULTS.md).
RHMC_MIN_DOF = 300
#: The exact sampler is chosen automatically up to this slice dimension (dof - 1), and up to
#: ``EXACT_LARGE_DIM`` for runs of at least ``EXACT_LARGE_MIN_SAMPLES`` samples, where its
#: triangulation pays: frictionless z = 10 / 12 typical grains (slice dimension 6 / 8), ESS of f_1/p
#: per second of set-up + sampling, exact over factorised 0.27 / 0.29 at 1e3 samples, 0.71 / 0.77
#: at 1e4, 2.9 / 3.3 at 1e5, 1.9 / 6.7 at 1e6; z = 8 (dimension 4) 0.84 at 1e3 and 1.4 at 1e4
#: (median of 3 grains, 2026-12-17, shared machine; z <= 12 is the steric limit in 3D).
EXACT_MAX_DIM = 4
EXACT_LARGE_DIM = 8
EXACT_LARGE_MIN_SAMPLES = 100_000


def options_class(method: str):
    """The options dataclass of ``method`` (None for the exact sampler, which has none)."""
    if method in ("factorised", "rounded", "plain"):
        from .hit_and_run import HitAndRunOptions
        return HitAndRunOptions
    if method == "local":
        from .local import LocalOptions
        return LocalOptions
    if method == "billiard":
        from .billiard import BilliardOptions
        return BilliardOptions
    if method == "rhmc":
        from .rhmc import RHMCOptions
        return RHMCOptions
    return None


def _local_pays(model) -> bool:
    """Clusters: local moves pay when a grain's neighbourhood is a small part of the cluster
    (on a 15-grain cluster the dense rows alone gave 2.6x the worst-grain ESS/s, on 86 grains
    local moves gave 9x; benchmarks/cluster.py)."""
    lm = model.local_moves()
    return lm.n > 0 and lm.mean_support < 0.25 * model.cone.z


def _exact_pays(model, n) -> bool:
    """A frictionless single grain's slice is small enough to triangulate for ``n`` samples
    (``EXACT_MAX_DIM``, ``EXACT_LARGE_DIM``; n None: the small-dimension rule only)."""
    dim = model.dof - 1
    try:               # a bad n is refused by sample()'s checks, after the choice
        long_run = n is not None and float(n) >= EXACT_LARGE_MIN_SAMPLES
    except (TypeError, ValueError):
        long_run = False
    return dim <= EXACT_MAX_DIM or (long_run and dim <= EXACT_LARGE_DIM)


def _auto(model, n=None) -> str:
    """The rule of 'auto', in order: a free-boundary cluster (dof >= 2, no cap) takes the billiard
    walk (5.1x the local sampler's worst-grain share ESS/s on 15 grains, 360x on 175), sparse or
    dense; a prescribed-boundary cluster that is sparse or has dof >= RHMC_MIN_DOF takes rhmc; other
    prescribed-boundary clusters take local where a neighbourhood is a small part of the
    cluster, else rounded; a cap or an affine set takes rounded; a frictionless single grain
    with a slice of dimension <= EXACT_MAX_DIM (<= EXACT_LARGE_DIM for n >=
    EXACT_LARGE_MIN_SAMPLES samples) takes exact; everything else factorised."""
    cone, single, cap = model.cone, model.cone.single, model.f_max is not None
    if not single and not cap and not cone.affine and model.dof >= 2:
        return "billiard"
    if not single and not cap and model.dof >= RHMC_MIN_DOF:
        return "rhmc"
    if not single and not cap and _local_pays(model):
        return "local"
    if cap or cone.affine:
        return "rounded"
    return "exact" if single and not cone.frictional and _exact_pays(model, n) else "factorised"


def choose(model, method: str = "auto", constraints=None, n=None) -> str:
    """The sampler ``sample(model, n, method=method, constraints=...)`` runs (resolves 'auto';
    raises InvalidInputError where ``sample`` would). ``n``: the number of samples (the exact
    sampler's triangulation pays on larger slices for long runs); None: the rule for any n."""
    cone = model.cone
    if method not in METHODS:
        raise InvalidInputError(f"method must be one of {METHODS}, got {method!r}")
    if constraints or method == "conditioned":
        if method not in ("auto", "conditioned") or not constraints:
            raise InvalidInputError("constraints= runs the conditioned sampler (method='auto' or "
                                    f"'conditioned', with a non-empty list); got method={method!r}")
        if cone.sparse:
            raise InvalidInputError("the conditioned sampler needs a dense null-space basis: "
                                    "build the cluster with basis='dense' (up to "
                                    "cluster.MAX_DENSE_VARIABLES force variables)")
        return "conditioned"
    if method == "billiard" and cone.affine:
        raise InvalidInputError("the billiard sampler runs on the slice of free-boundary "
                                "clusters; with prescribed boundary forces use method='rhmc'")
    if method in ("local", "rhmc", "billiard") and cone.single:
        raise InvalidInputError(f"the {method} sampler is for clusters; a single grain has "
                                "exact and factorised samplers (use method='auto')")
    if cone.sparse and method not in ("auto", "local", "rhmc", "billiard"):
        raise InvalidInputError(
            f"this cluster has no dense null-space basis (basis='sparse', {cone.m} force "
            f"variables): only the local, rhmc and billiard samplers run on it, got "
            f"method={method!r}")
    if method == "auto":
        return ("rhmc" if cone.affine else "billiard") if cone.sparse else _auto(model, n)
    if method == "local" and model.f_max is not None:
        raise InvalidInputError("the local sampler needs scale invariance (no force cap); use "
                                "method='rounded' or 'plain'")
    if method in ("exact", "factorised") and (model.f_max is not None or cone.affine):
        raise InvalidInputError(f"the {method} sampler needs scale invariance (no cap, no "
                                "prescribed forces); use method='rounded' or 'plain'")
    if method == "exact" and (cone.frictional or not cone.single):
        raise InvalidInputError("the exact sampler needs a single grain's polytope slice "
                                "(mu = 0); otherwise use method='factorised'")
    return method


def model_conditions(model, constraints):
    """The compiled constraints of ``model`` (``forces.conditioning``), its force cap f_max
    (if any) added as f_c <= f_max."""
    from ..conditioning import compile_constraints
    cond = compile_constraints(model.force_variables(), list(constraints))
    if model.f_max is None:
        return cond
    cap = np.zeros((model.z, model.cone.m))
    cap[np.arange(model.z), np.arange(model.z)] = 1.0
    return dataclasses.replace(cond, G=np.vstack([cond.G, cap]),
                               h=np.concatenate([cond.h, np.full(model.z, model.f_max)]))


def _positive(name, value):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise InvalidInputError(f"{name} must be finite and > 0, got {value!r}")
    return v


def _whole(v) -> bool:
    """v is a whole number (an int, or a float or numpy number equal to one), not a bool."""
    try:
        return not isinstance(v, (bool, str)) and math.isfinite(v) and int(v) == v
    except (TypeError, ValueError):
        return False


def _check(model, method, n, chains, thin, burn, total_pressure, checkpoint, options):
    if not _whole(n) or n < 1:
        raise InvalidInputError(f"n must be a positive integer, got {n!r}")
    if not _whole(chains) or chains < 1 or n % chains:
        raise InvalidInputError(f"chains must be a positive integer dividing n={n}, got {chains!r}")
    if (thin is not None and (not _whole(thin) or thin < 1)) or \
            (burn is not None and (not _whole(burn) or burn < 0)):
        raise InvalidInputError(f"thin must be >= 1 and burn >= 0 (integers), got thin={thin}, burn={burn}")
    if method == "conditioned" and total_pressure is not None:
        raise InvalidInputError("fixed total pressure with constraints: add it as a constraint "
                                "(v.pressure == P) instead")
    if total_pressure is not None:
        total_pressure = _positive("total_pressure", total_pressure)
        if method not in ("factorised", "local", "rhmc", "billiard") or model.cone.affine:
            raise InvalidInputError("fixed total pressure needs the factorised, local, rhmc or "
                                    "billiard sampler on a cone (no cap, no prescribed boundary "
                                    f"forces); got method={method!r}")
    if checkpoint is not None and method not in ("rhmc", "billiard"):
        raise InvalidInputError("checkpoint is for method='rhmc' or 'billiard' (long runs), got "
                                f"method={method!r}")
    cls = options_class(method)
    if options is not None and (cls is None or not isinstance(options, cls)):
        want = "no options" if cls is None else f"a {cls.__name__}"
        raise InvalidInputError(f"the {method} sampler takes {want}, got {type(options).__name__}"
                                f" (ensembles.forces.samplers.options_class({method!r}))")
    if method == "local" and options is not None and not model.cone.sparse \
            and options != cls():
        raise InvalidInputError("global_moves is for sparse clusters' local sampler "
                                "(basis='sparse'); a dense cluster moves along its rounded rows")
    return total_pressure


def sample(model, alpha, n, *, seed=None, chains: int = 1, progress: bool = False,
           method: str = "auto", thin: int | None = None, burn: int | None = None,
           total_pressure: float | None = None, checkpoint=None, options=None,
           constraints=None) -> ForceSamples:
    """Draw ``n`` samples of ``model`` (a SingleGrain or Cluster), split equally over
    ``chains``, at angoricity 1/``alpha``, with the sampler ``method`` (``choose``).

    ``thin``: moves between stored samples (hit-and-run: default one sweep, dof moves; local:
    sweeps, default 1; billiard and rhmc: paths or trajectories, default 1). ``burn``: stored
    samples discarded per chain (default 10% of n per chain, at least 50; rhmc at least 20,
    during which its step size adapts; billiard 20%, at least 40, during which its metric is
    re-rounded). ``total_pressure``: microcanonical at fixed total p instead (cones without a cap
    or prescribed forces; alpha then only sets the chain's units). ``checkpoint``: billiard and
    rhmc, a file the run saves itself to every few minutes and resumes from. ``options``: the
    sampler's own settings (``options_class(method)``). ``constraints``: cvxpy constraints on
    ``model.force_variables()`` (``forces.conditioning``): the ensemble conditioned on them
    (method 'conditioned'). Same seed, same arguments: bitwise the same samples.
    """
    alpha = _positive("alpha", alpha)
    if seed is not None and (not _whole(seed) or seed < 0):
        raise InvalidInputError(f"seed must be None or an integer >= 0, got {seed!r}")
    method = choose(model, method, constraints, n)
    total_pressure = _check(model, method, n, chains, thin, burn, total_pressure, checkpoint,
                            options)
    n, chains = int(n), int(chains)
    ss = np.random.SeedSequence(None if seed is None else int(seed))
    setup_seed, *chain_seeds = [int(s.generate_state(1)[0]) for s in ss.spawn(chains + 1)]
    if method == "conditioned":
        from . import conditioned
        x, seconds, setup, thin, steps, stuck = conditioned.sample(
            model, model_conditions(model, constraints), alpha, n, chains, setup_seed,
            chain_seeds, thin, burn, progress)
        return package(model, x, chains, seconds, model.setup_seconds + setup, method, alpha,
                       thin, steps, seed, stuck)
    if method == "exact":
        from . import exact
        x, seconds = exact.sample(model, alpha, n, ss)
        return package(model, x, chains, seconds, model.setup_seconds, "exact", alpha, 1, 0, seed)
    if method in ("rhmc", "billiard"):
        if method == "rhmc":
            from .rhmc import sample_rhmc as run
        else:
            from .billiard import sample_billiard as run
        x, seconds, setup, steps, refused, chains_info = run(
            model, alpha, n, chains, ss, chain_seeds, thin, burn, progress, total_pressure,
            options=options, checkpoint=None if checkpoint is None else str(checkpoint))
        # refused: trajectories or paths that left the cones, did not converge or reflected
        # too often, per trajectory or path; steps: integrator steps or reflections
        out = package(model, x, chains, seconds, model.setup_seconds + setup, method, alpha,
                      1 if thin is None else int(thin), steps, seed, refused,
                      attempts=sum(c["trajectories"] for c in chains_info))
        out.diagnostics[f"{method}_chains"] = chains_info
        return out
    if model.cone.sparse:
        from .local import sample_sparse
        x, seconds, setup, steps, stuck = sample_sparse(
            model, alpha, n, chains, ss, chain_seeds, thin, burn, progress, total_pressure, options)
        return package(model, x, chains, seconds, model.setup_seconds + setup, "local", alpha,
                       1 if thin is None else int(thin), steps, seed, stuck)
    from . import hit_and_run
    x, seconds, setup, thin, steps, stuck = hit_and_run.sample(
        model, method, alpha, n, chains, ss, setup_seed, chain_seeds, thin, burn, progress,
        total_pressure, None if method == "local" else options)
    return package(model, x, chains, seconds, model.setup_seconds + setup, method, alpha, thin,
                   steps, seed, stuck)
