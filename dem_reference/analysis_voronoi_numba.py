"""Voronoi cells in a walled box by plane clipping, in numba (the ``backend="numba"`` of voronoi.py).

Same algorithm as voro++ (Rycroft 2009), written here because pyvoro2 spends most of its time in
Python (a pure-Python duplicate scan and one Python object per vertex and face): for each centre,
start from the box, cut it by the bisector plane of each neighbour in order of distance, and stop
once the next neighbour is farther than twice the farthest vertex (it cannot cut the cell).
Neighbours come from a block grid (about one point per block): shells of blocks of growing
Chebyshev distance, each batch cut in order of distance, until the next shell is provably too far.

Cells are convex polyhedra stored as faces (cyclic vertex lists, counter-clockwise seen from
outside), vertices relative to the centre. A cut classifies vertices as out / on / in the kept
half-space with a tolerance of 1e-11 (coordinates in units of the grain spacing, as voro++);
vertices on the plane are reused (no new vertex, no zero-area face), new vertices on the cut
edges are shared between the two faces of an edge, and the new face is chained from the cut
edges. A cell whose chain does not close, or that overflows the fixed buffers, is reported and
recomputed by the caller with pyvoro2. The driver (``voronoi.clip_cells``: block grid, point
order, buffers, fallback) is plain Python in voronoi.py; this module holds only the kernels.
"""
from __future__ import annotations

import numpy as np
from numba import njit

TOL = 1e-11
MAXV = 512       # vertices per cell
MAXF = 160       # faces per cell
MAXFV = 2048     # face-vertex entries per cell

_CUBE_FACES = np.array([[0, 4, 6, 2], [1, 3, 7, 5], [0, 1, 5, 4],
                        [2, 6, 7, 3], [0, 2, 3, 1], [4, 5, 7, 6]], dtype=np.int64)


@njit(cache=True)
def _init_box(site, ext, V, fs, fl, fn, fv):
    for b in range(8):
        V[b, 0] = (ext[0] if b & 1 else 0.0) - site[0]
        V[b, 1] = (ext[1] if b & 2 else 0.0) - site[1]
        V[b, 2] = (ext[2] if b & 4 else 0.0) - site[2]
    for f in range(6):
        fs[f] = 4 * f
        fl[f] = 4
        fn[f] = -(f + 1)
        for k in range(4):
            fv[4 * f + k] = _CUBE_FACES[f, k]
    return 8, 6


@njit(cache=True)
def _new_point(a, b, s, V, nv, ka, kb, kidx, nk):
    """Index of the vertex on edge (a in, b out), created once per edge."""
    lo = min(a, b)
    hi = max(a, b)
    for m in range(nk[0]):
        if ka[m] == lo and kb[m] == hi:
            return kidx[m]
    t = s[a] / (s[a] - s[b])
    if t < 0.0:
        t = 0.0
    elif t > 1.0:
        t = 1.0
    for c in range(3):
        V[nv[0], c] = V[a, c] + t * (V[b, c] - V[a, c])
    m = nk[0]
    ka[m] = lo
    kb[m] = hi
    kidx[m] = nv[0]
    nk[0] += 1
    nv[0] += 1
    return nv[0] - 1


@njit(cache=True)
def _chain_cut_edges(ce_a, ce_b, nce, nvt, nxt, code, fs2, fl2, fn2, fv2, nf2, pos2):
    """Chain the cut edges (entry -> exit) into the new face(s), labelled ``code``: (nf2,
    pos2, ok); not ok when a chain does not close or a buffer overflows."""
    for v in range(nvt):
        nxt[v] = -1
    for e in range(nce):
        a = ce_a[e]
        if nxt[a] != -1:
            return nf2, pos2, False
        nxt[a] = ce_b[e]
    used = 0
    for e in range(nce):
        a0 = ce_a[e]
        if nxt[a0] < 0:
            continue  # already consumed by an earlier cycle
        if nf2 >= MAXF:
            return nf2, pos2, False
        start = pos2
        a = a0
        while True:
            b = nxt[a]
            if b < 0 or pos2 >= MAXFV:
                return nf2, pos2, False
            fv2[pos2] = a
            pos2 += 1
            nxt[a] = -2
            used += 1
            a = b
            if a == a0:
                break
            if nxt[a] == -2:
                return nf2, pos2, False
        if pos2 - start >= 3:
            fs2[nf2] = start
            fl2[nf2] = pos2 - start
            fn2[nf2] = code
            nf2 += 1
        else:
            pos2 = start
    return nf2, pos2, used == nce


