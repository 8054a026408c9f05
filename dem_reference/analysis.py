"""Analysis of a static packing: per-grain table (Voronoi cells, contacts, pressure, rattlers) and
a summary (stress tensor, packing fraction, coordination, k-gamma fits beside the paper's values).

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
* **interior**: centre at least interior_diameters x d (default 3) from every wall.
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

import argparse
import csv
import math
import sys
import warnings

import numpy as np

from ensembles.errors import EnsembleError, FitError, InvalidInputError
from ensembles.stats import fit_mle, fit_moments

from .packing import Packing
from .voronoi import tessellate

__all__ = ["GrainTable", "analyse", "summary", "stress", "rattlers", "force_bearing",
           "AnalysisInputError", "main_analyse", "RATTLER_RULES", "FACE_AREA_CUT", "PAPER"]

#: default face-area cut in d^2. Measured on phi = 0.60 packings (shared/notes/voronoi.md): 1.6 %
#: of the interior faces are below 1e-3 d^2, and mean s drops from 14.41 to 14.18. A face of
#: 1e-3 d^2 is ~0.03 d across, well above the grain overlaps at these pressures (~1e-3 d) and the
#: dump precision (1e-12 relative), so faces below it are the ones that appear or vanish when the
#: grains move by their overlap: not a neighbour relation in any physical sense. Raw counts
#: (``faces``) are always reported beside it.
FACE_AREA_CUT = 1e-3
#: |F_normal| below this fraction of the mean normal force is numerically zero
ZERO_FORCE = 1e-9
#: V_min / v_grain for the volume fits (the paper's location; regular dodecahedron about a sphere)
VMIN_OVER_VGRAIN = 1.3250
RATTLER_RULES = {"load": (2, True), "dplus1": (4, False), "none": (0, False)}
_SENSITIVITY = (("none", 0, False, "keep all grains (p = 0 grains too)"),
                ("p>0", 1, False, "drop grains with no force-bearing contact"),
                ("load", 2, True, "drop grains with < 2 force-bearing contacts, iterated (default)"),
                ("dplus1", 4, False, "drop grains with < 4 force-bearing contacts, one pass"),
                ("dplus1_iterated", 4, True, "drop grains with < 4 force-bearing contacts, iterated "
                 "(the 4-core of the network)"))
#: the paper's section-4 values at P_wall = 55.5 Pa (shared/paper_targets.json)
PAPER = {"P_wall_Pa": 55.5,
         "volumes": {"k_v": 14.0, "chi_over_d3": 0.0146, "per_s_chi_over_d3": [0.0085, 0.0004]},
         "forces": {"k": 1.78, "alpha_inv_N": 4.78e-3, "per_z_alpha_inv_N": [0.0036, 0.0002]},
         "analysis": "grains at least 3 diameters from the walls, rattlers excluded",
         "source": "seed/paper.txt section 4 via shared/paper_targets.json"}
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
        cols = {}
        for k, name in enumerate(head):
            if name not in cls.KINDS:
                continue
            vals = [r[k] for r in data]
            kind = cls.KINDS[name]
            if kind == "bool":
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


# --------------------------------------------------------------------------- analyse
def analyse(packing: Packing, *, rattler_rule: str = "load", force_threshold: float = 0.0,
            face_area_cut: float = FACE_AREA_CUT, interior_diameters: float = 3.0,
            voronoi_backend: str = "pyvoro2") -> GrainTable:
    """Per-grain table of a static packing (definitions in the module docstring).

    ``rattler_rule``: "load" (default; < 2 force-bearing contacts, iterated), "dplus1" (< 4,
    one pass) or "none". ``force_threshold``: fraction of the mean normal force a contact must
    exceed to count as force-bearing (default 0, plus a 1e-9 floor). ``face_area_cut`` in d^2
    (default 1e-3) for ``faces_cut``. ``interior_diameters``: interior = centre at least this
    many mean diameters from every wall. ``voronoi_backend``: "pyvoro2" or "numba" (see
    :func:`dem_reference.voronoi.tessellate`).
    """
    _check(packing)
    if rattler_rule not in RATTLER_RULES:
        raise AnalysisInputError(f"rattler_rule must be one of {sorted(RATTLER_RULES)}, got {rattler_rule!r}")
    if not (np.isfinite(face_area_cut) and face_area_cut >= 0):
        raise AnalysisInputError(f"face_area_cut must be >= 0 (in d^2), got {face_area_cut!r}")
    if not (np.isfinite(interior_diameters) and interior_diameters >= 0):
        raise AnalysisInputError(f"interior_diameters must be >= 0, got {interior_diameters!r}")
    n = packing.n_grains
    pos = np.asarray(packing.positions, float)
    rad = np.asarray(packing.radii, float)
    box = np.asarray(packing.box, float)
    d = 2.0 * float(rad.mean())
    cells = tessellate(pos, box, backend=voronoi_backend)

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
    margin = interior_diameters * d
    interior = np.all((pos - lo >= margin) & (hi - pos >= margin), axis=1)
    meta = {"format": FORMAT, "rattler_rule": rattler_rule,
            "rattler_min_contacts": kmin, "rattler_iterated": iterate,
            "force_threshold_rel": float(force_threshold), "force_threshold_abs": thr,
            "mean_normal_force": mean_fn, "face_area_cut_d2": float(face_area_cut),
            "face_area_cut_abs": float(face_area_cut * d * d),
            "interior_diameters": float(interior_diameters),
            "diameter": d, "box": box.tolist(),
            "interior_box": np.column_stack([lo + margin, hi - margin]).tolist(),
            "voronoi_backend": voronoi_backend, "voronoi_volume_sum": float(cells.volume.sum()),
            "box_volume": float(np.prod(hi - lo))}
    table = GrainTable({"id": packing.ids, "contacts": contacts, "faces": cells.n_faces(),
                       "faces_cut": cells.n_faces(face_area_cut * d * d), "volume": cells.volume,
                       "pressure": pressure, "interior": interior, "rattler": rat,
                       "contacts_all": contacts_all, "wall_contacts": wall_contacts, "radius": rad,
                       "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2]}, meta)
    table.cells = cells
    return table


# --------------------------------------------------------------------------- stress
def _invariants(sig):
    sym = 0.5 * (sig + sig.T)
    ev = np.sort(np.linalg.eigvalsh(sym))[::-1]
    p = float(ev.sum() / 3.0)
    q = float(math.sqrt(((ev[0] - ev[1]) ** 2 + (ev[1] - ev[2]) ** 2 + (ev[0] - ev[2]) ** 2) / 2.0))
    norm = float(np.linalg.norm(sym))
    return {"tensor": sig.tolist(), "eigenvalues": ev.tolist(), "p": p, "q": q,
            "q_over_p": q / p if p != 0 else None,
            "asymmetry": float(np.linalg.norm(sig - sig.T) / (2 * norm)) if norm > 0 else 0.0}


def stress(packing: Packing, *, region=None, convention="midpoint", walls=True) -> dict:
    """Contact stress tensor sigma_ab = (1/V) sum_c F_a l_b, compression positive.

    Per grain-grain contact c: F = force on grain i (``packing.force``), l = x_i - x_j (branch
    vector from j to i); this is the paper's 1/(2V) sum_ij f_ij,a r_ij,b over ordered pairs.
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
    if region is None:
        keep = np.ones(len(pr), bool)
        vol = float(np.prod(box[:, 1] - box[:, 0]))
    else:
        region = np.asarray(region, float)
        vol = float(np.prod(np.maximum(region[:, 1] - region[:, 0], 0.0)))
        inside = lambda y: np.all((y >= region[:, 0]) & (y <= region[:, 1]), axis=1)  # noqa: E731
        if convention == "midpoint":
            keep = inside(0.5 * (pos[pr[:, 0]] + pos[pr[:, 1]])) if len(pr) else np.zeros(0, bool)
        elif convention == "both":
            keep = inside(pos[pr[:, 0]]) & inside(pos[pr[:, 1]]) if len(pr) else np.zeros(0, bool)
        else:
            raise AnalysisInputError(f"convention must be 'midpoint' or 'both', got {convention!r}")
        walls = False
    if vol <= 0:
        raise AnalysisInputError("the stress region has no volume (interior margin larger than "
                                 "half the box?): lower interior_diameters")
    lvec = pos[pr[keep, 0]] - pos[pr[keep, 1]]
    sig = np.einsum("ca,cb->ab", F[keep], lvec)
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


