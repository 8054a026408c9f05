"""Readers of LIGGGHTS text dumps and of a run's final state (:func:`load` -> :class:`Packing`).

Columns are found by name from the ``ITEM: ATOMS ...`` / ``ITEM: ENTRIES ...`` header. A local dump of
``compute pair/gran/local`` or ``wall/gran/local`` names its columns ``c_ID[k]``; those are named from
the compute's keyword list (``PAIR_KEYWORDS`` / ``WALL_KEYWORDS``, the ones of decks/compress.in),
so ``c_pgl[7]`` is ``id1``. Headers that already carry names (``id1 id2 fx ...``) are read as they are.
Files may be gzip-compressed (``.gz``). Bad input raises :class:`DumpFormatError`.
"""
from __future__ import annotations

import gzip
import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .corrections import project_wall_forces, repair_sliding
from .errors import DumpFormatError
from .packing import Packing

# column names produced by each keyword of the two local computes (LIGGGHTS 3.8 layout)
_PAIR_COLUMNS = {
    "pos": ("x1", "y1", "z1", "x2", "y2", "z2"),
    "vel": ("vx1", "vy1", "vz1", "vx2", "vy2", "vz2"),
    "id": ("id1", "id2", "periodic"),
    "force": ("fx", "fy", "fz"),
    "force_normal": ("fnx", "fny", "fnz"),
    "force_tangential": ("ftx", "fty", "ftz"),
    "torque": ("tx", "ty", "tz"),
    "contactArea": ("area",),
    "delta": ("delta",),
    "contactPoint": ("cpx", "cpy", "cpz"),
}
_WALL_COLUMNS = dict(_PAIR_COLUMNS, id=("wall", "tri", "id"), pos=("x", "y", "z"),
                     vel=("vx", "vy", "vz"))
PAIR_KEYWORDS = ("pos", "id", "force", "force_normal", "force_tangential", "contactPoint")
WALL_KEYWORDS = ("id", "force", "contactPoint")
COMPUTE_KEYWORDS = {"pgl": ("pair", PAIR_KEYWORDS), "wgl": ("wall", WALL_KEYWORDS)}
WALL_NAMES = ("xlo", "xhi", "ylo", "yhi", "zlo", "zhi")
_FILES = ("atoms.dump", "pairs.dump", "walls.dump", "walls.txt")


def local_names(kind: str, keywords) -> list[str]:
    """Column names of a ``pair``/``wall`` gran/local compute defined with these keywords."""
    table = _PAIR_COLUMNS if kind == "pair" else _WALL_COLUMNS
    names = []
    for k in keywords:
        if k not in table:
            raise DumpFormatError(f"unknown {kind}/gran/local keyword {k!r}; known: {sorted(table)}")
        names.extend(table[k])
    return names


@dataclass
class Dump:
    """One snapshot of a LIGGGHTS text dump: ``columns[name]`` is a float array (n,)."""

    path: str
    timestep: int
    box: np.ndarray
    columns: dict

    def __len__(self):
        return len(next(iter(self.columns.values()))) if self.columns else 0

    def require(self, *names) -> list[np.ndarray]:
        missing = [n for n in names if n not in self.columns]
        if missing:
            raise DumpFormatError(
                f"{self.path}: missing column(s) {', '.join(missing)} (present: "
                f"{' '.join(self.columns)}). Write the dump with these columns, as "
                "dem_reference/decks/compress.in does.")
        return [self.columns[n] for n in names]

    def ints(self, name) -> np.ndarray:
        (v,) = self.require(name)
        if v.size and (not np.all(np.isfinite(v)) or np.any(v != np.round(v))):
            raise DumpFormatError(f"{self.path}: column {name} holds non-integer values; "
                                  "is the header in the right order?")
        return v.astype(np.int64)


def _open_text(path: Path):
    with open(path, "rb") as fh:
        magic = fh.read(2)
    if magic == b"\x1f\x8b":
        return gzip.open(path, "rt")
    return open(path, "rt")


def _read_lines(path: Path) -> list[str]:
    try:
        with _open_text(path) as fh:
            return fh.read().splitlines()
    except (EOFError, OSError, gzip.BadGzipFile, UnicodeDecodeError) as exc:
        raise DumpFormatError(f"{path}: cannot be read ({exc}); the file is truncated or not a "
                              "LIGGGHTS text dump. Rewrite it by re-running the final stage "
                              "(python -m dem_reference run ... resumes the run).") from exc


