"""Shipped dumps that hold only the columns the analysis reads.

A final state as the deck writes it keeps more than the analysis reads: of a contact both centres,
the periodic flag and the total force beside its normal and tangential parts; of a grain its
angular velocity. The
analysis (:func:`dem_reference.readers.load`) reads the atom ids, centres, radii, masses,
velocities and forces of the grains, and of each contact the two ids, the normal and tangential
forces and the contact point; the total force is their sum (LIGGGHTS' dumps agree to ~1e-11
relative) and the centres come from the atom dump. :func:`slim_dump` rewrites a dump with the
columns of :data:`SHIPPED_COLUMNS`, token for token (the values are the dumped text, not
re-printed), under a header that names them (``ITEM: ENTRIES id1 id2 fnx ...``), so no deck is
needed to read it; what the analysis computes from it is the same to ~1e-11 relative. At
N = 20000 the two dumps shrink from 6.8 to 4.4 MB gzipped (21 -> 11 and 16 -> 13 columns).
"""
from __future__ import annotations

import gzip
import os
from pathlib import Path

from .dumps import header_names, open_text
from .errors import DumpFormatError
from .layouts import builtin_layouts
from .runfolder import layouts_for, read_decks, scan_decks

#: columns each shipped dump keeps where it has them (by the names :mod:`dem_reference.layouts`
#: gives them); a dump not listed here (walls.dump, walls.txt, box.txt) is shipped whole
SHIPPED_COLUMNS = {
    "atoms.dump": ("id", "type", "x", "y", "z", "xu", "yu", "zu", "xs", "ys", "zs", "radius",
                   "diameter", "mass", "vx", "vy", "vz", "fx", "fy", "fz"),
    "pairs.dump": ("id1", "id2", "fnx", "fny", "fnz", "ftx", "fty", "ftz", "cpx", "cpy", "cpz"),
}
_SPLIT = ("fnx", "fny", "fnz", "ftx", "fty", "ftz")


def shipped_columns(name: str, names) -> list[str]:
    """The columns of ``names`` (a dump's) that the shipped ``name`` keeps, in the dump's order:
    those of ``SHIPPED_COLUMNS``, and a contact dump's total force where it lacks its normal and
    tangential parts."""
    keep = set(SHIPPED_COLUMNS[name])
    if name == "pairs.dump" and not all(c in names for c in _SPLIT):
        keep |= {"fx", "fy", "fz"}
    return [c for c in names if c in keep]


def slim_dump(src, dst, name, layouts=None) -> tuple[int, int]:
    """Write the dump ``src`` (plain or gzip) to ``dst`` (gzip -9, written atomically) with the
    columns the shipped ``name`` keeps (:func:`shipped_columns`; ``layouts`` names ``c_ID[k]``
    columns, see ``read_dump``). Returns (columns before, columns after). Raises
    DumpFormatError for a truncated dump or snapshots with different headers."""
    src, dst = Path(src), Path(dst)
    layouts = builtin_layouts() if layouts is None else layouts
    names = header_names(src, layouts)
    keep = shipped_columns(name, names)
    pick = [names.index(k) for k in keep]
    tmp = dst.with_name(dst.name + ".part")
    try:
        with open_text(src) as fi, gzip.open(tmp, "wt", compresslevel=9) as fo:
            _copy_picked(fi, fo, pick, keep, len(names), src)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, dst)
    return len(names), len(keep)


def _copy_picked(fi, fo, pick, keep, n_columns, src):
    """Stream the snapshots of ``fi`` into ``fo``, rows (of ``n_columns`` values) cut to the
    columns ``pick``."""
    head, item, n_rows, rows_left = 0, None, 0, 0
    for k, line in enumerate(fi, start=1):
        if rows_left:
            tok = line.split()
            if len(tok) != n_columns:
                raise DumpFormatError(f"{src}, line {k}: {len(tok)} values, the header has "
                                      f"{n_columns}: truncated or corrupted row")
            fo.write(" ".join(tok[j] for j in pick) + "\n")
            rows_left -= 1
            continue
        if line.startswith("ITEM: TIMESTEP"):
            head = 0
        if head == 3:  # the row count, after "ITEM: NUMBER OF ..."
            n_rows = int(line.split()[0])
        if head == 8:  # "ITEM: ATOMS ..." / "ITEM: ENTRIES ...": the column names
            if item is not None and line != item:
                raise DumpFormatError(f"{src}, line {k}: the snapshots' headers differ; slim "
                                      "one snapshot per file")
            item, rows_left = line, n_rows
            fo.write(f"{' '.join(line.split()[:2])} {' '.join(keep)}\n")
        else:
            fo.write(line)
        head += 1
    if rows_left:
        raise DumpFormatError(f"{src}: truncated: {rows_left} rows of the last snapshot missing")


def slim_folder(folder) -> dict:
    """Slim the dumps of a shipped packing folder in place (those of ``SHIPPED_COLUMNS`` found,
    ``NAME`` or ``NAME.gz``; the deck or log in the folder names their ``c_ID[k]`` columns).
    Returns {file: (columns before, after, bytes before, after)}; a dump already slim is left
    as it is."""
    folder = Path(folder)
    layouts = layouts_for(read_decks(scan_decks(folder)))
    done = {}
    for name in SHIPPED_COLUMNS:
        src = next((p for p in (folder / f"{name}.gz", folder / name) if p.exists()), None)
        if src is None:
            continue
        names = header_names(src, layouts)
        if shipped_columns(name, names) == names:
            continue
        size = src.stat().st_size
        dst = folder / f"{name}.gz"
        cols = slim_dump(src, dst, name, layouts)
        if src != dst:
            src.unlink()
        done[name] = (*cols, size, dst.stat().st_size)
    return done


def main(argv=None) -> int:
    import argparse
    ap = argparse.ArgumentParser(prog="python -m dem_reference.slim", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folders", nargs="+", type=Path, help="shipped packing folders")
    args = ap.parse_args(argv)
    for folder in args.folders:
        for name, (c0, c1, b0, b1) in slim_folder(folder).items():
            print(f"{folder}/{name}: {c0} -> {c1} columns, {b0 / 1e6:.2f} -> {b1 / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
