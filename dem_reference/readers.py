"""Readers of LIGGGHTS/LAMMPS text dumps and of a run's state (:func:`load` -> :class:`Packing`).

``load(path)`` reads a run folder made with any deck: the dumps are found by their headers (see
:mod:`dem_reference.runfolder`), the local dumps' ``c_ID[k]`` columns named from the deck or log
in the folder (:mod:`dem_reference.layouts`; our deck's ``pgl``/``wgl`` where none defines them),
the walls found as :mod:`dem_reference.walls` says. Atom dumps in any column order, with
``radius`` or ``diameter``, plain (``x``), unwrapped (``xu``) or scaled (``xs``, ``xsu``)
coordinates. The explicit form ``load(atoms=..., pairs=..., walls=None, deck=None)`` names the
files. Files may be gzip-compressed (``.gz``). Bad input raises :class:`DumpFormatError`.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .dumps import Dump, read_dump, read_lines  # noqa: F401  (Dump, read_dump: public here too)
from .errors import DumpFormatError
from .layouts import COMPUTE_KEYWORDS, PAIR_KEYWORDS, WALL_KEYWORDS, local_names  # noqa: F401
from .packing import Packing
from .runfolder import ATOM_HINT, PAIR_HINT
from .cell import cartesian, check_tilt, minimum_image, wrap
from .walls import FACES

WALL_NAMES = FACES
_COORDS = (("x", "y", "z"), ("xu", "yu", "zu"), ("xs", "ys", "zs"), ("xsu", "ysu", "zsu"))


def _positions(d: Dump) -> np.ndarray:
    """Centres from x / xu / xs / xsu columns (scaled ones times the box), as in the dump."""
    for names in _COORDS:
        if all(c in d.columns for c in names):
            x = np.column_stack([d.columns[c] for c in names])
            if names[0].startswith("xs"):              # scaled: fractional coordinates
                x = cartesian(x, d.box, d.tilt)
            return x
    raise DumpFormatError(f"{d.path}: no grain positions (columns x y z, xu yu zu or xs ys zs; "
                          f"present: {' '.join(d.columns)}); write the atom dump as {ATOM_HINT}.")


def read_atoms(path, snapshot: int = -1, timestep: int | None = None) -> dict:
    """Atom dump -> dict(ids, positions, radii, step, box, periodic, steps, extra columns ...),
    sorted by id; positions wrapped into the box along periodic axes."""
    d = read_dump(path, snapshot=snapshot, timestep=timestep)
    ids = d.ints("id", hint=f"The atom dump needs atom ids: write it as {ATOM_HINT}.")
    check_tilt(d.tilt, d.periodic)
    x = wrap(_positions(d), d.box, d.periodic, d.tilt)
    if "radius" in d.columns:
        radii = d.columns["radius"]
    elif "diameter" in d.columns:
        radii = 0.5 * d.columns["diameter"]
    else:
        d.require("radius", hint=f"No radius or diameter column: write the dump as {ATOM_HINT}.")
    uniq, counts = np.unique(ids, return_counts=True)
    if np.any(counts > 1):
        dup = uniq[counts > 1]
        raise DumpFormatError(f"{path}: duplicate atom id(s) {dup[:10].tolist()} "
                              f"({int(np.sum(counts - 1))} extra rows): two snapshots merged or a "
                              "multi-rank dump written twice; keep one snapshot per file.")
    order = np.argsort(ids)
    out = {"ids": ids[order], "positions": x[order], "radii": np.asarray(radii)[order],
           "step": d.timestep, "box": d.box, "periodic": d.periodic, "bounds": d.bounds,
           "steps": d.steps, "tilt": d.tilt}
    for a, b in (("v", ("vx", "vy", "vz")), ("f", ("fx", "fy", "fz")),
                 ("omega", ("omegax", "omegay", "omegaz"))):
        if all(c in d.columns for c in b):
            out[a] = np.column_stack([d.columns[c] for c in b])[order]
    if "mass" in d.columns:
        out["mass"] = d.columns["mass"][order]
    return out


def _vec(d, names):
    if all(c in d.columns for c in names):
        return np.column_stack([d.columns[c] for c in names]) if len(d) else np.zeros((0, 3))
    return None


def read_pairs(path, layouts=None, timestep: int | None = None, snapshot: int = -1) -> dict:
    """Local dump of the grain-grain contacts -> dict(pairs, force, force_normal, force_tangential,
    contact_point, step); a vector the dump lacks is None (``load`` derives it where it can)."""
    d = read_dump(path, snapshot=snapshot, layouts=layouts, timestep=timestep)
    hint = f"Dump the contacts with both atom ids and the forces: {PAIR_HINT}."
    pairs = np.column_stack([d.ints("id1", hint=hint), d.ints("id2", hint=hint)]).reshape(-1, 2)
    out = {"pairs": pairs, "force": _vec(d, ("fx", "fy", "fz")),
           "force_normal": _vec(d, ("fnx", "fny", "fnz")),
           "force_tangential": _vec(d, ("ftx", "fty", "ftz")),
           "contact_point": _vec(d, ("cpx", "cpy", "cpz")), "step": d.timestep}
    if out["force"] is None and (out["force_normal"] is None or out["force_tangential"] is None):
        d.require("fx", "fy", "fz", hint=f"The contact dump holds no forces: {PAIR_HINT}.")
    key = np.sort(out["pairs"], axis=1)
    _, first = np.unique(key, axis=0, return_index=True)
    if len(first) != len(key):
        raise DumpFormatError(f"{path}: {len(key) - len(first)} duplicate contact pair(s), e.g. "
                              f"{key[np.setdiff1d(np.arange(len(key)), first)[0]].tolist()}: "
                              "a contact listed twice (several ranks with newton off?).")
    return out


def read_walls(path, layouts=None, timestep: int | None = None, snapshot: int = -1) -> dict:
    """Local dump of compute wall/gran/local -> dict(wall_index (mesh), wall_grain, wall_force,
    wall_point (contact points on the walls, None without ``pos``), step)."""
    d = read_dump(path, snapshot=snapshot, layouts=layouts, timestep=timestep)
    hint = ("Dump the wall contacts as 'compute wgl all wall/gran/local id force' (add 'pos' for "
            "exact wall positions) and 'dump dW all local N FILE c_wgl[1] ...'.")
    idx, grain = d.ints("wall", hint=hint), d.ints("id", hint=hint)
    force = np.column_stack(d.require("fx", "fy", "fz", hint=hint)) if len(d) else np.zeros((0, 3))
    return {"wall_index": idx, "wall_grain": grain, "wall_force": force,
            "wall_point": _vec(d, ("wcpx", "wcpy", "wcpz")), "step": d.timestep}


def read_wall_file(path) -> dict:
    """The deck's walls.txt: box (3, 2), wall forces (6, 3), stresses (6,), step and status."""
    import re
    lines = read_lines(Path(path))
    head = lines[0] if lines else ""
    m = re.search(r"step (\d+) P (\S+) status (\S+)", head)
    rows = {ln.split()[0]: ln.split()[1:] for ln in lines[1:] if ln.strip() and ln[0] != "#"}
    if not m or any(w not in rows or len(rows[w]) != 6 for w in WALL_NAMES):
        raise DumpFormatError(f"{path}: not a complete walls file (header with step/P/status and "
                              f"six rows {' '.join(WALL_NAMES)} of 6 values); truncated?")
    v = np.array([[float(x) for x in rows[w]] for w in WALL_NAMES])
    return {"box": v[:, 0].reshape(3, 2), "wall_total_force": v[:, 1:4], "area": v[:, 4],
            "stress": v[:, 5], "step": int(m.group(1)), "pressure": float(m.group(2)),
            "status": m.group(3)}


