"""Analysis of a static packing: per-grain table (Voronoi cells, contacts, pressure, rattlers); the
descriptive summary (packing fraction, coordination) is in ``analysis_summary``, the contact
stress in ``stress``, the k-gamma fits of the table in ``ensembles.stats.packing`` (a later
stage of the pipeline).

Definitions (also written into every summary under ``"definitions"``):

* **d**: the mean grain diameter, 2 <r>. Face-area cuts are in d^2, distances in d.
* **contacts** z_i: number of *force-bearing* grain-grain contacts of grain i, i.e. listed contacts
  with |F_normal| > threshold, threshold = max(force_threshold, 1e-9) x <|F_normal|> (mean over
  all listed grain-grain contacts). Default force_threshold = 0: every contact that carries a
  force counts; the 1e-9 floor only drops numerically zero contacts. ``contacts_all`` counts every
  listed contact (LIGGGHTS lists the overlapping pairs), ``wall_contacts`` the force-bearing wall
  contacts (|wall normal force| > the same threshold).
* **pressure** p_i = sum over the grain-grain contacts of i of |F_normal| (all listed contacts, the
  threshold only affects counting). Wall contacts are not included: interior grains have none,
  and the paper's p is the sum of the normal contact forces (units of force).
* **faces**: number of faces of the Voronoi cell (ordinary Voronoi of the centres, clipped by the
  walls; wall faces included, interior cells have none). **faces_cut**: faces with area above
  face_area_cut x d^2 (default 1e-3 d^2, see FACE_AREA_CUT). **volume**: Voronoi cell volume.
* **interior**: centre at least interior_diameters x d (default 3) from every wall. Along a
  periodic axis (``Packing.periodic``) there is no wall: a triply periodic packing (``python -m
  dem_reference run --boundary periodic``) has every grain interior, and its Voronoi cells are
  those of the periodic box (they tile it; faces across the period name the neighbour's row).
* **rattler** (rule stated in the summary):
  - ``"load"`` (default): a grain is a rattler if it cannot carry load: fewer than 2
    force-bearing contacts (grain-grain plus wall). One contact cannot balance a nonzero force,
    but with friction two (opposed along the line of the contact points) or three can, so the d+1
    rule would wrongly drop loaded z = 2, 3 grains (a trial at 55.5 Pa had them at ~0.3 and ~0.6
    of the mean pressure). Iterated: contacts with rattlers stop counting, to a fixed point.
  - ``"dplus1"``: fewer than d + 1 = 4 force-bearing contacts (the frictionless isostatic
    criterion), one pass, not iterated: with friction the mean z is ~4.3, and the iterated rule
    (the 4-core of the contact network) can remove most of the packing; the sensitivity table
    shows the iterated variant too (``"dplus1_iterated"``).
  - ``"none"``: no grain is a rattler.
  The summary's sensitivity table also gives ``"p>0"`` (grains with no force-bearing contact
  only, not iterated).
"""
from __future__ import annotations

import csv
import os

import numpy as np

from .checks import real
from .errors import InvalidInputError
from .packing import Packing
from .voronoi import tessellate

__all__ = ["GrainTable", "analyse", "rattlers", "force_bearing", "AnalysisInputError",
           "RATTLER_RULES", "FACE_AREA_CUT", "VMIN_OVER_VGRAIN"]   # summary: analysis_summary; stress: stress

#: default face-area cut in d^2. Measured on phi = 0.60 packings (shared/notes/voronoi.md): 1.6 %
#: of the interior faces are below 1e-3 d^2, and mean s drops from 14.41 to 14.18. A face of
#: 1e-3 d^2 is ~0.03 d across, well above the grain overlaps at these pressures (~1e-3 d) and the
#: dump precision (1e-12 relative), so faces below it are the ones that appear or vanish when the
#: grains move by their overlap: not a neighbour relation in any physical sense. Raw counts
#: (``faces``) are always reported beside it.
FACE_AREA_CUT = 1e-3
#: |F_normal| below this fraction of the mean normal force is numerically zero
ZERO_FORCE = 1e-9
#: V_min / v_grain for the volume fits (the paper's location; regular dodecahedron about a sphere).
#: Its one home: ``ensembles.stats.packing`` and the studies import it from here.
VMIN_OVER_VGRAIN = 1.3250
RATTLER_RULES = {"load": (2, True), "dplus1": (4, False), "none": (0, False)}
_SENSITIVITY = (("none", 0, False, "keep all grains (p = 0 grains too)"),
                ("p>0", 1, False, "drop grains with no force-bearing contact"),
                ("load", 2, True, "drop grains with < 2 force-bearing contacts, iterated (default)"),
                ("dplus1", 4, False, "drop grains with < 4 force-bearing contacts, one pass"),
                ("dplus1_iterated", 4, True, "drop grains with < 4 force-bearing contacts, iterated "
                 "(the 4-core of the network)"))