@njit(cache=True)
def _compact(V, nv_in, nvt, cls, remap, nf2, fs2, fl2, fn2, fv2, fs, fl, fn, fv):
    """Drop the out vertices and copy the new faces back, renumbered: (nv, nf, status)."""
    m = 0
    for v in range(nvt):
        if v < nv_in and cls[v] == 1:
            remap[v] = -1
        else:
            remap[v] = m
            if m != v:
                V[m, 0] = V[v, 0]
                V[m, 1] = V[v, 1]
                V[m, 2] = V[v, 2]
            m += 1
    p = 0
    for f in range(nf2):
        fs[f] = p
        fl[f] = fl2[f]
        fn[f] = fn2[f]
        for t in range(fl2[f]):
            r = remap[fv2[fs2[f] + t]]
            if r < 0:
                return m, f, -1
            fv[p] = r
            p += 1
    return m, nf2, 1


@njit(cache=True)
def _cut(px, py, pz, code, V, nv_in, fs, fl, fn, fv, nf_in, W):
    """Cut the cell by the bisector with the neighbour at p (relative). Returns (nv, nf, status).

    status: 0 unchanged, 1 cut, -1 failure (chain not closed / buffer overflow).
    The per-face loop stays here: as kernels of their own (inlined or not) the classification
    and the face clipping made the tessellation of a 10000-grain packing 5-40% slower.
    """
    (s, cls, fs2, fl2, fn2, fv2, ka, kb, kidx, ce_a, ce_b, emit, remap, nxt, nv, nk) = W
    half = 0.5 * (px * px + py * py + pz * pz)
    n_out = 0
    for v in range(nv_in):
        sv = V[v, 0] * px + V[v, 1] * py + V[v, 2] * pz - half
        s[v] = sv
        if sv > TOL:
            cls[v] = 1
            n_out += 1
        elif sv >= -TOL:
            cls[v] = 0
        else:
            cls[v] = -1
    if n_out == 0:
        return nv_in, nf_in, 0
    nv[0] = nv_in
    nk[0] = 0
    nce = 0
    nf2 = 0
    pos2 = 0
    for f in range(nf_in):
        st = fs[f]
        L = fl[f]
        any_out = False
        k0 = -1
        for t in range(L):
            if cls[fv[st + t]] == 1:
                any_out = True
            elif k0 < 0:
                k0 = t
        if not any_out:
            if nf2 >= MAXF or pos2 + L > MAXFV:
                return nv[0], nf2, -1
            fs2[nf2] = pos2
            fl2[nf2] = L
            fn2[nf2] = fn[f]
            for t in range(L):
                fv2[pos2 + t] = fv[st + t]
            pos2 += L
            nf2 += 1
            continue
        if k0 < 0:
            continue  # whole face outside
        ne = 0
        for t in range(L):
            v = fv[st + (k0 + t) % L]
            if cls[v] != 1:
                if ne == 0 or emit[ne - 1] != v:
                    emit[ne] = v
                    ne += 1
                continue
            u = fv[st + (k0 + t - 1) % L]
            w = fv[st + (k0 + t + 1) % L]
            if cls[u] != 1:  # a run of out vertices starts at v
                if nv[0] + 2 >= MAXV or nk[0] + 2 >= MAXV:
                    return nv[0], nf2, -1
                e_exit = u if cls[u] == 0 else _new_point(u, v, s, V, nv, ka, kb, kidx, nk)
                if ne == 0 or emit[ne - 1] != e_exit:
                    emit[ne] = e_exit
                    ne += 1
                ce_a[nce] = -1  # placeholder: the exit of the open run
                ce_b[nce] = e_exit
            if cls[w] != 1:  # the run ends at v
                if nv[0] + 2 >= MAXV or nk[0] + 2 >= MAXV:
                    return nv[0], nf2, -1
                e_entry = w if cls[w] == 0 else _new_point(w, v, s, V, nv, ka, kb, kidx, nk)
                if e_entry != w:
                    if ne == 0 or emit[ne - 1] != e_entry:
                        emit[ne] = e_entry
                        ne += 1
                if e_entry != ce_b[nce]:
                    ce_a[nce] = e_entry
                    nce += 1
                    if nce >= MAXF:
                        return nv[0], nf2, -1
        while ne > 1 and emit[ne - 1] == emit[0]:
            ne -= 1
        if ne < 3:
            continue
        if nf2 >= MAXF or pos2 + ne > MAXFV:
            return nv[0], nf2, -1
        fs2[nf2] = pos2
        fl2[nf2] = ne
        fn2[nf2] = fn[f]
        for t in range(ne):
            fv2[pos2 + t] = emit[t]
        pos2 += ne
        nf2 += 1
    nf2, pos2, ok = _chain_cut_edges(ce_a, ce_b, nce, nv[0], nxt, code, fs2, fl2, fn2, fv2,
                                     nf2, pos2)
    if not ok:
        return nv[0], nf2, -1
    return _compact(V, nv_in, nv[0], cls, remap, nf2, fs2, fl2, fn2, fv2, fs, fl, fn, fv)


