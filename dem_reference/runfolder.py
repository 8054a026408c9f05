"""The files of a run folder, found by what they hold (not by their names).

Atom dumps start ``ITEM: TIMESTEP`` and have an ``ITEM: ATOMS`` header, local dumps an
``ITEM: ENTRIES`` header; a local dump is the grain-grain contacts if its columns name both atoms
(``id1 id2``), the wall contacts if they name a wall (``wall``). Decks and logs are the text files
with LAMMPS/LIGGGHTS commands; their ``compute`` lines name the local dumps' columns. Our deck's
``walls.txt`` and ``run.json`` are taken by name.
"""
from __future__ import annotations

from pathlib import Path

from .dumps import header_names, sniff
from .errors import DumpFormatError
from .layouts import builtin_layouts, parse_deck

_COMMANDS = ("atom_style", "pair_style", "compute", "fix", "units", "boundary")
_MAX_TEXT = 50 * 2 ** 20
PAIR_HINT = ("LIGGGHTS: 'compute pgl all pair/gran/local pos id force force_normal "
             "force_tangential contactPoint' and 'dump dP all local N FILE c_pgl[1] ... c_pgl[21]'; "
             "LAMMPS: 'compute pl all pair/local fx fy fz p1 p2 p3 cutoff radius', 'compute pp all "
             "property/local patom1 patom2 cutoff radius' and 'dump dP all local N FILE c_pp[1] "
             "c_pp[2] c_pl[1] c_pl[2] c_pl[3] c_pl[4] c_pl[5] c_pl[6]'")
ATOM_HINT = ("'dump dA all custom N FILE id type x y z radius fx fy fz' (diameter for radius, "
             "xs/xu for x are read too)")


def _is_text_deck(path: Path) -> bool:
    try:
        with open(path, "rb") as fh:
            head = fh.read(256 * 1024)
    except OSError:
        return False
    if b"\x00" in head or head[:2] == b"\x1f\x8b" or head.startswith(b"ITEM:"):
        return False
    text = head.decode("utf-8", "replace")
    if text.startswith(("LAMMPS (", "LIGGGHTS (")):
        return True
    return any(ln.split()[0] in _COMMANDS for ln in text.splitlines() if ln.strip())


def read_decks(paths) -> dict:
    """What the decks and logs say together (``parse_deck`` of each, merged); a compute defined
    differently in two files is an error."""
    info = {"computes": {}, "boundary": None, "planes": [], "mesh_walls": False, "engine": None,
            "files": [str(p) for p in paths]}
    origin = {}
    for p in paths:
        p = Path(p)
        if not p.exists():
            raise DumpFormatError(f"{p}: no such deck or log file")
        with open(p, "rt", errors="replace") as fh:
            one = parse_deck(fh.read(_MAX_TEXT))
        for cid, lay in one["computes"].items():
            if cid in info["computes"] and info["computes"][cid] != lay:
                raise DumpFormatError(f"compute {cid} is defined differently in {origin[cid]} "
                                      f"({' '.join(info['computes'][cid][1])}) and {p} "
                                      f"({' '.join(lay[1])}); pass deck= to say which one ran.")
            info["computes"][cid], origin[cid] = lay, p
        info["boundary"] = info["boundary"] or one["boundary"]
        info["planes"] += [pl for pl in one["planes"] if pl not in info["planes"]]
        info["mesh_walls"] |= one["mesh_walls"]
        info["engine"] = info["engine"] or one["engine"]
    return info


def layouts_for(decks: dict, user=None):
    """Compute layouts: our deck's defaults, replaced by the decks' and then by ``user``'s."""
    lay = builtin_layouts().override(decks.get("computes", {}))
    return lay.override(user) if user else lay


def scan_folder(folder: Path) -> dict:
    """{'atoms': [...], 'local': [...], 'wall_file': path or None}: the dumps of a folder (by
    their headers) and our deck's walls.txt."""
    found = {"atoms": [], "local": [], "wall_file": None}
    for p in sorted(folder.iterdir()):
        if not p.is_file():
            continue
        if p.name in ("walls.txt", "walls.txt.gz"):
            found["wall_file"] = p
            continue
        kind = sniff(p)
        if kind is not None:
            found["atoms" if kind == "atoms" else "local"].append(p)
    return found


def classify_local(paths, layouts) -> dict:
    """{'pairs': [...], 'walls': [...]} of local dumps, by their column names."""
    out = {"pairs": [], "walls": []}
    for p in paths:
        names = header_names(p, layouts)
        if "wall" in names:
            out["walls"].append(p)
        elif "id1" in names or "id2" in names or "ftx" in names or "fnx" in names:
            out["pairs"].append(p)
    return out


def one_of(paths, what, folder, keyword):
    """The single candidate, None if none; two or more is an error naming them."""
    if len(paths) > 1:
        names = ", ".join(Path(p).name for p in paths)
        raise DumpFormatError(f"{folder}: {len(paths)} candidate {what} dumps ({names}); pass "
                              f"{keyword}='FILE' (or --{keyword} FILE) to say which one to read.")
    return paths[0] if paths else None


def deck_files(folder: Path, deck) -> list:
    """The deck/log files: those given (str/path or a list), else the ones found in ``folder``
    and its parent (a run directory holding final/)."""
    if deck is not None:
        return [Path(d) for d in ([deck] if isinstance(deck, (str, Path)) else deck)]
    found = scan_decks(folder)
    return found or (scan_decks(folder.parent) if folder.name == "final" else [])


def scan_decks(folder: Path) -> list:
    return [p for p in sorted(folder.iterdir()) if p.is_file() and sniff(p) is None
            and p.suffix not in (".json", ".gz", ".restart", ".stl") and p.name != "walls.txt"
            and _is_text_deck(p)]
