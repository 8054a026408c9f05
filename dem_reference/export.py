"""Results out for OVITO (or any LAMMPS dump reader): per-grain results and the contact network.

* :func:`write_grains`: a LAMMPS-style text dump (``ITEM: ATOMS`` with named columns) of the
  per-grain table: id, x y z, radius, volume, faces, faces_cut, contacts, contacts_all,
  wall_contacts, pressure, interior, rattler (0/1), and with a sampled cluster ``fne_mean`` /
  ``fne_std`` (the FNE mean and spread of p_i; NaN outside the cluster).
* :func:`write_contacts`: the grain-grain contacts as a LAMMPS ``dump local`` file (``ITEM:
  ENTRIES id1 id2 fx fy fz fnx fny fnz ftx fty ftz fn cpx cpy cpz``): the force on id1 from
  id2, its normal and tangential parts, |F_normal| and the contact point.

In OVITO: open the grains file, colour by ``pressure`` (Color coding modifier); add a Load
trajectory modifier with the contacts file, mapping ``id1``/``id2`` to Particle Identifiers.1/.2,
to see the network as bonds carrying the forces. Floats carry 17 significant digits.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .errors import InvalidInputError

GRAIN_COLUMNS = ("id", "x", "y", "z", "radius", "volume", "faces", "faces_cut", "contacts",
                 "contacts_all", "wall_contacts", "pressure", "interior", "rattler")
CONTACT_COLUMNS = ("id1", "id2", "fx", "fy", "fz", "fnx", "fny", "fnz", "ftx", "fty", "ftz", "fn",
                   "cpx", "cpy", "cpz")


def _header(step, what, n, box, periodic, names, tilt=None):
    """A LAMMPS dump header; a nonzero ``tilt`` writes the triclinic form (each axis' bounding
    extent and its tilt factor, the inverse of ``dumps._box``)."""
    flags = " ".join("pp" if p else "ff" for p in periodic)
    tilted = tilt is not None and np.any(np.asarray(tilt, float) != 0)
    lines = ["ITEM: TIMESTEP", str(int(step)), f"ITEM: NUMBER OF {what}", str(int(n)),
             f"ITEM: BOX BOUNDS {'xy xz yz ' if tilted else ''}{flags}"]
    box = np.asarray(box, float)
    if not tilted:
        lines += [f"{lo!r} {hi!r}" for lo, hi in box.tolist()]
    else:
        xy, xz, yz = (float(v) for v in tilt)
        bounds = box.copy()
        bounds[0] += [min(0.0, xy, xz, xy + xz), max(0.0, xy, xz, xy + xz)]
        bounds[1] += [min(0.0, yz), max(0.0, yz)]
        lines += [f"{lo!r} {hi!r} {t!r}" for (lo, hi), t in zip(bounds.tolist(), (xy, xz, yz))]
    item = "ATOMS" if what == "ATOMS" else "ENTRIES"
    lines.append(f"ITEM: {item} " + " ".join(names))
    return lines


def _rows(columns, kinds):
    fmt = [(lambda v: str(int(v))) if k == "int" else (lambda v: format(float(v), ".17g"))
           for k in kinds]
    n = len(columns[0]) if columns else 0
    return [" ".join(f(col[r]) for col, f in zip(columns, fmt)) for r in range(n)]


def _write(path, lines):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, path)
    return path


def fne_columns(packing, grain_ids, grain_pressure):
    """(mean, std) of sampled p_i per grain of ``packing`` (rows as ``packing.ids``; NaN for
    grains outside the cluster). ``grain_ids``: the cluster's grains (``Cluster.grain_ids``),
    ``grain_pressure``: (samples, grains) as in ``ForceSamples.grain_pressure``."""
    gp = np.asarray(grain_pressure, float)
    grain_ids = np.asarray(grain_ids, np.int64)
    if gp.ndim != 2 or gp.shape[1] != grain_ids.size or gp.shape[0] < 1:
        raise InvalidInputError(f"grain_pressure must be (samples, {grain_ids.size}) for "
                                f"{grain_ids.size} cluster grains, got {gp.shape}")
    if not np.all(np.isin(grain_ids, packing.ids)):
        raise InvalidInputError("some cluster grain ids are not grains of this packing")
    rows = packing.rows(grain_ids)
    mean, std = np.full(packing.n_grains, np.nan), np.full(packing.n_grains, np.nan)
    mean[rows], std[rows] = gp.mean(axis=0), gp.std(axis=0)
    return mean, std


def write_grains(path, packing, table, fne=None) -> Path:
    """Per-grain results as a LAMMPS-style text dump; ``fne`` = (cluster grain ids,
    grain_pressure samples) adds ``fne_mean`` and ``fne_std``."""
    if len(table) != packing.n_grains or not np.array_equal(table["id"], packing.ids):
        raise InvalidInputError("the table's rows are not the packing's grains (analyse this "
                                "packing, do not select rows, before writing it)")
    cols = [table[c] if c in table.columns else None for c in GRAIN_COLUMNS]
    kinds = ["int" if c == "id" or table.KINDS.get(c) in ("int", "bool") else "float"
             for c in GRAIN_COLUMNS]
    names = list(GRAIN_COLUMNS)
    if fne is not None:
        mean, std = fne_columns(packing, *fne)
        cols += [mean, std]
        kinds += ["float", "float"]
        names += ["fne_mean", "fne_std"]
    step = packing.meta.get("step", 0)
    lines = _header(step, "ATOMS", packing.n_grains, packing.box, packing.periodic, names,
                    getattr(packing, "tilt", None))
    return _write(path, lines + _rows(cols, kinds))


def write_contacts(path, packing) -> Path:
    """The grain-grain contacts with their forces as a LAMMPS ``dump local`` file."""
    fn = np.asarray(packing.force_normal, float)
    f, ft = np.asarray(packing.force, float), np.asarray(packing.force_tangential, float)
    cp = np.asarray(packing.contact_point, float)
    cols = [packing.pairs[:, 0], packing.pairs[:, 1], *f.T, *fn.T, *ft.T,
            np.linalg.norm(fn, axis=1), *cp.T]
    kinds = ["int", "int"] + ["float"] * (len(CONTACT_COLUMNS) - 2)
    step = packing.meta.get("step", 0)
    lines = _header(step, "ENTRIES", packing.n_contacts, packing.box, packing.periodic,
                    CONTACT_COLUMNS, getattr(packing, "tilt", None))
    return _write(path, lines + _rows(cols, kinds))


def export_ovito(folder, packing, table, fne=None) -> dict:
    """``folder``/grains.dump and ``folder``/contacts.dump; returns their paths."""
    folder = Path(folder)
    return {"grains": write_grains(folder / "grains.dump", packing, table, fne),
            "contacts": write_contacts(folder / "contacts.dump", packing)}


# --------------------------------------------------------------------------- our deck's layout
def _local(path, step, box, names, cols, kinds):
    lines = _header(step, "ENTRIES", len(cols[0]), box, (False,) * 3,
                    [f"c_{names}[{k + 1}]" for k in range(len(cols))])
    return _write(path, lines + _rows(cols, kinds))


def write_final(folder, packing, status: str = "converged", pressure: float = float("nan")):
    """Write ``packing`` as decks/compress.in writes a final state (atoms.dump, pairs.dump,
    walls.dump, walls.txt in ``folder``), so any run can be read the way our own runs are."""
    folder = Path(folder)
    step, box = int(packing.meta.get("step", 0)), np.asarray(packing.box, float)
    m = packing.meta
    cols = [packing.ids, np.ones(packing.n_grains), *packing.positions.T, packing.radii]
    names = ["id", "type", "x", "y", "z", "radius"]
    for key, three in (("atom_velocity", ("vx", "vy", "vz")), ("atom_force", ("fx", "fy", "fz"))):
        if key in m:
            cols += list(np.asarray(m[key], float).T)
            names += list(three)
    kinds = ["int", "int"] + ["float"] * (len(cols) - 2)
    head = _header(step, "ATOMS", packing.n_grains, box, (False,) * 3, names)
    _write(folder / "atoms.dump", head + _rows(cols, kinds))
    rows = packing.rows(packing.pairs.ravel()).reshape(-1, 2)
    x = packing.positions
    pc = [*x[rows[:, 0]].T, *x[rows[:, 1]].T, *packing.pairs.T, np.zeros(packing.n_contacts),
          *np.asarray(packing.force).T, *np.asarray(packing.force_normal).T,
          *np.asarray(packing.force_tangential).T, *np.asarray(packing.contact_point).T]
    _local(folder / "pairs.dump", step, box, "pgl", pc,
           ["float"] * 6 + ["int"] * 3 + ["float"] * 12)
    nw = len(packing.wall_grain)
    wc = [packing.wall_index, np.zeros(nw), packing.wall_grain, *np.asarray(packing.wall_force).T,
          *np.zeros((3, nw))]
    _local(folder / "walls.dump", step, box, "wgl", wc, ["int"] * 3 + ["float"] * 6)
    _write(folder / "walls.txt", _wall_lines(packing, step, box, status, pressure))
    return folder


def _wall_lines(packing, step, box, status, pressure):
    from .walls import FACES
    side = box[:, 1] - box[:, 0]
    lines = [f"# compress.in walls: step {step} P {pressure!r} status {status} (mesh index = "
             "row - 1)", "# wall position_m force_on_wall_x_N force_on_wall_y_N "
             "force_on_wall_z_N area_m2 stress_Pa"]
    for face, name in enumerate(FACES):
        a = face // 2
        on_wall = -np.asarray(packing.wall_force)[np.asarray(packing.wall_index) == face].sum(axis=0)
        area = float(np.prod(np.delete(side, a)))
        vals = [box[a, face % 2], *on_wall, area, abs(on_wall[a]) / area]
        lines.append(name + " " + " ".join(format(float(v), ".17g") for v in vals))
    return lines
