"""Riemannian Hamiltonian Monte Carlo on a cluster's cone, in the metric of its log barrier.

Why: hit-and-run moves (local or projected) relax the extended self-stress modes diffusively: on
1000+ grains the grains' shares p_i / P hardly move in 10^4 sweeps (records/benchmarks/RESULTS.md).
Hamiltonian trajectories move every force coherently, and with the barrier's Hessian as metric
each step adapts to the contacts close to their cone boundaries.

Target, in units alpha = 1: uniform on the slice {E x = e, x in K} with E = (independent balance
rows; c), e = (0; 1) for free boundaries (the total p ~ Gamma(dof) is drawn exactly afterwards,
as in the factorised sampler), or density exp(-c . x) on {E x = e, x in K} with E the
independent balance rows and e = E anchor for prescribed boundaries.

Geometry (``barrier_metric.BarrierGeometry``): g(x) the barrier Hessian, K(x) = E g^-1 E^T and
Q(x) = g^-1 - g^-1 E^T K^-1 E g^-1, the inverse metric on the constraint set. Hamiltonian
H(x, w) = V(x) + w^T Q(x) w / 2 with V = q . x + (log det g + log det K) / 2 (the log-volume of
the metric restricted to the set, up to a constant), momentum w ~ N(0, g(x)).

Integrator (Kook, Lee, Shen & Vempala, NeurIPS 2022): Strang splitting. V's half steps use its
exact gradient q + tr(Q_j dg_j/dx) / 2, from the contacts' diagonal blocks Q_j of Q (selected
inverse of K's factor, ``ensembles.kernels.ldl``); the kinetic step is the implicit midpoint rule, solved
by fixed-point iteration, each iteration's K(midpoint) system by conjugate gradients
preconditioned with the factor at the step's start. Both pieces are symplectic and the
composition is symmetric, so the exact flow of the scheme is reversible and volume preserving,
and the Metropolis test on the exact H (log det K from the factor) would make the chain exact.

What the code does is close to that, not exactly it (no exactness is claimed):
- the implicit midpoint is solved to FIXED_POINT_TOL (1e-8, relative change of the step), so a
  trajectory is reversible only to that tolerance: integrated back from its end with -w, 13
  trajectories on 13 fcc grains (mu = 0.5, 1.5 time units) returned to within 4.5e-9 (median)
  and 2e-8 (max) of the path length, with |dH + dH_back| <= 1e-6;
- a trajectory that leaves the cones or whose fixed point does not converge is rejected
  (counted in ``rejected``) without the reverse check (integrating back and rejecting unless
  it returns to the start), so where failures are not symmetric between a trajectory and its
  reverse, detailed balance holds only approximately. Such rejections are common at the adapted
  step: 7-16% of trajectories on the dof-3 prescribed-boundary test clusters (step 0.33-0.40),
  11 of 12 at step 0.3 against none at 0.1 on the 13 fcc grains.
The reverse check would cost a second trajectory each time (measured: 0.80 s back for 0.63 s
forward, 2.3x per trajectory) and is not done. What stands in its place is the law checked
against independent references: the slice ratios and grain shares against the dense factorised
chain (free boundaries) and every p_i and f_c against exact rejection draws of exp(-alpha P) on
two dof-3 affine sets (tests/test_rhmc.py), to 5 Monte Carlo standard errors.

The step size adapts during burn-in only (to an acceptance of ``RHMCOptions.target_accept``);
the number of steps per trajectory is drawn uniformly around its ``trajectory_time`` / step size.
"""
from __future__ import annotations

import time

import numpy as np

from dataclasses import dataclass

from ...errors import InvalidInputError, SamplerError
from ..barrier_metric import CG_TOL, BarrierGeometry, CGNotConverged, constraint_rows
from ..cone import to_force_units
from .chains import run_chains, signature

@dataclass(frozen=True)
class RHMCOptions:
    """Settings of Riemannian HMC.

    - ``trajectory_time``: integration time per trajectory (metric units). On a 175-grain
      cluster (dof 393), step 0.1: 10 steps gave share autocorrelation 0.77 between
      trajectories, 40 steps -0.47.
    - ``step_size``: None: start at 0.1 and adapt during burn-in to an acceptance of
      ``target_accept``; a number: that fixed step size, no adaptation.
    - ``restore_above``: an accepted point whose constraint residual |E x - e| / (|E| |x|)
      exceeds this is projected back onto the set (smallest correction in the metric; tests ask
      for 1e-9).
    """

    trajectory_time: float = 3.0
    step_size: float | None = None
    target_accept: float = 0.7
    restore_above: float = 1e-11

    def __post_init__(self):
        for name in ("trajectory_time", "step_size"):
            v = getattr(self, name)
            if v is not None and not (np.isfinite(v) and v > 0):
                raise InvalidInputError(f"{name} must be finite and > 0, got {v!r}")
        if not 0 < self.target_accept < 1:
            raise InvalidInputError(f"target_accept must lie in (0, 1), got {self.target_accept!r}")