def check_inside(ids, positions, radii, box, path="atoms", max_overlap=0.5, periodic=None,
                 sources=None):
    """Raise if a grain centre is outside the walls or overlaps a wall by more than max_overlap*r
    (periodic axes are not checked)."""
    lo, hi = box[:, 0], box[:, 1]
    depth = np.maximum(lo - (positions - radii[:, None]), (positions + radii[:, None]) - hi)
    if periodic is not None:
        depth[:, np.asarray(periodic, bool)] = -np.inf
    bad = np.nonzero(np.any(depth > max_overlap * radii[:, None], axis=1))[0]
    if bad.size:
        k = bad[0]
        where = f" (walls from: {sources})" if sources else ""
        raise DumpFormatError(
            f"{path}: {bad.size} grain(s) outside the walls, e.g. id {int(ids[k])} at "
            f"{positions[k].tolist()} (radius {radii[k]:.4g}) for walls lo={lo.tolist()} "
            f"hi={hi.tolist()}{where}. Atom dump and walls are from different states, the deck's "
            "walls are not the ones that ran, or grains escaped through a gap between wall "
            "plates: check the steps and the walls (pass deck= or the wall dump).")


def complete_contacts(pairs: dict, atoms: dict, box, periodic, tilt=None) -> dict:
    """Fill what the contact dump lacks: force = normal + tangential; the normal/tangential split
    of the force along the line of centres (LIGGGHTS' definition); contact points at
    (x_i r_j + x_j r_i) / (r_i + r_j) with the minimum-image branch vector (LIGGGHTS' formula)."""
    out = dict(pairs)
    ids = atoms["ids"]
    rows = np.searchsorted(ids, pairs["pairs"].ravel()).reshape(-1, 2)
    x, r = atoms["positions"], atoms["radii"]
    branch = minimum_image(x[rows[:, 1]] - x[rows[:, 0]], box, periodic, tilt)
    if out["force"] is None:
        out["force"] = out["force_normal"] + out["force_tangential"]
    if out["force_normal"] is None or out["force_tangential"] is None:
        n = branch / np.linalg.norm(branch, axis=1)[:, None]
        out["force_normal"] = np.sum(out["force"] * n, axis=1)[:, None] * n
        out["force_tangential"] = out["force"] - out["force_normal"]
    if out["contact_point"] is None:
        ri, rj = r[rows[:, 0]], r[rows[:, 1]]
        out["contact_point"] = x[rows[:, 0]] + branch * (ri / (ri + rj))[:, None]
    return out