FORMAT = "dem_reference.analysis/1"


class AnalysisInputError(InvalidInputError):
    """A packing that cannot be analysed (empty, inconsistent arrays, unknown ids, bad options)."""


# --------------------------------------------------------------------------- the table
_COLUMNS = (("id", "int"), ("contacts", "int"), ("faces", "int"), ("faces_cut", "int"),
            ("volume", "float"), ("pressure", "float"), ("interior", "bool"), ("rattler", "bool"),
            ("contacts_all", "int"), ("wall_contacts", "int"), ("radius", "float"),
            ("x", "float"), ("y", "float"), ("z", "float"))
_DTYPES = {"int": np.int64, "float": np.float64, "bool": np.bool_}


class GrainTable:
    """Per-grain columns as numpy arrays (rows as ``packing.ids``), plus ``meta`` (the definitions
    and parameters used).

    Columns: id, contacts, faces, faces_cut, volume, pressure, interior, rattler, contacts_all,
    wall_contacts, radius, x, y, z (see the module docstring). Access as ``table.volume`` or
    ``table["volume"]``; ``table.select(interior=True, rattler=False)`` keeps the rows matching
    every condition; ``to_csv`` / ``from_csv`` write and read a CSV whose first row is the
    column names (booleans as True/False, floats with 17 significant digits). ``cells``: the
    :class:`~dem_reference.voronoi.Cells` behind the face columns (neighbour rows and face areas;
    ``packing.ids[table.cells.neighbours(i)]`` are LIGGGHTS ids), None after ``from_csv`` or
    ``select``.
    """

    COLUMNS = tuple(name for name, _ in _COLUMNS)
    KINDS = dict(_COLUMNS)

    def __init__(self, columns: dict, meta: dict | None = None):
        missing = [c for c in self.COLUMNS if c not in columns]
        if missing:
            raise AnalysisInputError(f"GrainTable needs the columns {missing}")
        n = len(columns["id"])
        self._cols = {}
        for name in self.COLUMNS:
            arr = np.asarray(columns[name], dtype=_DTYPES[self.KINDS[name]])
            if arr.shape != (n,):
                raise AnalysisInputError(f"column {name!r} has shape {arr.shape}, expected ({n},)")
            self._cols[name] = arr
        self.meta = dict(meta or {})
        self.cells = None

    def __getattr__(self, name):
        cols = self.__dict__.get("_cols")
        if cols is not None and name in cols:
            return cols[name]
        raise AttributeError(name)

    def __getitem__(self, name):
        try:
            return self._cols[name]
        except KeyError:
            raise KeyError(f"no column {name!r}; columns are {', '.join(self.COLUMNS)}") from None

    def __len__(self):
        return len(self._cols["id"])

    def __repr__(self):
        return (f"GrainTable({len(self)} grains, {int(self.interior.sum())} interior, "
                f"{int(self.rattler.sum())} rattlers; columns {', '.join(self.COLUMNS)})")

    @property
    def columns(self) -> tuple:
        return self.COLUMNS

    def mask(self, **conditions) -> np.ndarray:
        """Boolean row mask: every ``column=value`` condition holds."""
        keep = np.ones(len(self), bool)
        for name, value in conditions.items():
            kind = self.KINDS.get(name)
            if kind is None:
                raise AnalysisInputError(f"no column {name!r}; columns are {', '.join(self.COLUMNS)}")
            ok = (isinstance(value, (bool, np.bool_)) if kind == "bool" else
                  np.ndim(value) == 0 and isinstance(value, (int, float, np.integer, np.floating))
                  and not isinstance(value, (bool, np.bool_)))
            if not ok:
                want = "True or False" if kind == "bool" else "one number"
                raise AnalysisInputError(f"{name} must be {want} to select on, got {value!r}"
                                         + (" (for several values combine masks with |)"
                                            if np.ndim(value) else ""))
            keep &= self[name] == value
        return keep

    def select(self, **conditions) -> "GrainTable":
        """A new table of the rows matching every ``column=value`` (e.g. interior=True, rattler=False)."""
        keep = self.mask(**conditions)
        return GrainTable({k: v[keep] for k, v in self._cols.items()}, self.meta)

    def as_dict(self) -> dict:
        return dict(self._cols)

    def to_csv(self, path) -> None:
        """Write the table: header row of column names, one row per grain."""
        fmt = {"int": lambda v: str(int(v)), "bool": lambda v: "True" if v else "False",
               "float": lambda v: repr(float(v))}
        conv = [(self._cols[c], fmt[self.KINDS[c]]) for c in self.COLUMNS]
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(self.COLUMNS)
            for r in range(len(self)):
                w.writerow([f(col[r]) for col, f in conv])

    @classmethod
    def from_csv(cls, path) -> "GrainTable":
        """Read a table written by :meth:`to_csv` (``meta`` is not stored in the CSV)."""
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
        if not rows or tuple(rows[0][:len(cls.COLUMNS)]) != cls.COLUMNS:
            raise AnalysisInputError(f"{path}: not a GrainTable CSV (header must start with "
                                     f"{','.join(cls.COLUMNS)})")
        head = rows[0]
        data = rows[1:]
        short = [i + 2 for i, r in enumerate(data) if len(r) != len(head)]
        if short:
            raise AnalysisInputError(f"{path}: line {short[0]} has {len(data[short[0] - 2])} fields, "
                                     f"the header {len(head)}")
        cols = {}
        for k, name in enumerate(head):
            if name not in cls.KINDS:
                continue
            vals = [r[k] for r in data]
            kind = cls.KINDS[name]
            if kind == "bool":
                bad = sorted(set(vals) - {"True", "False"})
                if bad:
                    raise AnalysisInputError(f"{path}: column {name!r} must hold True or False, "
                                             f"got {bad[0]!r}")
                cols[name] = np.array([v == "True" for v in vals], bool)
            else:
                cols[name] = np.array(vals, dtype=_DTYPES[kind]) if vals else np.zeros(0, _DTYPES[kind])
        return cls(cols)