#: First step size when it adapts.
STEP_SIZE = 0.1
#: Fixed-point iterations of the implicit midpoint stop at this change of the step, relative
#: (the trajectory is then reversible to ~1e-8 of its length, not exactly: module docstring).
FIXED_POINT_TOL = 1e-8
FIXED_POINT_ITERS = 60
_ANDERSON = 5


def _midpoint_step(geo, pt, w, h):
    """The implicit midpoint step of the kinetic part from the factorised point pt:
    x' = x + h Q(m) (w + w')/2, w' = w + h F(m, Q(m) (w + w')/2), m = (x + x')/2, F the kinetic
    force. Fixed-point iteration with Anderson acceleration (memory ``_ANDERSON``; a
    deterministic function of (x, w), so the step stays reversible to the tolerance).
    Returns (x', w', iterations) or None (a midpoint outside the cones, or no convergence)."""
    x = pt.x
    m = x.size
    u = geo.velocity(pt, w)
    z = pt.z

    def g_map(y, tol):
        nonlocal z
        xn, wn = y[:m] * sx + x, y[m:] * sw + w
        mid = geo.point(0.5 * (x + xn))
        if mid is None:
            return None
        um = geo.velocity(mid, 0.5 * (w + wn), pre=pt, z0=z, tol=tol)
        z = mid.z
        return np.concatenate([h * um / sx, h * geo.kinetic_force(mid, um) / sw])

    dx0, dw0 = h * u, h * geo.kinetic_force(pt, u)
    sx = max(float(np.linalg.norm(dx0)), 1e-300)
    sw = max(float(np.linalg.norm(dw0)), 1e-300)
    y = np.concatenate([dx0 / sx, dw0 / sw])
    dys, dfs = [], []
    f_prev = g_prev = None
    change = 1.0
    for it in range(1, FIXED_POINT_ITERS + 1):
        try:
            # inexact early iterations: the systems need only be solved well below the
            # current change of the step (the last ones to well below the tolerance)
            gy = g_map(y, max(CG_TOL, min(1e-4, 1e-3 * change)))
        except CGNotConverged:
            return None
        if gy is None:
            return None
        f = gy - y
        change = np.linalg.norm(f[:m]) / max(np.linalg.norm(gy[:m]), 1e-300)
        if change < FIXED_POINT_TOL:
            return gy[:m] * sx + x, gy[m:] * sw + w, it
        if f_prev is not None:
            dys.append(gy - g_prev)
            dfs.append(f - f_prev)
            if len(dfs) > _ANDERSON:
                dys.pop(0)
                dfs.pop(0)
        f_prev, g_prev = f, gy
        if dfs:
            df = np.array(dfs).T
            gamma = np.linalg.lstsq(df, f, rcond=None)[0]
            y = gy - np.array(dys).T @ gamma
        else:
            y = gy
    return None


def trajectory(geo, pt, w, h, steps):
    """One trajectory from the factorised point pt with covector w. Returns (end point, its
    covector, H(end) - H(start), fixed-point iterations); end point None: rejected (left the
    cones or did not converge)."""
    h0 = geo.potential(pt) + 0.5 * w @ geo.velocity(pt, w)
    iters = 0
    for _ in range(steps):
        w = w - 0.5 * h * geo.potential_gradient(pt)
        step = _midpoint_step(geo, pt, w, h)
        if step is None:
            return None, None, np.inf, iters
        xn, w, its = step
        iters += its
        pt = geo.point(xn)
        if pt is None or not geo.factorise(pt):
            return None, None, np.inf, iters
        w = w - 0.5 * h * geo.potential_gradient(pt)
    h1 = geo.potential(pt) + 0.5 * w @ geo.velocity(pt, w)
    return pt, w, h1 - h0, iters


