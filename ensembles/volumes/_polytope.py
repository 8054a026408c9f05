"""Geometry of the constrained simplex {x >= 0, M x = r}: interior point, bases, moves, rounding.

Coordinates are scaled, xi_j = x_j / w_j, with w_j an a-priori upper bound of x_j (a class total,
a cap), so that classes whose free volumes differ by many decades look alike to the LP and to the
Newton steps. Hit-and-run itself runs in x through ``ensembles.kernels.hit_and_run.run_chain``.
"""
from __future__ import annotations

from itertools import combinations

import numpy as np
from scipy import sparse
from scipy.optimize import linprog

from ..errors import SamplerError
from ..convex import GROSS_ANISOTROPY, damped_newton, jittered_cholesky
from ..kernels.hit_and_run import run_chain
from ._checks import InfeasibleConstraintsError

#: Max-min interior LP: an optimum t* (smallest scaled coordinate) below this means no interior.
INTERIOR_TOL = 1e-9
#: Exchange moves: every pair of a block up to this many cells, else the edges of EXCHANGE_CYCLES
#: random Hamiltonian cycles (a degree-6 expander: every linear observable relaxes in ~2 sweeps).
ALL_PAIRS_MAX = 7
EXCHANGE_CYCLES = 3


def normalise_rows(A, b):
    """Rows of (A, b) scaled to unit norm (zero rows dropped): same solution set, better conditioned."""
    norms = np.sqrt((A ** 2).sum(axis=1) + b ** 2)
    keep = norms > 0
    return A[keep] / norms[keep, None], b[keep] / norms[keep]


def null_space(A):
    """(orthonormal basis (m, q) of the null space of A, rank of A) by SVD."""
    m = A.shape[1]
    if A.shape[0] == 0:
        return np.eye(m), 0
    _, sv, vt = np.linalg.svd(A, full_matrices=True)
    tol = max(A.shape) * np.finfo(float).eps * (sv[0] if sv.size else 0.0)
    rank = int((sv > tol).sum())
    return vt[rank:].T.copy(), rank


def check_consistent(A, b, what):
    """Raise InfeasibleConstraintsError when A x = b has no solution (least-squares residual)."""
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    res = np.linalg.norm(A @ sol - b)
    if res > 1e-9 * max(1.0, np.linalg.norm(b)):
        raise InfeasibleConstraintsError(
            f"the equality constraints are inconsistent ({what}); residual {res:.2e} of the best "
            "least-squares volumes: check that the class volumes, V_T and A_eq v = b_eq agree")
    return sol


def interior_point(A, b):
    """Max-min point of {xi >= 0, A xi = b}: maximise t with xi_j >= t (t <= 1). Returns (xi, t*)."""
    k, m = A.shape
    c = np.zeros(m + 1)
    c[-1] = -1.0
    a_ub = sparse.hstack([-sparse.identity(m), np.ones((m, 1))], format="csr")
    res = linprog(c, A_ub=a_ub, b_ub=np.zeros(m), A_eq=np.hstack([A, np.zeros((k, 1))]), b_eq=b,
                  bounds=[(0, None)] * m + [(0, 1)], method="highs",
                  options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10})
    if res.status == 2:
        raise InfeasibleConstraintsError(
            "no cell volumes satisfy the constraints (v_i >= v_min, the bounds and the equalities "
            "together are infeasible); relax v_max, the class volumes or A_eq")
    if res.status != 0:
        raise SamplerError(f"interior-point LP failed ({res.message}); report the constraint set")
    return res.x[:m], float(res.x[m])


def analytic_centre(xi, N, iters=100):
    """Minimiser of -sum log xi over xi + span(N) (damped Newton, ``convex.damped_newton``) and
    the barrier Hessian there."""
    def barrier(x):
        if np.any(x <= 0):
            return np.inf, None, None
        inv = 1.0 / x
        return -np.sum(np.log(x)), inv, None

    def newton_step(x, inv, _):
        g = -N.T @ inv
        step = np.linalg.solve((N.T * inv ** 2) @ N, -g)
        return N @ step, float(-g @ step)              # step in xi, Newton decrement squared
    xi, _, inv, _, _ = damped_newton(xi, barrier, newton_step, iters=iters, tol=1e-12)
    return xi, (N.T * inv ** 2) @ N