def _resolve(tokens, path, layouts):
    names = []
    for tok in tokens:
        m = re.fullmatch(r"c_(\w+)\[(\d+)\]", tok)
        if not m:
            names.append(tok)
            continue
        cid, k = m.group(1), int(m.group(2))
        if cid not in layouts:
            raise DumpFormatError(f"{path}: column {tok} comes from compute {cid!r} whose keyword "
                                  f"list is unknown; pass layouts={{'{cid}': (kind, keywords)}}.")
        kind, kws = layouts[cid]
        table = local_names(kind, kws)
        if k > len(table):
            raise DumpFormatError(f"{path}: column {tok} beyond the {len(table)} columns of "
                                  f"{kind}/gran/local {' '.join(kws)}; wrong keyword list?")
        names.append(table[k - 1])
    if len(set(names)) != len(names):
        raise DumpFormatError(f"{path}: repeated column names in the header: {' '.join(names)}")
    return names


def read_dump(path, snapshot: int = -1, layouts=None) -> Dump:
    """Read snapshot ``snapshot`` (default the last) of a LIGGGHTS atom or local text dump."""
    path = Path(path)
    if not path.exists():
        raise DumpFormatError(f"{path}: no such file")
    layouts = COMPUTE_KEYWORDS if layouts is None else layouts
    lines = _read_lines(path)
    snaps, i = [], 0
    while i < len(lines):
        if not lines[i].strip():
            i += 1
            continue
        snaps.append(i)
        i = _parse_snapshot(lines, i, path, layouts, skip=True)
    if not snaps:
        raise DumpFormatError(f"{path}: empty file (the run did not reach its final output?)")
    dump = _parse_snapshot(lines, snaps[snapshot], path, layouts, skip=False)
    return dump


def _parse_snapshot(lines, i, path, layouts, skip):
    def expect(j, prefix):
        if j >= len(lines):
            raise DumpFormatError(f"{path}: truncated: file ends where '{prefix}' was expected "
                                  "(the writer was killed?). Re-create the dump.")
        if not lines[j].startswith(prefix):
            raise DumpFormatError(f"{path}, line {j + 1}: expected '{prefix}', found "
                                  f"{lines[j][:60]!r}: not a LIGGGHTS text dump")
        return lines[j]

    expect(i, "ITEM: TIMESTEP")
    if i + 9 > len(lines):
        raise DumpFormatError(f"{path}: truncated: the snapshot header at line {i + 1} is "
                              "incomplete (the writer was killed?). Re-create the dump.")
    try:
        step = int(lines[i + 1].split()[0]) if i + 1 < len(lines) else expect(i + 1, "<step>")
        expect(i + 2, "ITEM: NUMBER OF")
        n = int(lines[i + 3].split()[0]) if i + 3 < len(lines) else expect(i + 3, "<count>")
        expect(i + 4, "ITEM: BOX BOUNDS")
        box = np.array([[float(v) for v in lines[i + 5 + a].split()[:2]] for a in range(3)])
        head = expect(i + 8, "ITEM: ")
    except (ValueError, IndexError) as exc:
        raise DumpFormatError(f"{path}: malformed header near line {i + 1} ({exc})") from exc
    tokens = head.split()[2:]
    start, stop = i + 9, i + 9 + n
    if stop > len(lines):
        raise DumpFormatError(f"{path}: truncated: timestep {step} announces {n} rows but only "
                              f"{len(lines) - start} follow. The run was probably killed while "
                              "writing; resume it to rewrite the final state.")
    if skip:
        return stop
    names = _resolve(tokens, path, layouts)
    rows = [ln.split() for ln in lines[start:stop]]
    bad = [k for k, r in enumerate(rows) if len(r) != len(names)]
    if bad:
        k = bad[0]
        raise DumpFormatError(f"{path}, line {start + k + 1}: {len(rows[k])} values, the header "
                              f"has {len(names)} columns: truncated or corrupted row")
    try:
        data = np.array(rows, dtype=float).reshape(n, len(names))
    except ValueError as exc:
        raise DumpFormatError(f"{path}: non-numeric value in the data rows ({exc})") from exc
    cols = {name: data[:, k].copy() for k, name in enumerate(names)}
    return Dump(str(path), step, box, cols)