# --------------------------------------------------------------------------- checks
def _rows_of(packing, ids, what):
    ids = np.asarray(ids, dtype=np.int64)
    if ids.size == 0:
        return np.zeros(ids.shape, np.int64)
    order = np.argsort(packing.ids, kind="stable")
    pos = np.minimum(np.searchsorted(packing.ids, ids.ravel(), sorter=order), packing.n_grains - 1)
    rows = order[pos]
    bad = packing.ids[rows] != ids.ravel()
    if np.any(bad):
        raise AnalysisInputError(f"{what} name grain id(s) {np.unique(ids.ravel()[bad])[:10].tolist()} "
                                 "absent from the grain list; the contact and grain data are from "
                                 "different states")
    return rows.reshape(ids.shape)


def _check(packing: Packing):
    if not isinstance(packing, Packing):
        raise AnalysisInputError(f"expected a dem_reference.Packing, got {type(packing).__name__}")
    n = packing.n_grains
    if n == 0:
        raise AnalysisInputError("empty packing (no grains): nothing to analyse; check the atom "
                                 "dump of the run")
    pos = np.asarray(packing.positions, float)
    rad = np.asarray(packing.radii, float)
    if pos.shape != (n, 3) or rad.shape != (n,):
        raise AnalysisInputError(f"positions {pos.shape} / radii {rad.shape} do not match {n} ids")
    if not (np.isfinite(pos).all() and np.isfinite(rad).all()) or np.any(rad <= 0):
        raise AnalysisInputError("positions and radii must be finite, radii > 0")
    if np.unique(packing.ids).size != n:
        raise AnalysisInputError("duplicate grain ids; each grain must appear once")
    m = packing.n_contacts
    for name in ("force", "force_normal", "force_tangential"):
        arr = np.asarray(getattr(packing, name))
        if arr.shape != (m, 3) or not np.isfinite(arr).all():
            raise AnalysisInputError(f"contact array {name} must be finite with shape ({m}, 3), "
                                     f"got {arr.shape}")
    if np.asarray(packing.pairs).shape != (m, 2):
        raise AnalysisInputError(f"pairs must have shape (M, 2), got {np.asarray(packing.pairs).shape}")
    w = len(packing.wall_grain)
    if np.asarray(packing.wall_force).shape != (w, 3) or len(packing.wall_index) != w:
        raise AnalysisInputError("wall_index, wall_grain and wall_force must have one row per wall contact")
    if len(packing.wall_index) and (np.min(packing.wall_index) < 0 or np.max(packing.wall_index) > 5):
        raise AnalysisInputError("wall_index must lie in 0..5 (xlo xhi ylo yhi zlo zhi)")


