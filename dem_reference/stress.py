"""Contact stress of a packing (Love-Weber): the tensor and its invariants over the box or a
region, its profile in slabs along each axis, and the slabs' chance scatter. Periodic and
triclinic boxes by the minimum image; the quality gates (``dem_reference.gates``) and the
summary (``dem_reference.analysis_summary``) read it.
"""
from __future__ import annotations

import math

import numpy as np

from .analysis import AnalysisInputError, _rows_of
from . import cell
from .packing import Packing

__all__ = ["stress", "stress_profile", "slab_noise"]

def _invariants(sig):
    sym = 0.5 * (sig + sig.T)
    ev = np.sort(np.linalg.eigvalsh(sym))[::-1]
    p = float(ev.sum() / 3.0)
    q = float(math.sqrt(((ev[0] - ev[1]) ** 2 + (ev[1] - ev[2]) ** 2 + (ev[0] - ev[2]) ** 2) / 2.0))
    norm = float(np.linalg.norm(sym))
    d = np.diag(sym)
    q_diag = float(math.sqrt(((d[0] - d[1]) ** 2 + (d[1] - d[2]) ** 2 + (d[0] - d[2]) ** 2) / 2.0))
    shear = float(np.max(np.abs(sym[np.triu_indices(3, 1)])))
    return {"tensor": sig.tolist(), "eigenvalues": ev.tolist(), "p": p, "q": q,
            "q_over_p": q / p if p != 0 else None,
            # what six frictionless servo walls see (their normal stresses), and the shear they
            # cannot see: the deck's stop criterion uses the first; q includes the second
            "q_over_p_diagonal": q_diag / p if p != 0 else None,
            "max_shear_over_p": shear / p if p != 0 else None,
            "asymmetry": float(np.linalg.norm(sig - sig.T) / (2 * norm)) if norm > 0 else 0.0}


def _tilted(packing) -> bool:
    tilt = getattr(packing, "tilt", None)
    return tilt is not None and bool(np.any(np.asarray(tilt, float) != 0))


def _box_coords(packing, y):
    """Points in the coordinates regions and slabs are drawn in: the points themselves in an
    orthorhombic box; in a triclinic one lo + s (hi - lo), s their fractional coordinates, so
    that slabs and regions follow the tilted cell's faces."""
    if not _tilted(packing):
        return y
    box = np.asarray(packing.box, float)
    return box[:, 0] + cell.fractional(y, box, packing.tilt) * (box[:, 1] - box[:, 0])


def _branches(packing, pr, pos, box):
    """Branch vectors x_j - x_i per contact (minimum image along periodic axes) and branch
    midpoints (wrapped into the box along periodic axes; in a triclinic box in the coordinates
    of ``_box_coords``)."""
    if not len(pr):
        return np.zeros((0, 3)), np.zeros((0, 3))
    per = np.asarray(packing.periodic, bool)
    if not per.any():
        return pos[pr[:, 1]] - pos[pr[:, 0]], 0.5 * (pos[pr[:, 0]] + pos[pr[:, 1]])
    bvec = np.asarray(packing.branch_vectors, float)
    mid = _box_coords(packing, pos[pr[:, 0]] + 0.5 * bvec)
    lo, length = box[per, 0], box[per, 1] - box[per, 0]
    mid[:, per] = lo + np.mod(mid[:, per] - lo, length)
    return bvec, mid