class RHMCChain:
    """One chain's state: a factorised point, the step size, counters."""

    def __init__(self, geo, x, options=None):
        options = options or RHMCOptions()
        self.options = options
        step_size = STEP_SIZE if options.step_size is None else options.step_size
        trajectory_time, adaptive = options.trajectory_time, options.step_size is None
        self.geo = geo
        self.adaptive = adaptive
        pt = geo.point(np.asarray(x, dtype=float).copy())
        if pt is None or not geo.factorise(pt):
            raise SamplerError("the RHMC start point is not strictly inside the cones")
        self.pt = pt
        self.h = float(step_size)
        self.time = float(trajectory_time)
        self.trajectories = self.accepted = self.rejected = self.steps = self.iterations = 0
        self._adapt_t = 0
        self._log_h_avg = np.log(self.h)

    def step(self, rng, adapt=False):
        """One trajectory (momentum refreshed), Metropolis-corrected."""
        geo = self.geo
        n_steps = max(1, int(round(self.time / self.h * rng.uniform(0.8, 1.2))))
        w = geo.momentum(self.pt, rng)
        end, _, dh, iters = trajectory(geo, self.pt, w, self.h, n_steps)
        self.trajectories += 1
        self.steps += n_steps
        self.iterations += iters
        accept_prob = 0.0 if end is None or not np.isfinite(dh) else float(min(1.0, np.exp(-dh)))
        if end is None:
            self.rejected += 1
        if rng.random() < accept_prob:
            self.accepted += 1
            self.pt = end
            if geo.residual(end.x) > self.options.restore_above:     # round-off and the CG residuals drift
                restored = geo.restore(self.pt)
                if restored is not None:
                    self.pt = restored
        if adapt and self.adaptive:
            # Robbins-Monro on log h, averaged iterate used after burn-in
            self._adapt_t += 1
            t = self._adapt_t
            log_h = np.log(self.h) + (accept_prob - self.options.target_accept) / (t + 4) ** 0.6
            self.h = float(np.exp(np.clip(log_h, np.log(1e-4), np.log(2.0))))
            self._log_h_avg += (log_h - self._log_h_avg) / t
        return self.pt.x

    @property
    def x(self):
        return self.pt.x

    def end_adaptation(self):
        if self._adapt_t:
            self.h = float(np.exp(np.clip(self._log_h_avg, np.log(1e-4), np.log(2.0))))

    _COUNTERS = ("trajectories", "accepted", "rejected", "steps", "iterations", "_adapt_t",
                 "_log_h_avg", "h")

    def state(self):
        """What a checkpoint needs besides the point (JSON-able)."""
        return {k: getattr(self, k) for k in self._COUNTERS}

    def restart(self, x, state):
        pt = self.geo.point(np.asarray(x, dtype=float).copy())
        if pt is None or not self.geo.factorise(pt):
            raise SamplerError("the checkpointed RHMC point is not strictly inside the cones")
        self.pt = pt
        for k in self._COUNTERS:
            setattr(self, k, state[k])

    def summary(self):
        return {"step_size": self.h, "trajectories": self.trajectories,
                "acceptance": self.accepted / max(self.trajectories, 1),
                "rejected": self.rejected, "steps": self.steps,
                "fixed_point_iterations_per_step": self.iterations / max(self.steps, 1)}


def sample_rhmc(ens, alpha, n, chains, ss, chain_seeds, thin, burn, progress, total_pressure,
                options=None, checkpoint=None):
    """Samples of a cluster ``ens`` by RHMC (module docstring). Returns (stored points in force
    units, seconds, set-up seconds, integrator steps, rejected trajectories, chain summaries).
    ``checkpoint``: a file (.npz) the run saves itself to and resumes from (``chains.run_chains``)."""
    options = options or RHMCOptions()
    cone = ens.cone
    t_setup = time.perf_counter()
    rows, e, q, starts = constraint_rows(ens)
    if cone.affine:    # units alpha = 1: forces scale with alpha
        e, starts = e * alpha, [s * alpha for s in starts]
    geo = BarrierGeometry(cone, rows, e, q)
    setup = time.perf_counter() - t_setup
    thin = 1 if thin is None else int(thin)
    burn = max(20, (n // chains) // 10) if burn is None else int(burn)
    sig = signature(ens, alpha, n, chains, chain_seeds, thin, burn, step_size=options.step_size,
                    trajectory_time=float(options.trajectory_time))

    def make_chain(c):
        return RHMCChain(geo, starts[c % 2], options)
    stored, seconds, summaries = run_chains(make_chain, cone.m, n, chains, chain_seeds, thin, burn,
                                            sig=sig, name=f"rhmc dof={ens.dof}", progress=progress,
                                            checkpoint=checkpoint)
    to_force_units(stored, cone, ens.dof, alpha, ss, total_pressure, "RHMC sampler")
    steps = sum(s["steps"] for s in summaries)
    rejected = sum(s["rejected"] for s in summaries)
    return stored, seconds, setup, steps, rejected, summaries