# --------------------------------------------------------------------------- fits
def _fit(x, loc, methods=("moments", "mle"), scale=1.0, scale_name=None):
    """JSON-ready fits of x with location loc; errors are recorded, not raised."""
    out = {"n": int(len(x)), "loc": float(loc)}
    if len(x):
        out["mean"] = float(np.mean(x))
    zeros = len(x) and loc == 0.0 and np.min(x) <= 0
    for m in methods:
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                if m == "moments":
                    # zeros (p = 0 grains kept): moments are fine with the location just below 0
                    fit = fit_moments(x, -np.finfo(float).tiny if zeros else loc)
                else:
                    if zeros:
                        raise FitError("p = 0 values present: the likelihood is undefined at loc 0")
                    fit = fit_mle(x, loc)
            d = {"k": fit.k, "k_err": fit.k_err, "theta": fit.theta, "theta_err": fit.theta_err}
            if scale_name:
                d[scale_name] = fit.theta / scale
                d[scale_name + "_err"] = fit.theta_err / scale
            if caught:
                d["warnings"] = sorted({str(w.message) for w in caught})
            out[m] = d
        except (FitError, InvalidInputError) as exc:
            out[m] = {"error": str(exc)}
    return out


# --------------------------------------------------------------------------- summary
DEFINITIONS = {
    "d": "mean grain diameter 2<r>",
    "contacts": "force-bearing grain-grain contacts: |F_normal| > max(force_threshold, 1e-9) x "
                "<|F_normal|> over all listed contacts",
    "pressure": "p_i = sum of |F_normal| over the grain-grain contacts of grain i (wall contacts "
                "not included; interior grains have none)",
    "faces": "faces of the Voronoi cell of the centre, clipped by the walls (wall faces included)",
    "faces_cut": "faces with area > face_area_cut x d^2",
    "interior": "centre at least interior_diameters x d from every wall",
    "rattler": "see rattler_rule: 'load' = fewer than 2 force-bearing contacts (grain-grain + wall), "
               "iterated (contacts with rattlers stop counting); 'dplus1' = fewer than 4, one pass; "
               "'none'",
    "stress": "sigma_ab = (1/V) sum_c F_a l_b, compression positive: F force on grain i, l = x_i - "
              "x_j (grain-grain; the paper's 1/(2V) sum_ij); wall contacts: l = -r_i u, u = unit "
              "vector from the centre to the wall; p = tr/3, q = sqrt(((s1-s2)^2 + (s2-s3)^2 + "
              "(s1-s3)^2)/2) from the eigenvalues of the symmetric part",
    "stress_all": "all grain-grain and wall contacts, V = box volume",
    "stress_interior_midpoint": "grain-grain contacts whose branch midpoint is in the interior "
                                "region, V = interior region volume (recommended interior estimate)",
    "stress_interior_both": "grain-grain contacts with both grains interior, V = interior region "
                            "volume (misses contacts crossing the region boundary: biased low by "
                            "~3 d / interior side)",
    "phi_interior_voronoi": "sum of grain volumes / sum of Voronoi volumes, interior grains "
                            "(rattlers included)",
    "phi_interior_box": "sum of the volumes of the grains whose centre is interior / interior "
                        "region volume",
    "fits": "k-gamma fits over interior non-rattler grains: volumes with loc V_min = 1.325 v_grain "
            "(theta = chi), pressures with loc 0 (theta = alpha^-1, units of force); moments "
            "(paper Eq. 4, 9) and maximum likelihood",
}


