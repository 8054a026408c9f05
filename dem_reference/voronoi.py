"""Voronoi cells of grain centres in a walled or periodic box: volumes, faces, neighbours, areas.

:func:`tessellate` computes the ordinary (not radical) Voronoi tessellation of the centres clipped
to the box (or, along periodic axes, of the centres and their periodic images: ``periodic=``),
with pyvoro2 (the voro++ library, ``backend="pyvoro2"``, the default) or with this
package's numba port of the same cell-clipping algorithm (``backend="numba"``,
:mod:`dem_reference.analysis_voronoi_numba`). The result is a :class:`Cells` of flat arrays: cell
volumes, and per face its owner cell, its neighbour (a row index, or a negative wall code
``-1..-6`` = xlo xhi ylo yhi zlo zhi, the voro++ convention) and its area.

Periodic axes (``periodic=(True, True, True)`` for a LIGGGHTS ``boundary p p p`` box, or any
mix): the box along them is one period, not walls; centres outside it are wrapped in, two centres
closer than the separation limit by the minimum image are refused, and a face towards a
neighbour's periodic image names that neighbour's row (the cells then tile the box: their volumes
sum to its volume, to rounding). pyvoro2 only (voro++'s ``OrthorhombicCell``); the numba backend
handles walled boxes and refuses periodic axes. In a box smaller than about two spacings a cell
can touch its own image: such a face names its own row.

Backends: on an 80000-grain packing both give the same face counts and neighbour sets for every
cell and volumes within 6e-11 (one cell; where they differ the numba one agrees with qhull's
half-space intersection to 1e-15). pyvoro2 spends most of its time in Python (a pure-Python
duplicate scan, one Python object per vertex and face) and takes ~6x the voro++ command-line
round trip there; the numba backend takes ~0.5x (benchmarks/voronoi_analysis.py). Its first use
compiles for ~20 s (cached on disk afterwards).

Face areas are computed here with numpy from pyvoro2's ordered face vertices (vector area of the
polygon, a triangle fan from its first vertex).

Coordinates are shifted to the box corner and divided by a length unit (default: the mean spacing
``(V_box / n)**(1/3)``) before the tessellation and scaled back after, so voro++'s absolute
tolerances (points closer than 1e-5 are refused) act in units of the grain spacing whatever the
units of the input (metres for LIGGGHTS).

Bad input raises :class:`VoronoiInputError` subclasses (all ``InvalidInputError``/``ValueError``):
:class:`PointsOutsideBoxError` for centres outside the walls and :class:`CoincidentPointsError` for
two centres closer than ``1e-5`` length units.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from itertools import chain

import numpy as np
from scipy.spatial import cKDTree

from . import cell
from .errors import InvalidInputError

__all__ = ["Cells", "tessellate", "VoronoiInputError", "PointsOutsideBoxError",
           "CoincidentPointsError", "WALL_CODES", "MIN_SEPARATION"]

#: neighbour codes of the six walls in ``Cells.face_neighbor`` (as voro++ / pyvoro2 number them)
WALL_CODES = {"xlo": -1, "xhi": -2, "ylo": -3, "yhi": -4, "zlo": -5, "zhi": -6}
#: centres closer than this (in length units, default the mean spacing) are refused
MIN_SEPARATION = 1e-5
BACKENDS = ("pyvoro2", "numba")


class VoronoiInputError(InvalidInputError):
    """Points or box that cannot be tessellated; the message says what is wrong and what to do."""


class PointsOutsideBoxError(VoronoiInputError):
    """A centre lies outside the walls (``lo <= x <= hi`` is required on every axis)."""


class CoincidentPointsError(VoronoiInputError):
    """Two centres (nearly) coincide: their Voronoi cells are undefined."""


def check_periodic(periodic) -> np.ndarray:
    """``periodic`` as a (3,) bool array (None: no periodic axis); VoronoiInputError otherwise."""
    if periodic is None:
        return np.zeros(3, bool)
    arr = np.asarray(periodic)
    if arr.shape != (3,) or not all(isinstance(v, (bool, np.bool_)) for v in arr.tolist()):
        raise VoronoiInputError(f"periodic must be three booleans (one per axis x, y, z), got "
                                f"{periodic!r}; e.g. Packing.periodic or (True, True, True)")
    return arr.astype(bool)


@dataclass(frozen=True)
class Cells:
    """Voronoi cells of ``n`` points, as flat arrays (rows as the input points).

    ``volume[i]``: cell volume. Faces of cell ``i`` are ``face_ptr[i]:face_ptr[i+1]``;
    per face ``face_neighbor`` (row of the neighbouring point, or a negative wall code, see
    :data:`WALL_CODES`) and ``face_area``. Every interior face appears twice (once per cell).
    ``periodic``: the periodic axes (no wall faces there; faces across the period name the
    neighbour's row).
    """

    volume: np.ndarray
    face_ptr: np.ndarray
    face_neighbor: np.ndarray
    face_area: np.ndarray
    box: np.ndarray
    length_unit: float
    backend: str
    meta: dict = field(default_factory=dict)
    periodic: np.ndarray = field(default_factory=lambda: np.zeros(3, bool))

    @property
    def n(self) -> int:
        return int(self.volume.shape[0])

    @property
    def face_owner(self) -> np.ndarray:
        """Row of the cell each face belongs to, (F,)."""
        return np.repeat(np.arange(self.n), np.diff(self.face_ptr))

    def n_faces(self, min_area: float = 0.0, walls: bool = True) -> np.ndarray:
        """Faces per cell with area > ``min_area`` (all faces for 0); ``walls=False`` skips wall faces.

        ``min_area`` is in the units of ``face_area`` (the input length squared).
        """
        keep = self.face_area > min_area if min_area > 0 else np.ones(self.face_area.shape, bool)
        if not walls:
            keep &= self.face_neighbor >= 0
        return np.bincount(self.face_owner[keep], minlength=self.n).astype(np.int64)

    def neighbours(self, i: int, min_area: float = 0.0) -> np.ndarray:
        """Rows of the grains sharing a face with cell ``i`` (walls excluded), face area > min_area."""
        s = slice(self.face_ptr[i], self.face_ptr[i + 1])
        nb, a = self.face_neighbor[s], self.face_area[s]
        return nb[(nb >= 0) & ((a > min_area) if min_area > 0 else True)]

    def faces_of(self, i: int):
        """(neighbour codes, areas) of the faces of cell ``i``."""
        s = slice(self.face_ptr[i], self.face_ptr[i + 1])
        return self.face_neighbor[s], self.face_area[s]


# --------------------------------------------------------------------------- input checks
def check_points(points, box, *, min_separation=MIN_SEPARATION, length_unit=None, periodic=None,
                 tilt=None):
    """Validated (points (n,3) float, box (3,2) float, length unit); raises VoronoiInputError.

    Along ``periodic`` axes the points are wrapped into the box (not refused) and the separation
    check uses the minimum image. A triclinic box (``tilt``, fully periodic): the points are
    wrapped into the tilted cell and the separation is checked in its unsheared coordinates
    (fractional times the side lengths: off by at most the tilt strain, harmless for a check of
    coincident points)."""
    periodic = check_periodic(periodic)
    pts, box = _check_arrays(points, box)
    lo, hi = box[:, 0], box[:, 1]
    tilted = tilt is not None and bool(np.any(np.asarray(tilt, float) != 0))
    if tilted:
        pts = cell.wrap(pts, box, periodic, tilt)
    elif periodic.any():
        pts = _wrap(pts, box, periodic)
    outside = (pts < lo) | (pts > hi)
    outside[:, periodic] = False
    out = np.flatnonzero(np.any(outside, axis=1))
    if out.size:
        k = int(out[0])
        raise PointsOutsideBoxError(
            f"{out.size} point(s) outside the walls, e.g. row {k} at {pts[k].tolist()} for walls "
            f"lo={lo.tolist()} hi={hi.tolist()}; every centre must satisfy lo <= x <= hi. Use the "
            "wall positions of the same state as the grain positions (or widen the box).")
    if length_unit is None:
        length_unit = float(np.prod(hi - lo) / pts.shape[0]) ** (1.0 / 3.0)
    length_unit = float(length_unit)
    if not (np.isfinite(length_unit) and length_unit > 0):
        raise VoronoiInputError(f"length_unit must be a positive number, got {length_unit!r}")
    if pts.shape[0] > 1:
        _check_separation(pts, box, periodic, tilt if tilted else None, min_separation, length_unit)
    return pts, box, length_unit


def _check_arrays(points, box):
    """(points, box) as float arrays of shapes (n, 3) and (3, 2), finite, lo < hi, n >= 1."""
    try:
        pts = np.asarray(points, dtype=float)
        box = np.asarray(box, dtype=float)
    except (TypeError, ValueError) as exc:
        raise VoronoiInputError(f"points and box must be numeric arrays ({exc})") from None
    if box.shape != (3, 2) or not np.isfinite(box).all() or np.any(box[:, 1] <= box[:, 0]):
        raise VoronoiInputError(f"box must be a finite (3, 2) array of (lo, hi) with lo < hi on each "
                                f"axis, got {box.tolist() if box.size <= 12 else box.shape}")
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise VoronoiInputError(f"points must have shape (n, 3), got {pts.shape}")
    if pts.shape[0] == 0:
        raise VoronoiInputError("no points: a Voronoi tessellation needs at least one grain")
    if not np.isfinite(pts).all():
        bad = int(np.flatnonzero(~np.isfinite(pts).all(axis=1))[0])
        raise VoronoiInputError(f"point row {bad} is not finite ({pts[bad].tolist()}); "
                                "drop or fix NaN/inf positions")
    return pts, box


def _check_separation(pts, box, periodic, tilt, min_separation, length_unit):
    """Refuse two points closer than min_separation x length_unit (minimum image along the
    periodic axes; a tilted cell in its unsheared coordinates)."""
    lo, hi = box[:, 0], box[:, 1]
    if periodic.any():  # minimum image along the periodic axes (boxsize 0: not periodic)
        size = np.where(periodic, hi - lo, 0.0)
        shifted = (cell.fractional(pts, box, tilt) * (hi - lo) if tilt is not None
                   else pts - np.where(periodic, lo, 0.0))
        shifted[:, periodic] = np.minimum(shifted[:, periodic], np.nextafter(size[periodic], 0))
        tree = cKDTree(shifted, boxsize=size)
    else:
        tree = cKDTree(pts)
    close = tree.query_pairs(min_separation * length_unit, output_type="ndarray")
    if close.size:
        i, j = (int(v) for v in close[0])
        raise CoincidentPointsError(
            f"{len(close)} pair(s) of points closer than {min_separation:g} x {length_unit:.4g} "
            f"(the length unit), e.g. rows {i} and {j} at {pts[i].tolist()} and "
            f"{pts[j].tolist()}: their cells are undefined. Remove duplicated grains (a dump "
            "holding the same atom twice?) before the tessellation.")


def _wrap(pts, box, periodic):
    """Points wrapped into [lo, hi) along the periodic axes."""
    out = np.array(pts, float)
    for a in np.flatnonzero(periodic):
        lo, length = box[a, 0], box[a, 1] - box[a, 0]
        out[:, a] = lo + np.mod(out[:, a] - lo, length)
        out[out[:, a] >= box[a, 1], a] = lo  # (mod of a tiny negative rounds up to length)
    return out


def _scaled(pts, box, unit):
    """Coordinates relative to the box corner in length units; points on the hi walls nudged in
    (along periodic axes the points are already wrapped into [lo, hi))."""
    lo = box[:, 0]
    x = (pts - lo) / unit
    ext = (box[:, 1] - lo) / unit
    top = np.nextafter(ext, 0.0)
    x = np.minimum(np.maximum(x, 0.0), top)  # [0, ext): pyvoro2's half-open primary domain
    return np.ascontiguousarray(x), ext


# --------------------------------------------------------------------------- face areas
def polygon_areas(vertices, face_len, face_vert):
    """Areas of planar polygons: ``face_vert`` holds each polygon's cyclic vertex rows, back to back.

    Vector area by a triangle fan from the polygon's first vertex (exact for planar polygons,
    convex or not).
    """
    face_len = np.asarray(face_len, dtype=np.int64)
    nf = face_len.size
    start = np.concatenate(([0], np.cumsum(face_len)[:-1])) if nf else np.zeros(0, np.int64)
    ntri = np.maximum(face_len - 2, 0)
    tri_face = np.repeat(np.arange(nf), ntri)
    first = np.repeat(start, ntri)
    k = np.arange(tri_face.size) - np.repeat(np.cumsum(ntri) - ntri, ntri) + 1
    a = vertices[face_vert[first]]
    b = vertices[face_vert[first + k]]
    c = vertices[face_vert[first + k + 1]]
    cr = np.cross(b - a, c - a)
    vec = np.column_stack([np.bincount(tri_face, cr[:, m], minlength=nf) for m in range(3)])
    return 0.5 * np.sqrt(np.einsum("ij,ij->i", vec, vec))


# --------------------------------------------------------------------------- backends
def _pyvoro2_cells(x, ext, periodic=None, vectors=None):
    """``vectors`` (3, 3), rows a, b, c: a fully periodic triclinic cell (``ext`` unused)."""
    import pyvoro2

    n = x.shape[0]
    if vectors is not None:
        domain = pyvoro2.PeriodicCell(tuple(tuple(float(v) for v in row) for row in vectors))
    elif periodic is not None and np.any(periodic):
        bounds = tuple((0.0, float(e)) for e in ext)
        domain = pyvoro2.OrthorhombicCell(bounds, periodic=tuple(bool(v) for v in periodic))
    else:
        domain = pyvoro2.Box(tuple((0.0, float(e)) for e in ext))
    try:
        cells = pyvoro2.compute(x, domain=domain, return_adjacency=False, output="cells")
    except ValueError as exc:  # checked above; anything left is pyvoro2's own refusal
        raise VoronoiInputError(f"pyvoro2 refused the points: {exc}") from None
    if len(cells) != n:
        raise VoronoiInputError(f"pyvoro2 returned {len(cells)} cells for {n} points")
    ids = np.fromiter((c["id"] for c in cells), np.int64, n)
    if not np.array_equal(ids, np.arange(n)):
        order = np.argsort(ids)
        cells = [cells[k] for k in order]
    volume = np.fromiter((c["volume"] for c in cells), float, n)
    vlists = [c["vertices"] for c in cells]
    nv = np.fromiter(map(len, vlists), np.int64, n)
    verts = np.fromiter(chain.from_iterable(chain.from_iterable(vlists)), float,
                        3 * int(nv.sum())).reshape(-1, 3)
    flists = [c["faces"] for c in cells]
    nf = np.fromiter(map(len, flists), np.int64, n)
    faces = list(chain.from_iterable(flists))
    nb = np.fromiter((f["adjacent_cell"] for f in faces), np.int64, len(faces))
    fv = [f["vertices"] for f in faces]
    flen = np.fromiter(map(len, fv), np.int64, len(fv))
    fvert = np.fromiter(chain.from_iterable(fv), np.int64, int(flen.sum()))
    voff = np.concatenate(([0], np.cumsum(nv)[:-1]))
    fvert += np.repeat(np.repeat(voff, nf), flen)  # local -> global vertex rows
    area = polygon_areas(verts, flen, fvert)
    ptr = np.concatenate(([0], np.cumsum(nf))).astype(np.int64)
    return volume, ptr, nb, area


def _ptr(nf):
    return np.concatenate(([0], np.cumsum(nf))).astype(np.int64)


def _runs(starts, counts):
    """Indices of the runs [starts[i], starts[i] + counts[i]) one after another, and their ptr."""
    new_ptr = _ptr(counts)
    return np.repeat(starts, counts) + (np.arange(new_ptr[-1]) - np.repeat(new_ptr[:-1], counts)), new_ptr


def _gather(ptr, rows):
    """Face indices of the cells ``rows`` (in that order) and their counts."""
    return _runs(ptr[:-1][rows], np.diff(ptr)[rows])


def clip_cells(x, ext, block=1.0):
    """Cells of the points x (n, 3) in the box [0, ext): (volume, face_ptr, face_neighbor, face_area).

    ``block``: block edge of the neighbour search, in the units of x (about one point per block
    when x is in units of the mean spacing, as voronoi.tessellate passes it). Cells the clipping
    code cannot finish are computed with pyvoro2; their rows are kept in
    ``clip_cells.fallback`` after each call.
    """
    x = np.ascontiguousarray(x, dtype=float)
    ext = np.asarray(ext, dtype=float)
    n = x.shape[0]
    nbk = np.maximum(1, np.minimum((ext / block).astype(np.int64), 1 << 20)).astype(np.int64)
    while int(np.prod(nbk)) > 8 * n + 64:  # sparse points in a large box: coarser blocks
        nbk = np.maximum(1, nbk // 2)
    # block order for memory locality (results mapped back to the input rows below)
    bid = np.ravel_multi_index(tuple(np.minimum((x / ext * nbk).astype(np.int64), nbk - 1).T),
                               tuple(nbk))
    order = np.argsort(bid, kind="stable")
    xs = np.ascontiguousarray(x[order])
    vol = np.zeros(n)
    nf = np.zeros(n, np.int64)
    status = np.zeros(n, np.int64)
    cap = max(64, 18 * n)
    nb = np.empty(cap, np.int64)
    area = np.empty(cap)
    r, pos = 0, 0
    from .analysis_voronoi_numba import _cells    # numba compiles at first use
    while True:
        r, pos = _cells(xs, ext, nbk, r, pos, vol, nf, nb, area, status)
        if r >= n:
            break
        cap *= 2
        nb = np.concatenate((nb[:pos], np.empty(cap - pos, np.int64)))
        area = np.concatenate((area[:pos], np.empty(cap - pos)))
    nb, area = nb[:pos], area[:pos]
    nb = np.where(nb >= 0, order[np.maximum(nb, 0)], nb)  # sorted rows -> input rows
    inv = np.empty(n, np.int64)
    inv[order] = np.arange(n)
    idx, ptr = _gather(_ptr(nf), inv)
    vol, nb, area, status = vol[inv], nb[idx], area[idx], status[inv]
    bad = np.flatnonzero(status != 0)
    clip_cells.fallback = bad
    if bad.size:
        pv, pptr, pnb, parea = _pyvoro2_cells(x, ext)
        vol, ptr, nb, area = _replace(vol, ptr, nb, area, pv, pptr, pnb, parea, bad)
    return vol, ptr, nb, area


def _replace(vol, ptr, nb, area, pv, pptr, pnb, parea, rows):
    """Cells ``rows`` taken from the second set (pv, pptr, pnb, parea), the others from the first."""
    use = np.zeros(vol.shape[0], bool)
    use[rows] = True
    counts = np.where(use, np.diff(pptr), np.diff(ptr))
    idx, new_ptr = _runs(np.where(use, pptr[:-1], ptr[:-1]), counts)
    fp = np.repeat(use, counts)
    nb2 = np.empty(new_ptr[-1], np.int64)
    area2 = np.empty(new_ptr[-1])
    nb2[fp], area2[fp] = pnb[idx[fp]], parea[idx[fp]]
    nb2[~fp], area2[~fp] = nb[idx[~fp]], area[idx[~fp]]
    return np.where(use, pv, vol), new_ptr, nb2, area2


clip_cells.fallback = np.zeros(0, np.int64)


def tessellate(points, box, *, backend: str = "pyvoro2", length_unit: float | None = None,
               periodic=None, tilt=None) -> Cells:
    """Voronoi cells of ``points`` (n, 3) inside the walls ``box`` (3, 2) of (lo, hi).

    ``periodic``: three booleans (e.g. ``Packing.periodic``); along a periodic axis the box is
    one period (no walls; see the module docstring). ``backend``: ``"pyvoro2"`` (voro++ through
    pyvoro2, the default) or ``"numba"`` (this package's own cell-clipping code,
    :mod:`dem_reference.analysis_voronoi_numba`; same cells, several times faster; walled boxes
    only). ``length_unit``: see the module docstring. Raises :class:`PointsOutsideBoxError`,
    :class:`CoincidentPointsError` or :class:`VoronoiInputError`.
    """
    if backend not in BACKENDS:
        raise VoronoiInputError(f"backend must be one of {BACKENDS}, got {backend!r}")
    periodic = check_periodic(periodic)
    if backend == "numba" and periodic.any():
        raise VoronoiInputError("the numba Voronoi backend handles walled boxes only; this box is "
                                f"periodic along {''.join('xyz'[a] for a in np.flatnonzero(periodic))}"
                                ": use backend='pyvoro2' (--voronoi-backend pyvoro2)")
    tilted = tilt is not None and bool(np.any(np.asarray(tilt, float) != 0))
    if tilted and (backend != "pyvoro2" or not periodic.all()):
        raise VoronoiInputError("a triclinic box (tilt != 0) needs a fully periodic box and the "
                                f"pyvoro2 backend; got periodic {periodic.tolist()}, backend {backend!r}")
    pts, box, unit = check_points(points, box, length_unit=length_unit, periodic=periodic,
                                  tilt=tilt if tilted else None)
    if tilted:                # the tilted cell from the origin, in length units
        x = np.ascontiguousarray((pts - box[:, 0]) / unit)
        volume, ptr, nb, area = _pyvoro2_cells(x, None, vectors=cell.lattice(box, tilt).T / unit)
    elif backend == "pyvoro2":
        x, ext = _scaled(pts, box, unit)
        volume, ptr, nb, area = _pyvoro2_cells(x, ext, periodic)
    else:
        x, ext = _scaled(pts, box, unit)
        volume, ptr, nb, area = clip_cells(x, ext)
    return Cells(volume=volume * unit**3, face_ptr=ptr, face_neighbor=nb, face_area=area * unit**2,
                 box=box.copy(), length_unit=unit, backend=backend, periodic=periodic.copy())