def load(path=None, frictionless_walls=None, repair=True, *, atoms=None, pairs=None, walls=None,
         deck=None, snapshot: int = -1, timestep: int | None = None, layouts=None,
         margin: float = 0.0) -> Packing:
    """Load a run's state into a :class:`Packing`.

    ``path``: a run folder (or a run directory holding final/) of any deck, e.g. one of ours; or
    name the files: ``atoms=`` (atom dump), ``pairs=`` (grain-grain contact dump), ``walls=``
    (wall/gran/local dump; False: read none), ``deck=`` (deck or log file(s); default: those in
    the folder). ``snapshot``: which snapshot of the atom dump (index, default the last), or
    ``timestep=``; the local dumps are read at the same timestep. ``layouts`` = {compute ID:
    (kind, keywords)} names ``c_ID[k]`` columns no deck defines. ``margin``: walls taken from the
    grains' extent sit this many mean diameters outside it. Periodic axes (``pp``): positions
    wrapped into the box, branch vectors by minimum image (``Packing.periodic``).

    ``meta``: run.json (parameters, LIGGGHTS version, ...) where the folder has one, our deck's
    walls.txt values (step, status, pressure, wall stresses), ``files`` (what was read),
    ``walls`` (where each wall position came from), per-grain ``atom_force`` / ``atom_velocity``
    / ``atom_omega`` / ``atom_mass`` (rows as ``ids``). Frictionless walls (``mu_wall == 0`` in
    run.json, or ``frictionless_walls=True``): ``wall_force`` keeps the component along the wall
    normal (LIGGGHTS reports a tangential damping term it does not apply; raw forces in
    ``meta["wall_force_raw"]``). ``repair`` (with run.json's ``mu``): the forces of sliding
    contacts, misreported by LIGGGHTS, are recovered from the atom forces
    (``dem_reference.corrections``).
    """
    from .assemble import assemble
    return assemble(path, frictionless_walls=frictionless_walls, repair=repair, atoms=atoms,
                    pairs=pairs, walls=walls, deck=deck, snapshot=snapshot, timestep=timestep,
                    layouts=layouts, margin=margin)
