"""The log barrier of a force network's cones: -sum_j log g_j, g_j = f_j (mu = 0) or
mu^2 f_j^2 - |tau_j|^2 (mu > 0). Its Hessian is block diagonal, one block per contact on the
contact's variables (f_j, tau_j): one function serves the dense rounding (``rounding``), the local
Dikin maps (``local_moves``), the sparse analytic centre (``sparse_centre``) and, with its third
derivative (``barrier_contraction``), the Riemannian HMC sampler (``rhmc``).
"""
from __future__ import annotations

import numpy as np
from scipy import sparse


def block_indices(cone):
    """Variable indices (z, w) of each contact's block, w = 1 (mu = 0) or d."""
    z = cone.z
    if not cone.frictional:
        return np.arange(z)[:, None]
    k = cone.d - 1
    return np.concatenate([np.arange(z)[:, None], z + k * np.arange(z)[:, None] + np.arange(k)], axis=1)


def barrier(cone, x):
    """Log-barrier value, gradient and per-contact Hessian blocks (z, w, w) at x (inf outside)."""
    z, m = cone.z, cone.m
    f = x[:z]
    idx = block_indices(cone)
    if not cone.frictional:
        if np.any(f <= 0):
            return np.inf, None, None
        grad = np.zeros(m)
        grad[:z] = -1.0 / f
        return -np.sum(np.log(f)), grad, (1.0 / f ** 2)[:, None, None]
    k, mu2 = cone.d - 1, cone.mu ** 2
    tau = x[z:].reshape(z, k)
    g = mu2 * f ** 2 - np.sum(tau ** 2, axis=1)
    if np.any(g <= 0) or np.any(f <= 0):
        return np.inf, None, None
    dg = np.concatenate([2 * mu2 * f[:, None], -2 * tau], axis=1)
    d2g = np.diag(np.concatenate([[2 * mu2], -2 * np.ones(k)]))
    grad = np.zeros(m)
    grad[idx] = -dg / g[:, None]
    blocks = dg[:, :, None] * dg[:, None, :] / g[:, None, None] ** 2 - d2g[None] / g[:, None, None]
    return -np.sum(np.log(g)), grad, blocks


def block_matrix(cone, blocks):
    """Sparse (m, m) matrix with the per-contact blocks on the diagonal."""
    idx = block_indices(cone)
    rows = np.broadcast_to(idx[:, :, None], blocks.shape).ravel()
    cols = np.broadcast_to(idx[:, None, :], blocks.shape).ravel()
    return sparse.csc_matrix((blocks.ravel(), (rows, cols)), shape=(cone.m, cone.m))


def barrier_contraction(cone, x, mats):
    """Per variable k: sum over contacts of tr(M_j d H_j / d x_k), H_j the Hessian block of contact
    j at x and M_j = ``mats[j]`` symmetric (z, w, w). With M_j = u_j u_j^T it is the third
    derivative D^3 phi[u, u, e_k]; with M_j the blocks of an inverse metric, the gradient of a
    log-determinant. mu > 0: H_j = D x x^T D / g^2 - D / g with g = x^T D x / 2, D = diag(2 mu^2,
    -2, ..), so tr(M dH/dx) = 2 D M D x / g^2 - 2 (x^T D M D x) D x / g^3 + tr(M D) D x / g^2."""
    idx = block_indices(cone)
    xb = x[idx]
    out = np.zeros(cone.m)
    if not cone.frictional:
        out[idx[:, 0]] = -2.0 * mats[:, 0, 0] / xb[:, 0] ** 3
        return out
    dvec = np.concatenate([[2.0 * cone.mu ** 2], -2.0 * np.ones(cone.d - 1)])
    g = 0.5 * np.sum(dvec * xb * xb, axis=1)[:, None]
    dx = dvec * xb
    mdx = np.einsum("bij,bj->bi", mats, dx)
    xdmdx = np.sum(dx * mdx, axis=1)[:, None]
    trmd = np.einsum("bii,i->b", mats, dvec)[:, None]
    out[idx] = 2.0 * dvec * mdx / g ** 2 - 2.0 * xdmdx * dx / g ** 3 + trmd * dx / g ** 2
    return out


def inverse_hessian(cone, x):
    """Inverse Hessian blocks (z, w, w) at an interior x, in closed form: mu = 0: f^2; mu > 0,
    with H = D x x^T D / g^2 - D / g (``barrier_contraction``) and x^T D x = 2 g, Sherman-Morrison
    gives H^-1 = x x^T - g D^-1."""
    idx = block_indices(cone)
    xb = x[idx]
    if not cone.frictional:
        return (xb[:, 0] ** 2)[:, None, None]
    dvec = np.concatenate([[2.0 * cone.mu ** 2], -2.0 * np.ones(cone.d - 1)])
    g = 0.5 * np.sum(dvec * xb * xb, axis=1)
    out = xb[:, :, None] * xb[:, None, :]
    out[:, np.arange(idx.shape[1]), np.arange(idx.shape[1])] -= g[:, None] / dvec
    return out
