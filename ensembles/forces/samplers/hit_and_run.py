"""Hit-and-run samplers of a dense cone (one grain, or a cluster with a dense null-space basis).

Every move is drawn exactly from the density along its chord (a truncated exponential; uniform
on the slice), in one numba kernel call per chunk of samples (``ensembles.kernels.hit_and_run``).

- ``factorised``: p ~ Gamma(dof, 1/alpha) exactly and independently of u = x / p, which is
  uniform on the slice {p = 1}; u by hit-and-run in the slice's rounded coordinates.
- ``rounded``: hit-and-run on the cone in coordinates (p, p w), w the rounded slice coordinates
  (with a cap f_j <= f_max); on an affine set (prescribed boundary forces) in its Dikin-rounded
  coordinates.
- ``plain``: hit-and-run in orthonormal null-space coordinates (the textbook method; it
  stagnates on near-degenerate grains and is kept as a reference).
- ``local`` on a dense cluster (``local``) runs through the same loop with sparse local moves.

Rounding (``rounding``): frictionless single-grain slices from the covariance of their vertices,
otherwise the Dikin ellipsoid at the analytic centre checked and refined by a pilot chain;
computed once per model (its ``cache``).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from tqdm.auto import tqdm

from ...errors import InvalidInputError, SamplerError
from ...kernels.hit_and_run import run_chain, run_local_chain, run_slice_chain, seed_kernel_rng
from ..rounding import round_affine, round_slice

_CHUNK = 1 << 15


@dataclass(frozen=True)
class HitAndRunOptions:
    """``direction``: 'coordinate' (the rounded coordinates in turn, a systematic scan: twice the
    ESS per step of random ones) or 'gaussian' (a random direction per step)."""

    direction: str = "coordinate"

    def __post_init__(self):
        if self.direction not in ("coordinate", "gaussian"):
            raise InvalidInputError(f"direction must be 'coordinate' or 'gaussian', got "
                                    f"{self.direction!r}")


def rounding(model, seed: int = 0):
    """(directions, start points) of the rounded slice (of the affine set for prescribed
    boundary forces), computed once per model; its time counts in ``model.setup_seconds``."""
    if "rounding" not in model.cache:
        t0 = time.perf_counter()
        rounder = round_affine if model.cone.affine else round_slice
        model.cache["rounding"] = rounder(model.cone, model.interior.x, seed)
        model.setup_seconds += time.perf_counter() - t0
    return model.cache["rounding"]


def _moves(model, method, q_dirs, k):
    """Directions, their pressure rates, and the slice weights (empty: no rescaling)."""
    cone = model.cone
    if method in ("local", "factorised"):
        rates = q_dirs @ cone.c if cone.affine else np.zeros(len(q_dirs))
        pweights = np.zeros(0) if cone.affine else cone.c[:cone.z].copy()
        return q_dirs, rates, pweights
    if method == "rounded" and not cone.affine:
        directions = np.vstack([model.interior.x[None, :], math.sqrt(k) * q_dirs])
        return directions, directions @ cone.c, np.zeros(0)
    directions = q_dirs if method == "rounded" else cone.null.T.copy()
    return directions, directions @ cone.c, np.zeros(0)


def _start(model, pilot, chain, method, k, fmax, alpha):
    """Chain start: a start point (distinct per chain), scaled for cone methods."""
    x = pilot[(len(pilot) - 1 - chain * max(1, len(pilot) // 8)) % len(pilot)].copy()
    if model.cone.affine:
        return x * alpha
    if method not in ("factorised", "local"):
        fmax_x = x[:model.z].max()
        x *= min(float(k), 0.5 * fmax / fmax_x) if np.isfinite(fmax) else float(k)
    return x


def _run_chunk(cone, local, moves, x, out, thin, fmax, anchor, coordinate, p_block):
    """Advance the chain at ``x`` (in place) by len(out) stored points, ``thin`` moves apart,
    into ``out``, with the kernel of its kind; returns its stuck moves. ``p_block``: the slice
    kernel's values of p for these rows (empty during burn-in), None for the other kernels."""
    directions, rates, pweights = moves
    size, width = len(out), max(cone.d - 1, 1)
    if local is not None:
        return run_local_chain(x, local.cptr, local.con, local.blk, local.rates, directions,
                               rates, cone.z, width, cone.mu, fmax, size, thin, cone.null, anchor,
                               pweights, out)
    if len(directions) == 0:   # dof 1: the slice is one point
        out[:] = x
        return 0
    if p_block is not None:
        return run_slice_chain(x, directions, cone.z, width, cone.mu, size, thin, cone.null,
                               pweights, p_block, out)
    return run_chain(x, directions, rates, cone.z, width, cone.mu, fmax, size, thin, coordinate,
                     cone.null, anchor, pweights, out)


