"""Numerics of convex sets shared by the force and volume samplers: the one analytic centre
(damped Newton on a self-concordant barrier), the jittered Cholesky factor of a covariance, the
inverse square root of symmetric blocks, and the anisotropy a pilot chain may show before a
rounding map is replaced.

Callers bring their barrier and their Newton system: the force cones' dense basis
(``forces.rounding``), a sparse cluster's Schur complement (``forces.sparse_centre``), the cell
volumes' polytope (``volumes._polytope``).
"""
from __future__ import annotations

import numpy as np

#: A pilot chain's covariance in the rounded coordinates whose eigenvalues spread more than this
#: factor replaces the rounding map (below it: isotropic up to the noise of a short pilot).
GROSS_ANISOTROPY = 100.0


def damped_newton(x0, barrier, newton_step, *, iters, tol, stop_without_decrease=False):
    """Minimise a self-concordant barrier from the interior point ``x0`` by damped Newton steps.

    ``barrier(x)`` -> (value, gradient, hessian-like data; value inf outside the set);
    ``newton_step(x, gradient, hessian)`` -> (step in x, Newton decrement squared). A step of
    length 1 / (1 + decrement) keeps a self-concordant barrier finite; it is halved until the
    value decreases (down to 1e-12). Stops when the decrement squared falls below ``tol``, after
    ``iters`` steps, or (``stop_without_decrease``) at a step that cannot decrease the value.
    Returns (x, value, gradient, hessian-like data at x, steps taken)."""
    x = x0.copy()
    val, grad, hess = barrier(x)
    steps = 0
    for steps in range(1, iters + 1):
        step, dec = newton_step(x, grad, hess)
        if dec < tol:
            break
        t = 1.0 / (1.0 + np.sqrt(max(dec, 0.0)))
        while True:
            x_new = x + t * step
            v_new, g_new, h_new = barrier(x_new)
            if v_new < val or t < 1e-12:
                break
            t *= 0.5
        if stop_without_decrease and not v_new < val:
            break
        x, val, grad, hess = x_new, v_new, g_new, h_new
    return x, val, grad, hess, steps


def jittered_cholesky(cov):
    """Lower Cholesky factor of the symmetrised ``cov`` with a jitter of 1e-14 of its mean
    diagonal (a sample covariance of a flat direction is semi-definite up to round-off)."""
    cov = 0.5 * (cov + cov.T)
    jitter = 1e-14 * max(np.trace(cov) / len(cov), 1e-300)
    return np.linalg.cholesky(cov + jitter * np.eye(len(cov)))


def inverse_sqrt(blocks):
    """B^(-1/2) block by block for symmetric positive definite blocks (..., w, w)."""
    lam, vec = np.linalg.eigh(blocks)
    return np.einsum("cij,cj,ckj->cik", vec, 1.0 / np.sqrt(lam), vec)