def stress(packing: Packing, *, region=None, convention="midpoint", walls=True) -> dict:
    """Contact stress tensor sigma_ab = (1/V) sum_c F_a l_b, compression positive.

    Per grain-grain contact c: F = force on grain i (``packing.force``), l = x_i - x_j (branch
    vector from j to i; the minimum image along periodic axes, midpoints wrapped into the box);
    this is the paper's 1/(2V) sum_ij f_ij,a r_ij,b over ordered pairs.
    Per wall contact (``walls``): F = force on the grain, l = -(contact point - x_i) with the
    contact point x_i + r_i u (u the unit vector from the centre towards the wall; the wall dump
    has no contact point).

    ``region`` None: all contacts, V = box volume. ``region`` = (3, 2) box: V = its volume and
    the grain-grain contacts counted by ``convention``: "midpoint" (the branch midpoint lies in the
    region; unbiased) or "both" (both centres in the region; misses the contacts crossing its
    boundary, so biased low by ~3 d / side); wall contacts are then left out.
    Returns the tensor and p = tr/3, q = sqrt(((s1-s2)^2 + (s2-s3)^2 + (s1-s3)^2)/2) from the
    eigenvalues of the symmetric part, q/p, the relative asymmetry and the contact count.
    """
    pr = _rows_of(packing, packing.pairs, "contacts")
    pos = np.asarray(packing.positions, float)
    F = np.asarray(packing.force, float)
    box = np.asarray(packing.box, float)
    bvec, mid = _branches(packing, pr, pos, box)
    if region is None:
        keep = np.ones(len(pr), bool)
        vol = float(np.prod(box[:, 1] - box[:, 0]))
    else:
        region = np.asarray(region, float)
        vol = float(np.prod(np.maximum(region[:, 1] - region[:, 0], 0.0)))
        inside = lambda y: np.all((y >= region[:, 0]) & (y <= region[:, 1]), axis=1)  # noqa: E731
        if convention == "midpoint":
            keep = inside(mid) if len(pr) else np.zeros(0, bool)
        elif convention == "both":
            at = _box_coords(packing, pos)
            keep = inside(at[pr[:, 0]]) & inside(at[pr[:, 1]]) if len(pr) else np.zeros(0, bool)
        else:
            raise AnalysisInputError(f"convention must be 'midpoint' or 'both', got {convention!r}")
        walls = False
    if vol <= 0:
        raise AnalysisInputError("the stress region has no volume (interior margin larger than "
                                 "half the box?): lower interior_diameters")
    sig = np.einsum("ca,cb->ab", F[keep], -bvec[keep])
    nw = 0
    if walls and len(packing.wall_grain):
        wr = _rows_of(packing, packing.wall_grain, "wall contacts")
        wi = np.asarray(packing.wall_index, np.int64)
        u = np.zeros((len(wi), 3))
        u[np.arange(len(wi)), wi // 2] = np.where(wi % 2 == 0, -1.0, 1.0)
        arm = np.asarray(packing.radii, float)[wr][:, None] * u
        sig = sig - np.einsum("ca,cb->ab", np.asarray(packing.wall_force, float), arm)
        nw = len(wi)
    out = _invariants(sig / vol)
    out.update({"volume": vol, "n_contacts": int(keep.sum()), "n_wall_contacts": nw,
                "convention": "all contacts" if region is None else convention})
    return out


def stress_profile(packing: Packing, bins: int = 6, region=None) -> dict:
    """Mean stress p (Pa) of the grain-grain contacts in ``bins`` equal slabs of the box (or of
    the (3, 2) box ``region``, e.g. the interior) along each axis (midpoint convention, walls left
    out): {"x": [...], "y": [...], "z": [...]}. A packing compressed evenly from six walls has a
    symmetric profile; a graded one (the old N = 20000 packing, mechanisms/P55.5_N20000_overlap: 39 to 71 Pa along x) shows it here.
    The slabs' mean is the contact p of the box (of ``region``) exactly."""
    box = np.asarray(packing.box if region is None else region, float)
    if isinstance(bins, bool) or not isinstance(bins, (int, np.integer)) or bins < 1:
        raise AnalysisInputError(f"bins must be an int >= 1, got {bins!r}")
    out = {}
    for a, name in enumerate("xyz"):
        edges = np.linspace(box[a, 0], box[a, 1], bins + 1)
        row = []
        for lo, hi in zip(edges[:-1], edges[1:]):
            region = box.copy()
            region[a] = (lo, hi)
            row.append(stress(packing, region=region, convention="midpoint")["p"])
        out[name] = row
    return out


def slab_noise(packing: Packing, region, slabs: int = 4, min_cell_d: float = 4.0) -> dict:
    """How much a slab's contact p scatters by chance: the region cut into C^3 equal cells
    (C a multiple of ``slabs``, cells at least ``min_cell_d`` mean diameters wide where the
    region allows), each cell's p from the contacts whose branch midpoint lies in it; the
    cells' spread about an additive profile (the mean of each layer of cells along x, y and z,
    so that graded slabs do not count as scatter) over the square root of the cells per slab,
    relative to the region's p. Force chains correlate cells a few
    d apart, so this is a lower bound of the noise (on the tilted N = 10000 references 0.016-0.017
    with 1 d cells, 0.019-0.026 with the default's 5.2 d cells). Returns {"relative_sd",
    "cells", "cell_diameters", "cells_per_slab"}; relative_sd None when the region's p is not
    positive."""
    if isinstance(slabs, bool) or not isinstance(slabs, (int, np.integer)) or slabs < 1:
        raise AnalysisInputError(f"slabs must be an int >= 1, got {slabs!r}")
    if not (np.isfinite(min_cell_d) and min_cell_d > 0):
        raise AnalysisInputError(f"min_cell_d must be a finite number of diameters > 0, got "
                                 f"{min_cell_d!r}")
    region = np.asarray(region, float)
    pr = _rows_of(packing, packing.pairs, "contacts")
    pos = np.asarray(packing.positions, float)
    bvec, mid = _branches(packing, pr, pos, np.asarray(packing.box, float))
    trace = -np.einsum("ca,ca->c", np.asarray(packing.force, float), bvec) / 3.0
    d = 2.0 * float(np.mean(packing.radii))
    side = region[:, 1] - region[:, 0]
    per_slab = max(1, int(np.min(side) / (slabs * min_cell_d * d)))
    n = slabs * per_slab
    cell = side / n
    idx = np.floor((mid - region[:, 0]) / cell).astype(np.int64)
    ok = np.all((idx >= 0) & (idx < n), axis=1)
    cells = np.zeros((n, n, n))
    np.add.at(cells, tuple(idx[ok].T), trace[ok])
    cells /= float(np.prod(cell))
    mean = float(cells.mean())
    # residuals of an additive profile (the cells' mean per layer along each axis): a gradient
    # along y or z is not counted as scatter of the x slabs
    layers = [cells.mean(axis=tuple(b for b in range(3) if b != a)) for a in range(3)]
    resid = cells - layers[0][:, None, None] - layers[1][None, :, None] \
        - layers[2][None, None, :] + 2.0 * mean
    dof = n ** 3 - 3 * (n - 1) - 1
    count = n ** 3 // slabs
    sd = float(np.sqrt(np.sum(resid ** 2) / dof / count))
    return {"relative_sd": sd / mean if mean > 0 else None, "cells": n,
            "cell_diameters": float(np.min(cell) / d), "cells_per_slab": count}


# --------------------------------------------------------------------------- summary
