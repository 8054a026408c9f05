"""The force network ensemble conditioned on the user's constraints (``forces.conditioning``).

Target, in units alpha = 1: density exp(-c . x) on {balance rows, E x = e} inside the friction
cones, {G x <= h} and the cones ||A_k x + b_k|| <= c_k . x + d_k. The equalities join the
balance rows (one dense null-space basis of both); every move is exact along its chord, the
chord cut by the Coulomb cones (``kernels.cone``) and by the user's inequalities and cones
(``kernels.hit_and_run.constraint_chord``).

Set-up, written in cvxpy and solved by clarabel (the modelling is the point here; it runs
once): the largest margin over every cone and inequality (its sign tells an infeasible set from
one without interior), then the start point, the maximum of exp(-p) times the log barrier of
every cone and inequality; then the Dikin map of that barrier there, checked and refined by
pilot chains (their covariance, as ``forces.rounding`` does).

Scale: constraints fix no scale, so p is not drawn from Gamma(dof) apart and the chain has to
move it, and hit-and-run mixes slowly on large clusters (``THIN_SWEEPS``): it serves single
grains and clusters of tens of grains. A billiard under the linear potential p (reflective HMC
with exact parabolic flights) would carry the billiard walk's mixing over; not built.
"""
from __future__ import annotations

import time

import numpy as np
from scipy.linalg import null_space

from ...convex import GROSS_ANISOTROPY, jittered_cholesky
from ...errors import InfeasibleContactsError, SamplerError
from ...kernels.hit_and_run import run_conditioned_chain, seed_kernel_rng
from ..conditioning import Conditions

#: Interior margins below this (units alpha = 1) count as no interior.
MARGIN_TOLERANCE = 1e-9
#: Pilot chain length per rounding, in sweeps, and rounding passes.
PILOT_SWEEPS = 400
ROUNDS = 3
#: Default moves between stored samples, in sweeps (k moves each, k the set's dimension). On a
#: 15-grain cluster of the 55.5 Pa packing (free boundaries, dof 41, a loose pressure cap) the
#: smallest ESS of f_c / p over 2000 samples was 1.8 / 85 / 236 at 1 / 10 / 30 sweeps (the
#: billiard walk without constraints: 555); on 37 grains (dof 105) 1.5 at 10 sweeps and 3.4 at
#: 30, against the billiard's 559: hit-and-run does not scale to large clusters (see the module
#: docstring).
THIN_SWEEPS = 10


def _margin_problem(model, cond: Conditions, alpha):
    """cvxpy problem: the largest margin t (<= 1) of every cone and inequality, units alpha = 1
    (``cond`` already scaled)."""
    import cvxpy as cp
    cone = model.cone
    z, d, m = cone.z, cone.d, cone.m
    x, t = cp.Variable(m), cp.Variable()
    a = cone.A.toarray() if hasattr(cone.A, "toarray") else np.asarray(cone.A)
    rhs = alpha * (a @ cone.anchor) if cone.affine else np.zeros(a.shape[0])
    cons = [a @ x == rhs, t <= 1.0]
    if cond.E.shape[0]:
        cons.append(cond.E @ x == cond.e)
    if cond.G.shape[0]:
        cons.append(cond.G @ x + t <= cond.h)
    for k in range(cond.n_soc):
        r = slice(cond.soc_ptr[k], cond.soc_ptr[k + 1])
        cons.append(cp.SOC(cond.soc_c[k] @ x + cond.soc_d[k] - t, cond.soc_A[r] @ x + cond.soc_b[r]))
    if cone.frictional:
        tau = cp.reshape(x[z:], (z, d - 1), order="C")
        cons.append(cp.SOC(cone.mu * x[:z] - t, tau, axis=1))
    cons.append(x[:z] >= t)
    # a small weight on p picks, among the points of largest margin, one of small pressure
    # (the cone is pointed: bounded), and keeps the problem bounded
    return cp.Problem(cp.Maximize(t - 1e-3 * (cone.c @ x) / (model.dof + 1)), cons), x, t


