"""A run's files put together into one :class:`Packing` (the body of :func:`dem_reference.load`)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .corrections import project_wall_forces, repair_sliding
from .errors import DumpFormatError, InvalidInputError
from .packing import Packing
from .readers import (check_inside, complete_contacts, read_atoms, read_pairs, read_wall_file,
                      read_walls)
from .runfolder import (ATOM_HINT, PAIR_HINT, classify_local, deck_files, layouts_for, one_of,
                        read_decks, scan_folder)
from .walls import deck_faces, mesh_faces, resolve_box


def _given(value, folder):
    """A file argument: as given, or relative to the run folder."""
    if value is None or value is False:
        return value
    p = Path(value)
    if not p.exists() and folder is not None and (folder / p).exists():
        p = folder / p
    if not p.exists():
        raise DumpFormatError(f"{value}: no such file")
    return p


def find_files(path, atoms, pairs, walls, deck, layouts) -> dict:
    """{'folder', 'atoms', 'pairs', 'walls', 'wall_file', 'decks', 'layouts'} of a run."""
    folder = None
    if path is not None:
        path = Path(path)
        if not path.is_dir():
            raise DumpFormatError(f"{path}: not a directory (give a run directory or its final/, "
                                  "or name the files: load(atoms=..., pairs=...))")
        folder = path / "final" if (path / "final").is_dir() else path
    elif atoms is None or pairs is None:
        raise DumpFormatError("load needs a run folder, or atoms= and pairs= (the atom dump and "
                              "the contact dump)")
    atoms, pairs, walls = (_given(v, folder) for v in (atoms, pairs, walls))
    found = scan_folder(folder) if folder is not None else {"atoms": [], "local": [],
                                                           "wall_file": None}
    home = folder if folder is not None else Path(atoms).parent
    decks = read_decks(deck_files(home, deck))
    lay = layouts_for(decks, layouts)
    local = [p for p in found["local"] if p not in (pairs, walls)]
    kinds = classify_local(local, lay) if (pairs is None or walls is None) else {}
    out = {"folder": home, "decks": decks, "layouts": lay, "wall_file": found["wall_file"]}
    out["atoms"] = atoms or one_of(found["atoms"], "atom", folder, "atoms")
    out["pairs"] = pairs or one_of(kinds.get("pairs", []), "contact", folder, "pairs")
    out["walls"] = walls if walls is not None else one_of(kinds.get("walls", []), "wall contact",
                                                          folder, "walls")
    if out["atoms"] is None:
        raise DumpFormatError(f"{folder}: no atom dump (a file with an 'ITEM: ATOMS' header). "
                              f"Add one to the deck: {ATOM_HINT}; or pass atoms='FILE'.")
    if out["pairs"] is None:
        raise DumpFormatError(f"{folder}: no dump of the grain-grain contacts (an 'ITEM: ENTRIES' "
                              f"dump naming id1 id2). Add to the deck: {PAIR_HINT}.")
    if not out["walls"] and out["wall_file"] is not None and walls is not False:
        raise DumpFormatError(f"{folder}: walls.txt is there (our deck's output) but no dump of "
                              "the wall contacts (walls.dump): a final state needs atoms.dump, "
                              "pairs.dump, walls.dump, walls.txt; did the run finish? "
                              "(python -m dem_reference run ... --out DIR resumes it)")
    return out


def _run_json(folder):
    for cand in (folder / "run.json", folder.parent / "run.json"):
        if cand.exists():
            return json.loads(cand.read_text())
    return {}


def _box(files, atoms, wall, wfile):
    """(box, wall_index per wall contact, sources): walls.txt, wall dump, deck, extent."""
    known, wall_index = {}, np.zeros(0, np.int64)
    if wfile is not None:
        known = {f: (wfile["box"][f // 2, f % 2], f"{files['wall_file']}") for f in range(6)}
    if wall is not None and len(wall["wall_index"]):
        if wfile is not None:
            wall_index = wall["wall_index"]
            if np.any((wall_index < 0) | (wall_index > 5)):
                raise DumpFormatError(f"{files['walls']}: wall index outside 0..5 (six walls "
                                      "expected)")
        else:
            rows = np.searchsorted(atoms["ids"], wall["wall_grain"])
            faces, where = mesh_faces(wall["wall_index"], rows, wall["wall_force"],
                                      atoms["positions"], atoms["radii"], wall["wall_point"],
                                      str(files["walls"]))
            wall_index = np.array([faces[int(m)] for m in wall["wall_index"]], np.int64)
            known.update(where)
    for face, v in deck_faces(files["decks"]["planes"], atoms["positions"],
                              ", ".join(files["decks"]["files"]) or "deck").items():
        known.setdefault(face, v)
    box, sources = resolve_box(atoms["positions"], atoms["radii"], atoms["box"],
                               atoms["periodic"], known, files["margin"])
    return box, wall_index, sources


def _check_ids(files, atoms, pairs, wall):
    known = set(atoms["ids"].tolist())
    for what, ids, f in (("contact", pairs["pairs"].ravel(), files["pairs"]),
                         ("wall contact", wall["wall_grain"], files["walls"])):
        unknown = set(ids.tolist()) - known
        if unknown:
            raise DumpFormatError(f"{f}: {what} list names atom id(s) {sorted(unknown)[:10]} "
                                  f"absent from the atom dump {files['atoms']}: the files are "
                                  "from different runs or the atom dump covers a group only")


def _no_walls():
    return {"wall_index": np.zeros(0, np.int64), "wall_grain": np.zeros(0, np.int64),
            "wall_force": np.zeros((0, 3)), "wall_point": None}


def _forces(meta, params, atoms, pairs, wall, frictionless_walls, repair):
    """Wall forces (frictionless walls: normal part) and repaired sliding contacts."""
    wall_force = wall["wall_force"]
    if frictionless_walls is None:
        frictionless_walls = float(params.get("mu_wall", "nan")) == 0.0
    if frictionless_walls and len(wall_force):
        meta["wall_force_raw"] = wall_force
        wall_force = project_wall_forces(wall["wall_index"], wall_force)
    meta["frictionless_walls"] = bool(frictionless_walls)
    force, force_t = pairs["force"], pairs["force_tangential"]
    if repair and "f" in atoms and "mu" in params and len(force):
        ids = atoms["ids"]
        rows = np.searchsorted(ids, pairs["pairs"].ravel())
        wrows = np.searchsorted(ids, wall["wall_grain"])
        force, force_t, info = repair_sliding(rows.reshape(-1, 2), force, pairs["force_normal"],
                                              force_t, wrows, wall_force, atoms["f"],
                                              float(params["mu"]))
        if info["sliding_contacts"]:
            meta["force_reported"] = pairs["force"]
            meta["force_tangential_reported"] = pairs["force_tangential"]
        meta.update(info)
    return wall_force, force, force_t


def assemble(path=None, *, frictionless_walls=None, repair=True, atoms=None, pairs=None,
             walls=None, deck=None, snapshot=-1, timestep=None, layouts=None,
             margin=0.0) -> Packing:
    """:func:`dem_reference.load` (see its docstring)."""
    given = margin
    try:
        margin = float(margin)
    except (TypeError, ValueError):
        margin = float("nan")
    if not np.isfinite(margin) or margin < 0 or isinstance(given, bool):
        raise InvalidInputError(f"margin must be a finite number of diameters >= 0, got {given!r}")
    files = find_files(path, atoms, pairs, walls, deck, layouts)
    files["margin"] = margin
    folder, lay = files["folder"], files["layouts"]
    at = read_atoms(files["atoms"], snapshot=snapshot, timestep=timestep)
    step = at["step"]
    pr = read_pairs(files["pairs"], layouts=lay, timestep=step)
    wall = read_walls(files["walls"], layouts=lay, timestep=step) if files["walls"] else _no_walls()
    wfile = read_wall_file(files["wall_file"]) if files["wall_file"] is not None else None
    if wfile is not None and wfile["step"] != step:
        raise DumpFormatError(f"{folder}: the final files are from different time steps (atoms "
                              f"{step}, walls.txt {wfile['step']}); re-run the final output so "
                              "they come from one state.")
    meta = _run_json(folder)
    params = meta.get("parameters", {})
    if "N" in params and int(params["N"]) != len(at["ids"]):
        raise DumpFormatError(f"{folder}: the atom dump holds {len(at['ids'])} grains, the run "
                              f"inserted {params['N']}: grains were lost (left the domain) or the "
                              "dump is incomplete; do not use this state.")
    _check_ids(files, at, pr, wall)
    box, wall_index, sources = _box(files, at, wall, wfile)
    check_inside(at["ids"], at["positions"], at["radii"], box,
                 str(folder) if wfile is not None else str(files["atoms"]),
                 periodic=at["periodic"], sources=None if wfile is not None else sources)
    pr = complete_contacts(pr, at, box, at["periodic"], at.get("tilt"))
    wall = dict(wall, wall_index=wall_index)
    meta["files"] = {k: str(files[k]) for k in ("atoms", "pairs", "walls", "wall_file")
                     if files[k]}
    meta["files"]["decks"] = files["decks"]["files"]
    meta.update({"step": step, "folder": str(folder), "walls": sources,
                 "periodic": at["periodic"].tolist(), "snapshots": list(at["steps"]),
                 "timestep": float(params.get("dt", 1e-5))})
    if files["decks"]["engine"]:
        meta.setdefault("engine", files["decks"]["engine"])
    if wfile is not None:
        meta.update({"status": wfile["status"], "pressure": wfile["pressure"],
                     "wall_stress": wfile["stress"].tolist(),
                     "wall_total_force": wfile["wall_total_force"].tolist()})
    wall_force, force, force_t = _forces(meta, params, at, pr, wall, frictionless_walls, repair)
    for k, name in (("v", "velocity"), ("f", "force"), ("omega", "omega"), ("mass", "mass")):
        if k in at:  # per-grain arrays, rows as in Packing.ids
            meta["atom_" + name] = at[k]
    return Packing(ids=at["ids"], positions=at["positions"], radii=at["radii"],
                   pairs=pr["pairs"], force=force, force_normal=pr["force_normal"],
                   force_tangential=force_t, contact_point=pr["contact_point"],
                   wall_index=wall["wall_index"], wall_grain=wall["wall_grain"],
                   wall_force=wall_force, box=box, meta=meta, periodic=at["periodic"],
                   tilt=np.zeros(3) if at.get("tilt") is None else at["tilt"])