def read_atoms(path) -> dict:
    """Atom dump -> dict(ids, positions, radii, step, extra columns ...), sorted by id."""
    d = read_dump(path)
    ids = d.ints("id")
    x, y, z = d.require("x", "y", "z")
    if "radius" in d.columns:
        radii = d.columns["radius"]
    elif "diameter" in d.columns:
        radii = 0.5 * d.columns["diameter"]
    else:
        d.require("radius")
    uniq, counts = np.unique(ids, return_counts=True)
    if np.any(counts > 1):
        dup = uniq[counts > 1]
        raise DumpFormatError(f"{path}: duplicate atom id(s) {dup[:10].tolist()} "
                              f"({int(np.sum(counts - 1))} extra rows): two snapshots merged or a "
                              "multi-rank dump written twice; keep one snapshot per file.")
    order = np.argsort(ids)
    out = {"ids": ids[order], "positions": np.column_stack([x, y, z])[order],
           "radii": np.asarray(radii)[order], "step": d.timestep}
    for a, b in (("v", ("vx", "vy", "vz")), ("f", ("fx", "fy", "fz")),
                 ("omega", ("omegax", "omegay", "omegaz"))):
        if all(c in d.columns for c in b):
            out[a] = np.column_stack([d.columns[c] for c in b])[order]
    if "mass" in d.columns:
        out["mass"] = d.columns["mass"][order]
    return out


def read_pairs(path, layouts=None) -> dict:
    """Local dump of compute pair/gran/local -> dict(pairs, force, force_normal, ...)."""
    d = read_dump(path, layouts=layouts)
    pairs = np.column_stack([d.ints("id1"), d.ints("id2")])
    vec = lambda *c: np.column_stack(d.require(*c)) if len(d) else np.zeros((0, 3))
    out = {"pairs": pairs.reshape(-1, 2), "force": vec("fx", "fy", "fz"),
           "force_normal": vec("fnx", "fny", "fnz"), "force_tangential": vec("ftx", "fty", "ftz"),
           "contact_point": vec("cpx", "cpy", "cpz"), "step": d.timestep}
    key = np.sort(out["pairs"], axis=1)
    _, first = np.unique(key, axis=0, return_index=True)
    if len(first) != len(key):
        raise DumpFormatError(f"{path}: {len(key) - len(first)} duplicate contact pair(s), e.g. "
                              f"{key[np.setdiff1d(np.arange(len(key)), first)[0]].tolist()}: "
                              "a contact listed twice (several ranks with newton off?).")
    return out


def read_walls(path, layouts=None) -> dict:
    """Local dump of compute wall/gran/local -> dict(wall_index, wall_grain, wall_force, step)."""
    d = read_dump(path, layouts=layouts)
    idx, grain = d.ints("wall"), d.ints("id")
    if np.any((idx < 0) | (idx > 5)):
        raise DumpFormatError(f"{path}: wall index outside 0..5 (six walls expected)")
    force = np.column_stack(d.require("fx", "fy", "fz")) if len(d) else np.zeros((0, 3))
    return {"wall_index": idx, "wall_grain": grain, "wall_force": force, "step": d.timestep}


def read_wall_file(path) -> dict:
    """The deck's walls.txt: box (3, 2), wall forces (6, 3), stresses (6,), step and status."""
    lines = _read_lines(Path(path))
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


def check_inside(ids, positions, radii, box, path="atoms", max_overlap=0.5):
    """Raise if a grain centre is outside the walls or overlaps a wall by more than max_overlap*r."""
    lo, hi = box[:, 0], box[:, 1]
    depth = np.maximum(lo - (positions - radii[:, None]), (positions + radii[:, None]) - hi)
    bad = np.nonzero(np.any(depth > max_overlap * radii[:, None], axis=1))[0]
    if bad.size:
        k = bad[0]
        raise DumpFormatError(
            f"{path}: {bad.size} grain(s) outside the walls, e.g. id {int(ids[k])} at "
            f"{positions[k].tolist()} (radius {radii[k]:.4g}) for walls lo={lo.tolist()} "
            f"hi={hi.tolist()}. Atom dump and walls file are from different states, or grains "
            "escaped through a gap between wall plates: check the steps and the plates.")


def _find(folder: Path, name: str) -> Path:
    for cand in (folder / name, folder / (name + ".gz")):
        if cand.exists():
            return cand
    raise DumpFormatError(f"{folder}: no {name} (or {name}.gz). A final state needs "
                          f"{', '.join(_FILES)}; did the run finish? (python -m dem_reference run "
                          "... --out DIR resumes it)")