@njit(cache=True)
def _blocks(x, ext, nbk):
    """Counting sort of the points into nbk[0] x nbk[1] x nbk[2] blocks: (head, order, block ijk)."""
    n = x.shape[0]
    nb = nbk[0] * nbk[1] * nbk[2]
    head = np.zeros(nb + 1, np.int64)
    bijk = np.empty((n, 3), np.int64)
    bid = np.empty(n, np.int64)
    for i in range(n):
        for a in range(3):
            k = int(x[i, a] / ext[a] * nbk[a])
            bijk[i, a] = min(max(k, 0), nbk[a] - 1)
        b = (bijk[i, 0] * nbk[1] + bijk[i, 1]) * nbk[2] + bijk[i, 2]
        bid[i] = b
        head[b + 1] += 1
    for b in range(nb):
        head[b + 1] += head[b]
    fill = head[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        order[fill[bid[i]]] = i
        fill[bid[i]] += 1
    return head, order, bijk


@njit(cache=True)
def _volume_area(V, nf, fs, fl, fv, out_nb, out_area, fn, base):
    vol = 0.0
    for f in range(nf):
        a0 = fv[fs[f]]
        ax = 0.0
        ay = 0.0
        az = 0.0
        for t in range(1, fl[f] - 1):
            b = fv[fs[f] + t]
            c = fv[fs[f] + t + 1]
            ux = V[b, 0] - V[a0, 0]
            uy = V[b, 1] - V[a0, 1]
            uz = V[b, 2] - V[a0, 2]
            wx = V[c, 0] - V[a0, 0]
            wy = V[c, 1] - V[a0, 1]
            wz = V[c, 2] - V[a0, 2]
            ax += uy * wz - uz * wy
            ay += uz * wx - ux * wz
            az += ux * wy - uy * wx
            # tetrahedron (centre, a0, b, c): a0 . (b x c) / 6
            vol += (V[a0, 0] * (V[b, 1] * V[c, 2] - V[b, 2] * V[c, 1])
                    + V[a0, 1] * (V[b, 2] * V[c, 0] - V[b, 0] * V[c, 2])
                    + V[a0, 2] * (V[b, 0] * V[c, 1] - V[b, 1] * V[c, 0]))
        out_nb[base + f] = fn[f]
        out_area[base + f] = 0.5 * np.sqrt(ax * ax + ay * ay + az * az)
    return vol / 6.0


@njit(cache=True, inline="always")
def _farthest2(V, nv):
    """Squared distance of the cell's farthest vertex from its centre."""
    r2max = 0.0
    for v in range(nv):
        q = V[v, 0] ** 2 + V[v, 1] ** 2 + V[v, 2] ** 2
        if q > r2max:
            r2max = q
    return r2max


@njit(cache=True, inline="always")
def _shell_candidates(x, i, site, bk, head, order, nbk, s_first, s_last, d2_max, cand, cd2):
    """The points of the blocks at Chebyshev distance s_first..s_last from point i's block bk
    that lie closer than sqrt(d2_max), sorted by distance into cand / cd2; returns their number."""
    m = 0
    for dx in range(-s_last, s_last + 1):
        kx = bk[0] + dx
        if kx < 0 or kx >= nbk[0]:
            continue
        for dy in range(-s_last, s_last + 1):
            ky = bk[1] + dy
            if ky < 0 or ky >= nbk[1]:
                continue
            for dz in range(-s_last, s_last + 1):
                kz = bk[2] + dz
                if kz < 0 or kz >= nbk[2]:
                    continue
                if max(abs(dx), max(abs(dy), abs(dz))) < s_first:
                    continue
                b = (kx * nbk[1] + ky) * nbk[2] + kz
                for t in range(head[b], head[b + 1]):
                    j = order[t]
                    if j == i:
                        continue
                    px = x[j, 0] - site[0]
                    py = x[j, 1] - site[1]
                    pz = x[j, 2] - site[2]
                    d2 = px * px + py * py + pz * pz
                    if d2 < d2_max:
                        q = m                  # insertion into the sorted batch
                        while q > 0 and cd2[q - 1] > d2:
                            cd2[q] = cd2[q - 1]
                            cand[q] = cand[q - 1]
                            q -= 1
                        cd2[q] = d2
                        cand[q] = j
                        m += 1
    return m


@njit(cache=True)
def _cells(x, ext, nbk, r_begin, pos, out_vol, out_nf, out_nb, out_area, status):
    """Cells of all points x (sorted by block for locality), from row r_begin on.

    Candidates come from the blocks in shells of growing Chebyshev distance s (shells 0 and 1
    together), each batch cut in order of distance; a shell is skipped, and the cell is complete,
    once (s - 1) * block size >= 2 * (farthest vertex distance). Faces are appended to out_nb /
    out_area from ``pos``; out_nf[r] counts row r. status[r]: 0 done, -1 failure. Returns
    (next row, next pos); next row < n when the output buffers are full (grow and resume).
    """
    n = x.shape[0]
    head, order, bijk = _blocks(x, ext, nbk)
    hmin = min(ext[0] / nbk[0], min(ext[1] / nbk[1], ext[2] / nbk[2]))
    smax = max(nbk[0], max(nbk[1], nbk[2]))
    V = np.empty((MAXV, 3))
    fs = np.empty(MAXF, np.int64)
    fl = np.empty(MAXF, np.int64)
    fn = np.empty(MAXF, np.int64)
    fv = np.empty(MAXFV, np.int64)
    W = (np.empty(MAXV), np.empty(MAXV, np.int64), np.empty(MAXF, np.int64),
         np.empty(MAXF, np.int64), np.empty(MAXF, np.int64), np.empty(MAXFV, np.int64),
         np.empty(MAXV, np.int64), np.empty(MAXV, np.int64), np.empty(MAXV, np.int64),
         np.empty(MAXF, np.int64), np.empty(MAXF, np.int64), np.empty(MAXFV, np.int64),
         np.empty(MAXV, np.int64), np.empty(MAXV, np.int64), np.empty(1, np.int64),
         np.empty(1, np.int64))
    cand = np.empty(n, np.int64)
    cd2 = np.empty(n)
    site = np.empty(3)
    cap = out_nb.shape[0]
    for i in range(r_begin, n):
        for c in range(3):
            site[c] = x[i, c]
        nv, nf = _init_box(site, ext, V, fs, fl, fn, fv)
        r2max = _farthest2(V, nv)
        st = 0
        shell = 0
        while st == 0:
            if shell == 0:
                s_first, s_last = 0, 1
            else:
                s_first, s_last = shell, shell
                lb = (shell - 1) * hmin  # no point of this shell is closer than lb
                if shell > smax or lb * lb >= 4.0 * r2max:
                    break
            m = _shell_candidates(x, i, site, bijk[i], head, order, nbk, s_first, s_last,
                                  4.0 * r2max, cand, cd2)
            for t in range(m):
                if cd2[t] >= 4.0 * r2max:
                    break
                j = cand[t]
                nv, nf, ok = _cut(x[j, 0] - site[0], x[j, 1] - site[1], x[j, 2] - site[2], j,
                                  V, nv, fs, fl, fn, fv, nf, W)
                if ok < 0:
                    st = -1
                    break
                if ok == 1:
                    r2max = _farthest2(V, nv)
            shell = 2 if shell == 0 else shell + 1
        status[i] = st
        if st != 0:
            out_nf[i] = 0
            continue
        if pos + nf > cap:
            return i, pos
        out_vol[i] = _volume_area(V, nf, fs, fl, fv, out_nb, out_area, fn, pos)
        out_nf[i] = nf
        pos += nf
    return n, pos