def summary(packing: Packing, table: GrainTable) -> dict:
    """JSON-ready summary of an analysed packing (see ``DEFINITIONS``; fits beside :data:`PAPER`)."""
    _check(packing)
    if len(table) != packing.n_grains or not np.array_equal(table.id, packing.ids):
        raise AnalysisInputError("the table is not of this packing (ids differ); run analyse(packing)")
    m = table.meta
    d = m.get("diameter", 2.0 * float(np.mean(packing.radii)))
    box = np.asarray(packing.box, float)
    ibox = np.asarray(m.get("interior_box"), float)
    v_int = float(np.prod(np.maximum(ibox[:, 1] - ibox[:, 0], 0.0)))
    v_grain = 4.0 / 3.0 * np.pi * np.asarray(packing.radii, float) ** 3
    interior = table.interior
    good = interior & ~table.rattler
    p_wall = packing.meta.get("pressure")

    st_all = stress(packing)
    st_mid = stress(packing, region=ibox, convention="midpoint") if v_int > 0 else None
    st_both = stress(packing, region=ibox, convention="both") if v_int > 0 else None

    vmin = VMIN_OVER_VGRAIN * 4.0 / 3.0 * np.pi * (d / 2.0) ** 3
    vol_fit = _fit(table.volume[good], vmin, scale=d**3, scale_name="chi_over_d3")
    p_fit = _fit(table.pressure[good], 0.0, scale=1.0, scale_name="alpha_inv")

    # rattler sensitivity: the same interior grains under each rule
    pr = _rows_of(packing, packing.pairs, "contacts")
    wr = _rows_of(packing, packing.wall_grain, "wall contacts")
    bearing, wall_bearing, _, _ = force_bearing(packing, m.get("force_threshold_rel", 0.0))
    sens = []
    for name, kmin, it, text in _SENSITIVITY:
        r = rattlers(packing.n_grains, pr, bearing, wr, wall_bearing, kmin, it)
        sel = interior & ~r
        sens.append({"rule": name, "description": text, "n": int(sel.sum()),
                     "mean_contacts": float(table.contacts[sel].mean()) if sel.any() else None,
                     "mean_pressure": float(table.pressure[sel].mean()) if sel.any() else None,
                     "pressure": _fit(table.pressure[sel], 0.0, scale=1.0, scale_name="alpha_inv"),
                     "volume": _fit(table.volume[sel], vmin, ("moments",), scale=d**3,
                                    scale_name="chi_over_d3")})

    # coordination of the rattler-free network (contacts between non-rattlers only)
    alive = bearing & ~table.rattler[pr[:, 0]] & ~table.rattler[pr[:, 1]] if len(pr) else bearing
    z_net = np.bincount(pr[alive].ravel(), minlength=packing.n_grains)
    mean = lambda a: float(np.mean(a)) if len(a) else None  # noqa: E731
    out = {
        "format": FORMAT,
        "definitions": DEFINITIONS,
        "parameters": {k: m.get(k) for k in ("rattler_rule", "rattler_min_contacts", "rattler_iterated",
                                              "force_threshold_rel", "force_threshold_abs",
                                              "face_area_cut_d2", "interior_diameters",
                                              "voronoi_backend")},
        "packing": {"n_grains": packing.n_grains, "n_contacts": packing.n_contacts,
                    "n_wall_contacts": int(len(packing.wall_grain)), "diameter": d,
                    "box": box.tolist(), "interior_box": ibox.tolist(),
                    "P_wall": p_wall, "source": packing.meta.get("folder") or packing.meta.get("source"),
                    "status": packing.meta.get("status"),
                    "mean_normal_force": m.get("mean_normal_force")},
        "counts": {"interior": int(interior.sum()), "rattlers": int(table.rattler.sum()),
                   "interior_rattlers": int((interior & table.rattler).sum()),
                   "interior_nonrattlers": int(good.sum())},
        "checks": {"voronoi_volume_sum_over_box": m.get("voronoi_volume_sum", float(table.volume.sum()))
                   / float(np.prod(box[:, 1] - box[:, 0]))},
        "stress": {"all": st_all, "interior_midpoint": st_mid, "interior_both": st_both},
        "p_over_P_wall": ({"all": st_all["p"] / p_wall,
                           "interior_midpoint": st_mid["p"] / p_wall if st_mid else None}
                          if p_wall else None),
        "wall_stress": packing.meta.get("wall_stress"),
        "packing_fraction": {
            "interior_voronoi": float(v_grain[interior].sum() / table.volume[interior].sum())
            if interior.any() else None,
            "interior_box": float(v_grain[interior].sum() / v_int) if v_int > 0 else None,
            "global": float(v_grain.sum() / np.prod(box[:, 1] - box[:, 0]))},
        "contacts": {"mean_interior_all": mean(table.contacts[interior]),
                     "mean_interior_nonrattlers": mean(table.contacts[good]),
                     "mean_interior_nonrattlers_network": mean(z_net[good]),
                     "mean_interior_listed": mean(table.contacts_all[interior])},
        "faces": {"mean_interior_nonrattlers": mean(table.faces[good]),
                  "mean_interior_nonrattlers_cut": mean(table.faces_cut[good]),
                  "face_area_cut_d2": m.get("face_area_cut_d2")},
        "fits": {"volume": vol_fit, "pressure": p_fit},
        "paper": PAPER,
        "rattler_sensitivity": sens,
    }
    return out