def load(path, frictionless_walls=None, repair=True) -> Packing:
    """Load a finished run: ``path`` is a run directory (holding final/) or the final folder.

    ``meta`` holds run.json (parameters, LIGGGHTS version, ...), the wall file's step, status,
    pressure and wall stresses, and per-grain ``atom_force`` / ``atom_velocity`` / ``atom_omega``
    / ``atom_mass`` arrays (rows as ``ids``). Frictionless walls (``mu_wall == 0`` in the
    parameters, or ``frictionless_walls=True``): wall/gran/local reports the tangential damping
    term of a contact that LIGGGHTS does not apply (the Coulomb cap is 0), so ``wall_force`` keeps
    the component along the wall normal (the raw forces are in ``meta["wall_force_raw"]``).
    ``repair``: the forces of sliding contacts, misreported by LIGGGHTS, are recovered from the
    atom forces (``dem_reference.corrections``; ``meta["sliding_contacts"]``, ``"sliding_index"``,
    ``"repair_residual"``, the reported values in ``meta["force_reported"]``).
    """
    path = Path(path)
    if not path.is_dir():
        raise DumpFormatError(f"{path}: not a directory (give a run directory or its final/)")
    final = path / "final" if (path / "final").is_dir() else path
    atoms = read_atoms(_find(final, "atoms.dump"))
    pairs = read_pairs(_find(final, "pairs.dump"))
    walls = read_walls(_find(final, "walls.dump"))
    wfile = read_wall_file(_find(final, "walls.txt"))
    steps = {"atoms": atoms["step"], "pairs": pairs["step"], "walls": walls["step"],
             "walls.txt": wfile["step"]}
    if len(set(steps.values())) != 1:
        raise DumpFormatError(f"{final}: the final files are from different time steps {steps}; "
                              "re-run the final output so they come from one state.")
    meta = {}
    for cand in (final / "run.json", final.parent / "run.json"):
        if cand.exists():
            meta = json.loads(cand.read_text())
            break
    params = meta.get("parameters", {})
    if "N" in params and int(params["N"]) != len(atoms["ids"]):
        raise DumpFormatError(f"{final}: the atom dump holds {len(atoms['ids'])} grains, the run "
                              f"inserted {params['N']}: grains were lost (left the domain) or the "
                              "dump is incomplete; do not use this state.")
    check_inside(atoms["ids"], atoms["positions"], atoms["radii"], wfile["box"], str(final))
    known = set(atoms["ids"].tolist())
    for what, ids in (("contact", pairs["pairs"].ravel()), ("wall contact", walls["wall_grain"])):
        unknown = set(ids.tolist()) - known
        if unknown:
            raise DumpFormatError(f"{final}: {what} list names atom id(s) "
                                  f"{sorted(unknown)[:10]} absent from the atom dump")
    meta.update({"step": wfile["step"], "status": wfile["status"],
                 "pressure": wfile["pressure"], "wall_stress": wfile["stress"].tolist(),
                 "wall_total_force": wfile["wall_total_force"].tolist(), "folder": str(final),
                 "timestep": float(params.get("dt", 1e-5))})
    wall_force = walls["wall_force"]
    if frictionless_walls is None:
        frictionless_walls = float(params.get("mu_wall", "nan")) == 0.0
    if frictionless_walls and len(wall_force):
        meta["wall_force_raw"] = wall_force
        wall_force = project_wall_forces(walls["wall_index"], wall_force)
    meta["frictionless_walls"] = bool(frictionless_walls)
    force, force_t = pairs["force"], pairs["force_tangential"]
    if repair and "f" in atoms and "mu" in params and len(force):
        order = np.argsort(atoms["ids"])
        rows = order[np.searchsorted(atoms["ids"], pairs["pairs"].ravel(), sorter=order)]
        wrows = order[np.searchsorted(atoms["ids"], walls["wall_grain"], sorter=order)]
        force, force_t, info = repair_sliding(rows.reshape(-1, 2), force, pairs["force_normal"],
                                              force_t, wrows, wall_force, atoms["f"],
                                              float(params["mu"]))
        if info["sliding_contacts"]:
            meta["force_reported"] = pairs["force"]
            meta["force_tangential_reported"] = pairs["force_tangential"]
        meta.update({k: v for k, v in info.items()})
    for k, name in (("v", "velocity"), ("f", "force"), ("omega", "omega"), ("mass", "mass")):
        if k in atoms:  # per-grain arrays, rows as in Packing.ids
            meta["atom_" + name] = atoms[k]
    return Packing(ids=atoms["ids"], positions=atoms["positions"], radii=atoms["radii"],
                   pairs=pairs["pairs"], force=force, force_normal=pairs["force_normal"],
                   force_tangential=force_t, contact_point=pairs["contact_point"],
                   wall_index=walls["wall_index"], wall_grain=walls["wall_grain"],
                   wall_force=wall_force, box=wfile["box"], meta=meta)