# --------------------------------------------------------------------------- contacts, rattlers
def force_bearing(packing: Packing, force_threshold: float = 0.0):
    """(bearing mask per contact, bearing mask per wall contact, absolute threshold, mean |F_n|).

    Threshold = max(force_threshold, ZERO_FORCE) x mean |F_normal| over the grain-grain contacts.
    """
    if not (np.isfinite(force_threshold) and force_threshold >= 0):
        raise AnalysisInputError(f"force_threshold must be >= 0 (a fraction of the mean normal "
                                 f"force), got {force_threshold!r}")
    fn = np.linalg.norm(np.asarray(packing.force_normal, float), axis=1)
    mean_fn = float(fn.mean()) if fn.size else 0.0
    thr = max(force_threshold, ZERO_FORCE) * mean_fn
    wf = _wall_normal(packing)
    return fn > thr, np.abs(wf) > thr, thr, mean_fn


def _wall_normal(packing):
    """Normal component of each wall-contact force (along the wall's axis), (W,)."""
    wi = np.asarray(packing.wall_index, np.int64)
    if wi.size == 0:
        return np.zeros(0)
    return np.asarray(packing.wall_force, float)[np.arange(wi.size), wi // 2]


def rattlers(n, pairs_rows, bearing, wall_rows, wall_bearing, min_contacts, iterate=True):
    """Rattler mask: grains with fewer than ``min_contacts`` force-bearing contacts (grain-grain
    plus wall); with ``iterate`` contacts with rattlers stop counting, repeated to a fixed point."""
    rat = np.zeros(n, bool)
    if min_contacts <= 0:
        return rat
    p = pairs_rows[bearing]
    walls = np.bincount(wall_rows[wall_bearing], minlength=n) if len(wall_rows) else np.zeros(n, np.int64)
    while True:
        alive = ~rat[p[:, 0]] & ~rat[p[:, 1]]
        z = walls + np.bincount(p[alive].ravel(), minlength=n)
        new = rat | (z < min_contacts)
        if np.array_equal(new, rat) or not iterate:
            return new
        rat = new


def _as_packing(packing) -> Packing:
    """The packing itself, or the run directory ``packing`` names read with ``load``; checked."""
    if isinstance(packing, (str, os.PathLike)):
        from .readers import load
        packing = load(packing)
    elif not isinstance(packing, Packing):
        raise AnalysisInputError(f"analyse needs a dem_reference.Packing or a run directory (str or "
                                 f"path), got {type(packing).__name__}")
    _check(packing)
    return packing


def _non_negative(value) -> bool:
    """value is one finite real number >= 0 (``checks.real``: not a bool, string or array)."""
    try:
        return real(value, "") >= 0
    except InvalidInputError:
        return False


def _check_options(rattler_rule, face_area_cut, interior_diameters, force_threshold=0.0):
    """Every option of ``analyse`` before the (seconds-long) tessellation."""
    if not isinstance(rattler_rule, str) or rattler_rule not in RATTLER_RULES:
        raise AnalysisInputError(f"rattler_rule must be one of {sorted(RATTLER_RULES)}, got {rattler_rule!r}")
    for name, value, unit in (("face_area_cut", face_area_cut, " (in d^2)"),
                              ("interior_diameters", interior_diameters, ""),
                              ("force_threshold", force_threshold,
                               " (a fraction of the mean normal force)")):
        if not _non_negative(value):
            raise AnalysisInputError(f"{name} must be a finite number >= 0{unit}, got {value!r}")


# --------------------------------------------------------------------------- analyse
def analyse(packing, *, rattler_rule: str = "load", force_threshold: float = 0.0,
            face_area_cut: float = FACE_AREA_CUT, interior_diameters: float = 3.0,
            voronoi_backend: str = "pyvoro2") -> GrainTable:
    """Per-grain table of a static packing (definitions in the module docstring).

    ``packing``: a :class:`Packing`, or a run directory (str or path, e.g.
    ``dem_reference.reference(55.5)``), read with :func:`dem_reference.load`.
    ``rattler_rule``: "load" (default; < 2 force-bearing contacts, iterated), "dplus1" (< 4,
    one pass) or "none". ``force_threshold``: fraction of the mean normal force a contact must
    exceed to count as force-bearing (default 0, plus a 1e-9 floor). ``face_area_cut`` in d^2
    (default 1e-3) for ``faces_cut``. ``interior_diameters``: interior = centre at least this
    many mean diameters from every wall (periodic axes have none: every grain of a triply periodic
    packing is interior). ``voronoi_backend``: "pyvoro2" or "numba" (walled boxes only; see
    :func:`dem_reference.voronoi.tessellate`).
    """
    packing = _as_packing(packing)
    _check_options(rattler_rule, face_area_cut, interior_diameters, force_threshold)
    n = packing.n_grains
    pos = np.asarray(packing.positions, float)
    rad = np.asarray(packing.radii, float)
    box = np.asarray(packing.box, float)
    d = 2.0 * float(rad.mean())
    periodic = np.asarray(packing.periodic, bool)
    cells = tessellate(pos, box, backend=voronoi_backend, periodic=periodic,
                       tilt=getattr(packing, "tilt", None))

    pr = _rows_of(packing, packing.pairs, "contacts")
    wr = _rows_of(packing, packing.wall_grain, "wall contacts")
    bearing, wall_bearing, thr, mean_fn = force_bearing(packing, force_threshold)
    fn = np.linalg.norm(np.asarray(packing.force_normal, float), axis=1)
    contacts = np.bincount(pr[bearing].ravel(), minlength=n)
    contacts_all = np.bincount(pr.ravel(), minlength=n)
    pressure = np.bincount(pr[:, 0], fn, n) + np.bincount(pr[:, 1], fn, n) if len(pr) else np.zeros(n)
    wall_contacts = np.bincount(wr[wall_bearing], minlength=n) if len(wr) else np.zeros(n, np.int64)
    kmin, iterate = RATTLER_RULES[rattler_rule]
    rat = rattlers(n, pr, bearing, wr, wall_bearing, kmin, iterate)
    lo, hi = box[:, 0], box[:, 1]
    margin = np.where(periodic, 0.0, interior_diameters * d)  # no wall along a periodic axis
    interior = np.all((pos - lo >= margin) & (hi - pos >= margin) | periodic, axis=1)
    meta = {"format": FORMAT, "rattler_rule": rattler_rule,
            "rattler_min_contacts": kmin, "rattler_iterated": iterate,
            "force_threshold_rel": float(force_threshold), "force_threshold_abs": thr,
            "mean_normal_force": mean_fn, "face_area_cut_d2": float(face_area_cut),
            "face_area_cut_abs": float(face_area_cut * d * d),
            "interior_diameters": float(interior_diameters),
            "diameter": d, "box": box.tolist(),
            "interior_box": np.column_stack([lo + margin, hi - margin]).tolist(),
            "periodic": periodic.tolist(),
            "voronoi_backend": voronoi_backend, "voronoi_volume_sum": float(cells.volume.sum()),
            "box_volume": float(np.prod(hi - lo))}
    table = GrainTable({"id": packing.ids, "contacts": contacts, "faces": cells.n_faces(),
                       "faces_cut": cells.n_faces(face_area_cut * d * d), "volume": cells.volume,
                       "pressure": pressure, "interior": interior, "rattler": rat,
                       "contacts_all": contacts_all, "wall_contacts": wall_contacts, "radius": rad,
                       "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2]}, meta)
    table.cells = cells
    return table