def interior(model, cond: Conditions, alpha) -> np.ndarray:
    """A point strictly inside every cone and constraint (units alpha = 1), or a typed error."""
    import cvxpy as cp
    prob, x, t = _margin_problem(model, cond, alpha)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as err:
        raise SamplerError(f"clarabel failed on the conditioned interior point: {err}") from None
    if prob.status in ("infeasible", "infeasible_inaccurate"):
        raise InfeasibleContactsError("no balanced force network inside the friction cones "
                                      "satisfies these constraints (infeasible)", t_star=0.0)
    margin = None if t.value is None else float(t.value)
    if margin is not None and margin < -MARGIN_TOLERANCE:
        raise InfeasibleContactsError(
            f"no balanced force network inside the friction cones satisfies these constraints "
            f"(infeasible: the best point misses them by t* = {margin:.3g} in units of 1/alpha)",
            t_star=margin)
    if margin is None or margin <= MARGIN_TOLERANCE:
        raise InfeasibleContactsError(
            f"the constraints leave no interior (largest margin t* = {margin}): a force pinned "
            "by two inequalities (a <= f <= a) must be written as an equality (==), and the "
            "inequalities must leave room inside the friction cones", t_star=margin or 0.0)
    return np.asarray(x.value, dtype=float)


def centre(model, cond: Conditions, alpha, x_margin) -> np.ndarray:
    """The start point: the maximum of exp(-c . x) times the log barrier of every cone and
    inequality (the density's mode in the barrier's geometry: deep inside and at a typical
    pressure; the max-margin point may sit at any p). Falls back to ``x_margin``."""
    import cvxpy as cp
    cone = model.cone
    z, d, m = cone.z, cone.d, cone.m
    x = cp.Variable(m)
    a = cone.A.toarray() if hasattr(cone.A, "toarray") else np.asarray(cone.A)
    rhs = alpha * (a @ cone.anchor) if cone.affine else np.zeros(a.shape[0])
    cons = [a @ x == rhs] + ([cond.E @ x == cond.e] if cond.E.shape[0] else [])
    logs = [cp.sum(cp.log(x[:z]))]
    if cone.frictional:
        tau = cp.reshape(x[z:], (z, d - 1), order="C")
        logs.append(cp.sum(cp.log(cone.mu * x[:z] - cp.norm(tau, 2, axis=1))))
    if cond.G.shape[0]:
        logs.append(cp.sum(cp.log(cond.h - cond.G @ x)))
    for k in range(cond.n_soc):
        r = slice(cond.soc_ptr[k], cond.soc_ptr[k + 1])
        logs.append(cp.log(cond.soc_c[k] @ x + cond.soc_d[k] - cp.norm(cond.soc_A[r] @ x + cond.soc_b[r])))
    prob = cp.Problem(cp.Maximize(sum(logs) - cone.c @ x), cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        return x_margin
    if prob.status != "optimal" or x.value is None or not np.all(np.isfinite(x.value)):
        return x_margin
    return np.asarray(x.value, dtype=float)


def barrier_hessian(model, cond: Conditions, x) -> np.ndarray:
    """Hessian (m, m) of the log barrier of the cones and constraints at an interior x: the
    friction cones' blocks (``forces.barrier``), sum_i g_i g_i^T / s_i^2 of the inequalities
    (s = h - G x), and per user cone -log(sigma^2 - |r|^2), sigma = c . x + d, r = A x + b."""
    from ..barrier import barrier, block_matrix
    _, _, blocks = barrier(model.cone, x)
    hess = block_matrix(model.cone, blocks).toarray()
    if cond.G.shape[0]:
        s = cond.h - cond.G @ x
        hess += (cond.G / s[:, None] ** 2).T @ cond.G
    for k in range(cond.n_soc):
        r_rows = slice(cond.soc_ptr[k], cond.soc_ptr[k + 1])
        a, c = cond.soc_A[r_rows], cond.soc_c[k]
        sig, r = c @ x + cond.soc_d[k], a @ x + cond.soc_b[r_rows]
        g = sig ** 2 - r @ r
        dg = 2 * sig * c - 2 * a.T @ r
        hess += np.outer(dg, dg) / g ** 2 - (2 * np.outer(c, c) - 2 * a.T @ a) / g
    return hess


def _chain(model, cond, x, directions, project, anchor, n, thin, out=None):
    cone = model.cone
    out = np.empty((n, cone.m)) if out is None else out
    stuck = run_conditioned_chain(x, directions, directions @ cone.c, cone.z, max(cone.d - 1, 1),
                                  cone.mu, cond.G, cond.h, cond.soc_ptr, cond.soc_A, cond.soc_b,
                                  cond.soc_c, cond.soc_d, n, thin, project, anchor, out)
    return out, int(stuck)


def setup(model, cond: Conditions, alpha, seed: int):
    """(null basis Q, anchor, rounded directions, pilot points) of the conditioned set."""
    cone = model.cone
    a = cone.A.toarray() if hasattr(cone.A, "toarray") else np.asarray(cone.A)
    rows = np.vstack([a, cond.E]) if cond.E.shape[0] else a
    q = null_space(rows, rcond=1e-10)
    if q.shape[1] == 0:
        raise InfeasibleContactsError("the constraints determine every force (no degrees of "
                                      "freedom left): nothing to sample", t_star=0.0)
    x0 = centre(model, cond, alpha, interior(model, cond, alpha))
    # onto the affine set exactly (the solver meets the equalities to its tolerance, ~1e-9)
    rhs = np.concatenate([alpha * (a @ cone.anchor) if cone.affine else np.zeros(a.shape[0]),
                          cond.e])
    x0 = x0 - np.linalg.lstsq(rows, rows @ x0 - rhs, rcond=None)[0]
    anchor = x0.copy()
    seed_kernel_rng(seed)
    k = q.shape[1]
    chol = jittered_cholesky(np.linalg.inv(q.T @ barrier_hessian(model, cond, x0) @ q))
    pilot = None
    for _ in range(ROUNDS):       # the Dikin map at the start, checked and refined by pilots
        directions = (q @ chol).T.copy()
        pilot, _ = _chain(model, cond, x0.copy(), directions, q, anchor, PILOT_SWEEPS, k)
        cov = np.atleast_2d(np.cov((pilot[PILOT_SWEEPS // 4:] - anchor) @ q, rowvar=False))
        inv = np.linalg.inv(chol)
        eig = np.linalg.eigvalsh(inv @ cov @ inv.T)
        if eig.min() > 0 and eig.max() < GROSS_ANISOTROPY * eig.min():
            break
        chol = jittered_cholesky(cov)
        x0 = pilot[-1].copy()
    return q, anchor, (q @ chol).T.copy(), pilot


def sample(model, cond: Conditions, alpha, n, chains, setup_seed, chain_seeds, thin, burn,
           progress=False):
    """Samples in force units: (points (n, m), seconds, set-up seconds, thin, steps, stuck)."""
    cond = cond.scaled(alpha)
    t0 = time.perf_counter()
    q, anchor, directions, pilot = setup(model, cond, alpha, setup_seed)
    setup_s = time.perf_counter() - t0
    per_chain = n // chains
    k = len(directions)
    thin = THIN_SWEEPS * k if thin is None else int(thin)
    burn = max(50, per_chain // 10) if burn is None else int(burn)
    stored = np.empty((n, model.cone.m))
    stuck = 0
    t1 = time.perf_counter()
    for c in range(chains):
        x = pilot[(len(pilot) - 1 - c * max(1, len(pilot) // 8)) % len(pilot)].copy()
        seed_kernel_rng(chain_seeds[c])
        stuck += _chain(model, cond, x, directions, q, anchor, burn, thin)[1]
        stuck += _chain(model, cond, x, directions, q, anchor, per_chain, thin,
                        stored[c * per_chain:(c + 1) * per_chain])[1]
    if not np.all(np.isfinite(stored)):
        raise SamplerError("the conditioned chain produced non-finite forces; report the constraints")
    stored /= alpha
    steps = (burn + per_chain) * thin * chains
    return stored, time.perf_counter() - t1, setup_s, thin, steps, stuck
