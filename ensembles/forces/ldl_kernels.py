"""Numba kernels for sparse symmetric matrices K = sum_c B_c G_c B_c^T and their LDL^T factors
(qdldl layout): assembly on a fixed pattern, solves and selected inversion.

A permuted symmetric positive definite matrix P^T K P = (I + L) D (I + L)^T, L strictly lower
triangular in CSC form (``lp``, ``li`` sorted rows, ``lx``), D the diagonal ``d``, ``p`` the
permutation (K[p][:, p] is the factorised matrix). Pure functions on arrays.

``selected_inverse`` computes the entries of Z = (P^T K P)^-1 on the pattern of L and its
diagonal (Takahashi's recursion, column by column from the last): for column j with
below-diagonal rows I, Z[I, j] = -Z[I, I] L[I, j] and Z[j, j] = 1/d_j - L[I, j] . Z[I, j]. The
entries of Z[I, I] it needs lie on the pattern of L (the rows below the diagonal of a column of
a Cholesky factor form a clique of the filled graph), so the recursion never leaves it; a
missing entry is reported, not assumed zero. The trailing dense block (the ordering's top
separator: ~680 of 7065 columns on a 1184-grain cluster, half the recursion's work) is inverted
by dense algebra instead.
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
def selected_inverse(lp, li, lx, d, n0, z22):
    """Z on the pattern of L: (zx aligned with li, zd the diagonal), permuted order. Columns
    n0.. form a dense trailing block whose inverse ``z22`` the caller has computed (dense
    algebra: ``trailing_inverse``); the recursion runs over the columns before it."""
    n = d.size
    zx = np.zeros(lx.size)
    zd = np.zeros(n)
    for j in range(n0, n):
        zd[j] = z22[j - n0, j - n0]
        for q in range(lp[j], lp[j + 1]):
            zx[q] = z22[li[q] - n0, j - n0]
    mark = np.full(n, -1, np.int64)
    acc = np.zeros(n)
    lj = np.zeros(n)
    for j in range(n0 - 1, -1, -1):
        s, e = lp[j], lp[j + 1]
        for a in range(s, e):
            r = li[a]
            mark[r] = j
            lj[r] = lx[a]
            acc[r] = 0.0
        for b in range(s, e):
            k = li[b]
            lkj = lx[b]
            acc[k] += zd[k] * lkj
            if k >= n0:      # the rest of I lies in the dense block
                for a in range(b + 1, e):
                    r = li[a]
                    zrk = z22[r - n0, k - n0]
                    acc[r] += zrk * lkj
                    acc[k] += zrk * lj[r]
                continue
            found = 0
            for q in range(lp[k], lp[k + 1]):
                r = li[q]
                if mark[r] == j:
                    found += 1
                    acc[r] += zx[q] * lkj
                    acc[k] += zx[q] * lj[r]
            if found != e - b - 1:
                raise ValueError("selected inverse: the factor's pattern is not closed")
        dj = 1.0 / d[j]
        for a in range(s, e):
            zx[a] = -acc[li[a]]
            dj -= lx[a] * zx[a]
        zd[j] = dj
    return zx, zd


def trailing_inverse(lp, li, lx, d):
    """(n0, Z22): the longest trailing run of columns whose pattern is complete (the top
    separator of the ordering, and dense rows) and the inverse of that block of the factorised
    matrix, (L22 D2 L22^T)^-1 = L22^-T D2^-1 L22^-1, by dense triangular solves."""
    from scipy.linalg import solve_triangular
    n = d.size
    counts = np.diff(lp)
    n0 = n
    while n0 > 0 and counts[n0 - 1] == n - n0:
        n0 -= 1
    size = n - n0
    l22 = np.eye(size)
    for j in range(n0, n):
        rows = li[lp[j]:lp[j + 1]]
        l22[rows - n0, j - n0] = lx[lp[j]:lp[j + 1]]
    inv_l = solve_triangular(l22, np.eye(size), lower=True, unit_diagonal=True)
    return n0, (inv_l.T / d[n0:]) @ inv_l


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