def exchange_directions(blocks, m, slack_of, rng):
    """Rows e_i - e_j (i, j in one block), slacks compensated: moves that keep every block sum.

    Hit-and-run along e_i - e_j redistributes v_i + v_j uniformly on its chord (both >= 0, caps
    via their slacks ``slack_of[i]`` >= 0, -1 for none); its step adapts to the block's scale.
    """
    rows = []
    for idx in blocks:
        if len(idx) < 2:
            continue
        if len(idx) <= ALL_PAIRS_MAX:
            pairs = list(combinations(idx, 2))
        else:
            pairs = []
            for _ in range(EXCHANGE_CYCLES):
                p = rng.permutation(idx)
                pairs.extend(zip(p, np.roll(p, -1)))
        for i, j in pairs:
            r = np.zeros(m)
            r[i], r[j] = 1.0, -1.0
            if slack_of[i] >= 0:
                r[slack_of[i]] = -1.0
            if slack_of[j] >= 0:
                r[slack_of[j]] = 1.0
            rows.append(r)
    rows = np.array(rows).reshape(-1, m)
    return rows[rng.permutation(len(rows))]           # the kernel scans rows in order: mix them


def block_basis(blocks, slack_of):
    """Orthonormal basis (m, q) of the null space of {block sums, y_i + s_i} in x = (y, s) / T.

    Per block, the null directions are alpha on y_i and -alpha_i on s_i (capped cells) with
    sum alpha = 0; they are orthonormal when gamma = sqrt(g) alpha (g_i = 1 + [i capped]) is an
    orthonormal basis of the complement of h = 1 / sqrt(g), read off the Householder reflector
    that maps e_1 to h. O(m q), no SVD.
    """
    m = len(slack_of)
    P = np.zeros((m, sum(len(i) - 1 for i in blocks if len(i) > 1)))
    col = 0
    for idx in blocks:
        n = len(idx)
        if n < 2:
            continue
        capped = slack_of[idx] >= 0
        gw = 1.0 + capped
        h = 1.0 / np.sqrt(gw)
        h /= np.linalg.norm(h)
        v = h.copy()
        v[0] -= 1.0
        gamma = -2.0 * np.outer(v, v[1:]) / (v @ v)
        gamma[1:] += np.eye(n - 1)                     # columns 2..n of I - 2 v v^T / v.v
        alpha = gamma / np.sqrt(gw)[:, None]
        P[idx, col:col + n - 1] = alpha
        P[slack_of[idx[capped]], col:col + n - 1] = -alpha[capped]
        col += n - 1
    return P


def chain(x, directions, project, anchor, n, thin, coordinate=True):
    """Uniform hit-and-run from x (changed in place) through the shared kernel: n points (n, m).

    Every 1024 steps the kernel re-projects x onto anchor + span(project) (affine set, no
    rescaling: pweights empty) to stop round-off drift.
    """
    m = x.shape[0]
    out = np.empty((n, m))
    stuck = run_chain(x, directions, np.zeros(len(directions)), m, 1, 0.0, np.inf, n, thin,
                      coordinate, project, anchor, np.zeros(0), out)
    return out, int(stuck)


def rounded_directions(xi_c, H, N, w, project, anchor, pilot_n, max_rounds=4):
    """Rounded move directions (q, m) in x and pilot points (a sample under the final map).

    Start from the Dikin ellipsoid of the barrier at the analytic centre (covariance H^-1); a pilot
    chain checks it and, where grossly anisotropic, the map is replaced by the pilot covariance.
    The kernel RNG must be seeded by the caller.
    """
    q = N.shape[1]
    L = jittered_cholesky(np.linalg.inv(H))
    x0 = w * xi_c
    for _ in range(max_rounds):
        directions = (w[:, None] * (N @ L)).T.copy()
        pilot, _ = chain(x0.copy(), directions, project, anchor, pilot_n, q)
        a = (pilot / w - xi_c) @ N
        cov = np.atleast_2d(np.cov(a, rowvar=False))
        Linv = np.linalg.inv(L)
        eig = np.linalg.eigvalsh(Linv @ cov @ Linv.T)
        if eig.min() > 0 and eig.max() < GROSS_ANISOTROPY * eig.min():
            break                                    # isotropic up to the noise of a short pilot
        L = jittered_cholesky(cov)
    return directions, pilot