def sample(model, method, alpha, n, chains, ss, setup_seed, chain_seeds, thin, burn, progress,
           total_pressure, options):
    """Kernel chains of ``method`` (factorised, rounded, plain, or local on a dense cluster).
    Returns (stored points in force units, seconds, set-up seconds, thin, steps, stuck moves)."""
    options = options or HitAndRunOptions()
    q_dirs, pilot = rounding(model, setup_seed)     # its time is in model.setup_seconds
    t_setup = time.perf_counter()
    fmax = np.inf if model.f_max is None else model.f_max * alpha
    cone, k = model.cone, model.dof
    local = model.local_moves() if method == "local" else None
    directions, rates, pweights = _moves(model, method, q_dirs, k)
    anchor = cone.anchor * alpha if cone.affine else np.zeros(cone.m)
    per_chain = n // chains
    if thin is None:
        thin = 1 if local is not None else max(1, len(directions))
    burn = max(50, per_chain // 10) if burn is None else int(burn)
    setup = time.perf_counter() - t_setup
    t0 = time.perf_counter()
    scale_free = method == "factorised" or (local is not None and not cone.affine)
    rng_p = np.random.default_rng(ss.spawn(1)[0]) if scale_free else None
    p = None
    if scale_free:   # p is drawn apart (its own generator), so drawing it first changes nothing
        p = rng_p.gamma(k, 1.0, size=n) if total_pressure is None else np.full(n, total_pressure * alpha)
    # the factorised coordinate chain: its own kernel, which also stores p u (bitwise run_chain's)
    slice_kernel = (method == "factorised" and not cone.affine and options.direction == "coordinate"
                    and not np.isfinite(fmax) and not np.any(rates))
    no_scale = np.zeros(0)
    stored = np.empty((n, cone.m))
    stuck = 0
    bar = tqdm(total=n, disable=not progress, desc=f"{method} dof={k}", unit="sample")
    for c in range(chains):
        x = _start(model, pilot, c, method, k, fmax, alpha)
        seed_kernel_rng(chain_seeds[c])
        block = stored[c * per_chain:(c + 1) * per_chain]
        todo = [(None, burn)] + [(i, min(_CHUNK, per_chain - i)) for i in range(0, per_chain, _CHUNK)]
        for start, size in todo:
            out = np.empty((size, cone.m)) if start is None else block[start:start + size]
            p_block = None
            if slice_kernel:
                lo_row = c * per_chain + (0 if start is None else start)
                p_block = no_scale if start is None else p[lo_row:lo_row + size]
            stuck += _run_chunk(cone, local, (directions, rates, pweights), x, out, thin, fmax,
                                anchor, options.direction == "coordinate", p_block)
            if start is not None:
                bar.update(size)
    bar.close()
    if scale_free and not (slice_kernel and len(directions)):
        stored *= p[:, None]
    if not np.all(np.isfinite(stored)):
        raise SamplerError("hit-and-run produced non-finite forces; report this grain's normals")
    if alpha != 1.0:    # x / 1 is x: skipping the pass changes no bit
        stored /= alpha
    seconds = time.perf_counter() - t0
    steps = (burn + per_chain) * thin * chains
    if local is not None:
        steps *= local.n + len(directions)
    return stored, seconds, setup, thin, steps, stuck