def _fmt_fit(f, key):
    mo = f.get("moments", {})
    if "error" in mo:
        return f"n={f['n']} ({mo['error']})"
    ml = f.get("mle", {})
    s = f"n={f['n']} moments k={mo['k']:.3g}±{mo['k_err']:.2g} {key}={mo[key]:.4g}"
    if "k" in ml:
        s += f"; MLE k={ml['k']:.3g} {key}={ml[key]:.4g}"
    return s


def format_summary(s: dict) -> str:
    """A few lines of text for the terminal."""
    st = s["stress"]["all"]
    lines = [f"grains {s['packing']['n_grains']}, interior {s['counts']['interior']}, "
             f"interior non-rattlers {s['counts']['interior_nonrattlers']} "
             f"(rule {s['parameters']['rattler_rule']})",
             f"stress (all contacts): p={st['p']:.5g} q/p={st['q_over_p']:.3g}"
             + (f"  p/P_wall={s['p_over_P_wall']['all']:.4g}" if s["p_over_P_wall"] else "")]
    mid = s["stress"]["interior_midpoint"]
    if mid:
        lines.append(f"stress (interior, midpoint): p={mid['p']:.5g} q/p={mid['q_over_p']:.3g}")
    pf = s["packing_fraction"]
    if pf["interior_voronoi"] is not None:
        lines.append(f"interior phi: Voronoi {pf['interior_voronoi']:.4f}, box {pf['interior_box']:.4f}")
    c = s["contacts"]
    if c["mean_interior_all"] is not None:
        lines.append(f"mean contacts (interior): all {c['mean_interior_all']:.3f}, non-rattlers "
                     f"{c['mean_interior_nonrattlers'] or float('nan'):.3f}")
    lines.append("volumes:  " + _fmt_fit(s["fits"]["volume"], "chi_over_d3")
                 + f"   [paper k_v {PAPER['volumes']['k_v']}, chi/d^3 {PAPER['volumes']['chi_over_d3']}]")
    lines.append("pressure: " + _fmt_fit(s["fits"]["pressure"], "alpha_inv")
                 + f"   [paper k {PAPER['forces']['k']}, alpha^-1 {PAPER['forces']['alpha_inv_N']} N]")
    lines.append("rattler rule sensitivity (pressure, moments):")
    for row in s["rattler_sensitivity"]:
        mo = row["pressure"].get("moments", {})
        fit = (f"k={mo['k']:.3g} alpha^-1={mo['alpha_inv']:.4g}" if "k" in mo
               else mo.get("error", ""))
        lines.append(f"  {row['rule']:15s} n={row['n']:6d} z={row['mean_contacts'] or 0:.3f} {fit}")
    return "\n".join(lines)


