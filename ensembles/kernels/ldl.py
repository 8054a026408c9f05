"""Numba kernels for sparse symmetric matrices K = sum_c B_c G_c B_c^T and their LDL^T factors
(qdldl layout): assembly on a fixed pattern, solves and selected inversion.

A permuted symmetric positive definite matrix P^T K P = (I + L) D (I + L)^T, L strictly lower
triangular in CSC form (``lp``, ``li`` sorted rows, ``lx``), D the diagonal ``d``, ``p`` the
permutation (K[p][:, p] is the factorised matrix). Pure functions on arrays.

``selected_inverse`` computes the entries of Z = (P^T K P)^-1 on the pattern of L and its
diagonal (Takahashi's recursion from the last column: for column j with below-diagonal rows I,
Z[I, j] = -Z[I, I] L[I, j] and Z[j, j] = 1/d_j - L[I, j] . Z[I, j]). The entries of Z[I, I] it
needs lie on the pattern of L (the rows below the diagonal of a column of a Cholesky factor
form a clique of the filled graph), so the recursion never leaves it; a missing entry is
reported, not assumed zero. It runs over supernodes (columns with a common pattern below them:
each grain's rows, and the ordering's separators, e.g. the last 679 of 7065 columns on a
1184-grain cluster) with dense blocks, so Z[I, I] is gathered once per supernode, not per column.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def ldl_solve(lp, li, lx, d, p, b):
    """x with K x = b."""
    n = d.size
    y = np.empty(n)
    for i in range(n):
        y[i] = b[p[i]]
    for j in range(n):
        yj = y[j]
        for q in range(lp[j], lp[j + 1]):
            y[li[q]] -= lx[q] * yj
    for j in range(n):
        y[j] /= d[j]
    for j in range(n - 1, -1, -1):
        s = y[j]
        for q in range(lp[j], lp[j + 1]):
            s -= lx[q] * y[li[q]]
        y[j] = s
    x = np.empty(n)
    for i in range(n):
        x[p[i]] = y[i]
    return x


@njit(cache=True)
def supernodes(lp, li):
    """Starts of the fundamental supernodes (and n at the end): column j + 1 joins column j's
    supernode when its pattern is column j's without row j + 1."""
    n = lp.size - 1
    starts = [0]
    for j in range(n - 1):
        cnt_j, cnt_next = lp[j + 1] - lp[j], lp[j + 2] - lp[j + 1]
        if not (cnt_j > 0 and li[lp[j]] == j + 1 and cnt_j - 1 == cnt_next):
            starts.append(j + 1)
    starts.append(n)
    return np.array(starts, dtype=np.int64)


@njit(cache=True)
def selected_inverse(lp, li, lx, d):
    """Z on the pattern of L: (zx aligned with li, zd the diagonal), permuted order.

    Supernode by supernode from the last (columns J, common rows I below): with the dense
    blocks L_JJ (unit lower), L_IJ and Z_II gathered from the part already computed,
    Z_IJ = -Z_II L_IJ L_JJ^-1 and Z_JJ = (L_JJ^-T D_J^-1 - Z_IJ^T L_IJ) L_JJ^-1."""
    n = d.size
    zx = np.zeros(lx.size)
    zd = np.zeros(n)
    sn = supernodes(lp, li)
    mark = np.full(n, -1, np.int64)
    pos = np.zeros(n, np.int64)
    for k in range(sn.size - 2, -1, -1):
        j0, j1 = sn[k], sn[k + 1]
        w = j1 - j0
        rows = li[lp[j1 - 1]:lp[j1]]
        m = rows.size
        ljj = np.eye(w)
        lij = np.zeros((m, w))
        for b in range(w):
            q0 = lp[j0 + b]
            for a in range(b + 1, w):
                ljj[a, b] = lx[q0 + a - b - 1]
            for t in range(m):
                lij[t, b] = lx[q0 + w - 1 - b + t]
        for t in range(m):
            mark[rows[t]] = k
            pos[rows[t]] = t
        zii = np.zeros((m, m))
        for t in range(m):
            c = rows[t]
            zii[t, t] = zd[c]
            found = 0
            for q in range(lp[c], lp[c + 1]):
                r = li[q]
                if mark[r] == k:
                    u = pos[r]
                    zii[u, t] = zx[q]
                    zii[t, u] = zx[q]
                    found += 1
            if found != m - t - 1:
                raise ValueError("selected inverse: the factor's pattern is not closed")
        linv = np.linalg.inv(ljj)
        zij = -np.dot(np.dot(zii, lij), linv)
        zjj = np.dot(linv.T / d[j0:j1], linv) - np.dot(np.dot(zij.T, lij), linv)
        for b in range(w):
            j = j0 + b
            zd[j] = zjj[b, b]
            q0 = lp[j]
            for a in range(b + 1, w):
                zx[q0 + a - b - 1] = 0.5 * (zjj[a, b] + zjj[b, a])
            for t in range(m):
                zx[q0 + w - 1 - b + t] = zij[t, b]
    return zx, zd


@njit(cache=True, inline="always")
def _entry(lp, li, zx, zd, a, b):
    if a == b:
        return zd[a]
    if a > b:
        a, b = b, a
    lo, hi = lp[a], lp[a + 1]
    while lo < hi:
        mid = (lo + hi) // 2
        if li[mid] < b:
            lo = mid + 1
        else:
            hi = mid
    if lo < lp[a + 1] and li[lo] == b:
        return zx[lo]
    return np.nan


@njit(cache=True)
def block_quadratic(lp, li, zx, zd, pinv, bptr, brow, bval):
    """Per block c: S_c = B_c^T K^-1 B_c, B_c the block's columns of a sparse B, given by their
    rows ``brow[bptr[c]:bptr[c+1]]`` (original row numbers) and values ``bval`` (rows, w). Every
    pair of a block's rows must be an entry of the selected inverse (rows coupled in K)."""
    nblk = bptr.size - 1
    w = bval.shape[1]
    out = np.zeros((nblk, w, w))
    for c in range(nblk):
        s, e = bptr[c], bptr[c + 1]
        for a in range(s, e):
            pa = pinv[brow[a]]
            for b in range(s, e):
                zab = _entry(lp, li, zx, zd, pa, pinv[brow[b]])
                if zab != zab:
                    raise ValueError("selected inverse: a block's rows are not coupled in K")
                for i in range(w):
                    t = bval[a, i] * zab
                    for k in range(w):
                        out[c, i, k] += t * bval[b, k]
    return out


@njit(cache=True)
def assemble_block_products(bptr, bval, mats, pos, out):
    """out[pos[...]] += B_c M_c B_c^T for every block c (B_c = ``bval[bptr[c]:bptr[c+1]]``,
    rows x w), pair (a, b) of the block's rows in row-major order; ``pos`` holds those pairs'
    places in ``out`` (the data of K on its structural pattern: exact zeros stay entries, so
    the pattern, and the factor's, never changes)."""
    w = bval.shape[1]
    t = 0
    for c in range(bptr.size - 1):
        s, e = bptr[c], bptr[c + 1]
        for a in range(s, e):
            for b in range(s, e):
                v = 0.0
                for i in range(w):
                    for k in range(w):
                        v += bval[a, i] * mats[c, i, k] * bval[b, k]
                out[pos[t]] += v
                t += 1
    return out