# --------------------------------------------------------------------------- CLI
def main_analyse(argv=None) -> int:
    """``python -m dem_reference analyse DIR --csv OUT --json SUMMARY [options]``."""
    ap = argparse.ArgumentParser(prog="python -m dem_reference analyse",
                                 description="Analyse a finished run: per-grain CSV and JSON summary.")
    ap.add_argument("dir", help="run directory (or its final/ folder), read with dem_reference.load")
    ap.add_argument("--csv", help="write the per-grain table here")
    ap.add_argument("--json", help="write the summary (with provenance) here")
    ap.add_argument("--rattler-rule", choices=sorted(RATTLER_RULES), default="load")
    ap.add_argument("--force-threshold", type=float, default=0.0,
                    help="fraction of the mean normal force a contact must exceed (default 0)")
    ap.add_argument("--face-area-cut", type=float, default=FACE_AREA_CUT,
                    help=f"face-area cut for faces_cut, in d^2 (default {FACE_AREA_CUT})")
    ap.add_argument("--interior-diameters", type=float, default=3.0)
    ap.add_argument("--voronoi-backend", choices=("pyvoro2", "numba"), default="pyvoro2")
    args = ap.parse_args(argv)
    try:
        from .readers import load
        from ensembles.provenance import provenance, write_json_atomic
        packing = load(args.dir)
        table = analyse(packing, rattler_rule=args.rattler_rule, force_threshold=args.force_threshold,
                        face_area_cut=args.face_area_cut, interior_diameters=args.interior_diameters,
                        voronoi_backend=args.voronoi_backend)
        s = summary(packing, table)
        if args.csv:
            table.to_csv(args.csv)
        if args.json:
            s["provenance"] = provenance(dir=str(args.dir), rattler_rule=args.rattler_rule,
                                         force_threshold=args.force_threshold,
                                         face_area_cut=args.face_area_cut,
                                         interior_diameters=args.interior_diameters,
                                         voronoi_backend=args.voronoi_backend)
            write_json_atomic(args.json, s)
    except EnsembleError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(format_summary(s))
    return 0


if __name__ == "__main__":
    sys.exit(main_analyse())
