"""LAMMPS/LIGGGHTS text dumps: snapshots, header kinds, columns named from the header.

:func:`read_dump` returns one snapshot (default the last; ``snapshot=`` by index, ``timestep=`` by
step) as a :class:`Dump`. Columns are found by name from the ``ITEM: ATOMS ...`` /
``ITEM: ENTRIES ...`` header; ``c_ID[k]`` columns of local computes are named from the compute's
definition (``layouts`` = {ID: (kind, keywords)}, see :mod:`dem_reference.layouts`). Files may be
gzip-compressed. :func:`sniff` tells an atom dump from a local dump by its first lines.
Bad input raises :class:`DumpFormatError` naming the file and what to do.
"""
from __future__ import annotations

import gzip
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import DumpFormatError
from .layouts import column_names


@dataclass
class Dump:
    """One snapshot of a text dump: ``columns[name]`` is a float array (n,); ``box`` (3, 2) the
    cell's lo/hi per axis (the BOX BOUNDS; for a triclinic box the cell's own, ``tilt`` its
    tilt factors, see ``dem_reference.cell``); ``bounds`` their flags (e.g. ``["pp", "pp", "ff"]``; None if the header has none);
    ``kind`` "atoms" or "local"; ``steps`` the timesteps of every snapshot in the file."""

    path: str
    timestep: int
    box: np.ndarray
    columns: dict
    bounds: list | None = None
    kind: str = "atoms"
    steps: tuple = ()
    tilt: np.ndarray | None = None      # (xy, xz, yz) of a triclinic box, None if orthogonal

    def __len__(self):
        return len(next(iter(self.columns.values()))) if self.columns else 0

    def require(self, *names, hint=None) -> list[np.ndarray]:
        missing = [n for n in names if n not in self.columns]
        if missing:
            raise DumpFormatError(
                f"{self.path}: missing column(s) {', '.join(missing)} (present: "
                f"{' '.join(self.columns)}). " + (hint or "Write the dump with these columns, as "
                                                  "dem_reference/decks/compress.in does."))
        return [self.columns[n] for n in names]

    def ints(self, name, hint=None) -> np.ndarray:
        (v,) = self.require(name, hint=hint)
        if v.size and (not np.all(np.isfinite(v)) or np.any(v != np.round(v))):
            raise DumpFormatError(f"{self.path}: column {name} holds non-integer values; "
                                  "is the header in the right order?")
        return v.astype(np.int64)

    @property
    def periodic(self) -> np.ndarray:
        """(3,) bool: the axes whose bounds are periodic (``pp``)."""
        return np.array([b == "pp" for b in self.bounds] if self.bounds else [False] * 3)


def open_text(path: Path):
    """The file opened for reading text, gunzipped if it is gzip."""
    with open(path, "rb") as fh:
        magic = fh.read(2)
    if magic == b"\x1f\x8b":
        return gzip.open(path, "rt")
    return open(path, "rt")


def read_lines(path: Path, limit: int | None = None) -> list[str]:
    """The file's lines (``limit``: at most that many), gzip or plain text."""
    try:
        with open_text(path) as fh:
            if limit is None:
                return fh.read().splitlines()
            return [ln.rstrip("\n") for _, ln in zip(range(limit), fh)]
    except (EOFError, OSError, gzip.BadGzipFile, UnicodeDecodeError) as exc:
        raise DumpFormatError(f"{path}: cannot be read ({exc}); the file is truncated or not a "
                              "LIGGGHTS text dump. Rewrite it by re-running the final stage "
                              "(python -m dem_reference run ... resumes the run).") from exc


def sniff(path) -> str | None:
    """"atoms" (``ITEM: ATOMS``), "local" (``ITEM: ENTRIES``) or None: what the file's first
    snapshot header says."""
    try:
        head = read_lines(Path(path), limit=9)
    except DumpFormatError:
        return None
    if len(head) < 9 or not head[0].startswith("ITEM: TIMESTEP"):
        return None
    if head[8].startswith("ITEM: ATOMS"):
        return "atoms"
    if head[8].startswith("ITEM: ENTRIES"):
        return "local"
    return None


def _resolve(tokens, path, layouts, n_values):
    """Column names of a header; ``c_ID[k]`` named from ``layouts[ID]``."""
    refs = [re.fullmatch(r"c_(\w+)(?:\[(\d+)\])?", t) for t in tokens]
    used = {}
    for m in refs:
        if m:
            used[m.group(1)] = max(used.get(m.group(1), 0), int(m.group(2) or 1))
    tables = {}
    for cid, top in used.items():
        if cid not in layouts:
            raise DumpFormatError(
                f"{path}: column c_{cid}[..] comes from compute {cid!r} whose keyword list is "
                "unknown; put the deck or log that defines it in the run folder (or pass deck=), "
                f"or pass layouts={{'{cid}': (kind, keywords)}} (kind 'pair', 'wall' or 'lammps').")
        table = column_names(layouts[cid], top)
        origin = getattr(layouts, "builtin", set())
        if cid in origin and top != len(table):
            raise DumpFormatError(
                f"{path}: {top} columns of compute {cid!r} match no known layout (our deck's "
                f"{cid} has {len(table)}); put the deck or log that defines compute {cid} in the "
                f"folder, or pass deck= or layouts={{'{cid}': (kind, keywords)}}.")
        if top > len(table):
            kind, kws = layouts[cid]
            raise DumpFormatError(f"{path}: column c_{cid}[{top}] beyond the {len(table)} columns "
                                  f"of compute {cid} ({kind}: {' '.join(kws)}); wrong keyword list?")
        tables[cid] = table
    names = [tables[m.group(1)][int(m.group(2) or 1) - 1] if m else t for m, t in zip(refs, tokens)]
    if not tokens:
        names = _by_count(path, layouts, n_values)
    if len(set(names)) != len(names):
        raise DumpFormatError(f"{path}: repeated column names in the header: {' '.join(names)}")
    return names


def _by_count(path, layouts, n_values):
    """Names of a header without column names: the one layout with that many columns."""
    fits = [cid for cid, lay in layouts.items()
            if n_values is not None and len(column_names(lay, n_values)) == n_values]
    if len(fits) != 1:
        raise DumpFormatError(f"{path}: the header names no columns and its {n_values} columns "
                              f"match {'no' if not fits else 'several'} known layout(s) "
                              f"{fits or ''}; write the dump with named columns (dump local ... "
                              "c_ID[1] c_ID[2] ...) or pass layouts= / deck=.")
    return column_names(layouts[fits[0]], n_values)


def _scan(lines, path):
    """[(line index, timestep, rows)] of every snapshot; raises on a truncated file."""
    snaps, i = [], 0
    while i < len(lines):
        if not lines[i].strip():
            i += 1
            continue
        step, n, stop = _header(lines, i, path)
        snaps.append((i, step, n))
        i = stop
    if not snaps:
        raise DumpFormatError(f"{path}: empty file (the run did not reach its final output?)")
    return snaps


def _expect(lines, j, prefix, path):
    if j >= len(lines):
        raise DumpFormatError(f"{path}: truncated: file ends where '{prefix}' was expected "
                              "(the writer was killed?). Re-create the dump.")
    if not lines[j].startswith(prefix):
        raise DumpFormatError(f"{path}, line {j + 1}: expected '{prefix}', found "
                              f"{lines[j][:60]!r}: not a LIGGGHTS text dump")
    return lines[j]


def _header(lines, i, path):
    _expect(lines, i, "ITEM: TIMESTEP", path)
    if i + 9 > len(lines):
        raise DumpFormatError(f"{path}: truncated: the snapshot header at line {i + 1} is "
                              "incomplete (the writer was killed?). Re-create the dump.")
    try:
        step = int(lines[i + 1].split()[0])
        _expect(lines, i + 2, "ITEM: NUMBER OF", path)
        n = int(lines[i + 3].split()[0])
        _expect(lines, i + 4, "ITEM: BOX BOUNDS", path)
        _expect(lines, i + 8, "ITEM: ", path)
    except (ValueError, IndexError) as exc:
        raise DumpFormatError(f"{path}: malformed header near line {i + 1} ({exc})") from exc
    stop = i + 9 + n
    if stop > len(lines):
        raise DumpFormatError(f"{path}: truncated: timestep {step} announces {n} rows but only "
                              f"{len(lines) - i - 9} follow. The run was probably killed while "
                              "writing; resume it to rewrite the final state.")
    return step, n, stop


def _pick(snaps, path, snapshot, timestep):
    steps = [s[1] for s in snaps]
    if timestep is not None:
        if int(timestep) not in steps:
            raise DumpFormatError(f"{path}: no snapshot at timestep {timestep} (the atom dump's): "
                                  "the dumps are from different time steps; this file holds "
                                  f"timesteps {_short(steps)}. Dump every file at the same steps "
                                  "(same N in each dump command), or pick a snapshot they share "
                                  "(snapshot= / timestep=).")
        return snaps[steps.index(int(timestep))]
    try:
        return snaps[int(snapshot)]
    except IndexError:
        raise DumpFormatError(f"{path}: snapshot {snapshot} out of range; the file holds "
                              f"{len(snaps)} snapshot(s) at timesteps {_short(steps)}") from None


def _short(steps):
    return steps if len(steps) <= 8 else f"{steps[:4]} ... {steps[-3:]} ({len(steps)} in all)"


def _box(lines, i, path):
    """(box (3, 2) lo/hi, flags or None, tilt (xy, xz, yz) or None) of a snapshot header. A
    triclinic header (``BOX BOUNDS xy xz yz pp pp pp``) gives each axis' bounding extent and a
    tilt factor; the cell's own lo/hi follow as LAMMPS writes them (its dump documentation):
    xlo = xlo_bound - min(0, xy, xz, xy + xz), xhi = xhi_bound - max(0, xy, xz, xy + xz),
    ylo = ylo_bound - min(0, yz), yhi = yhi_bound - max(0, yz)."""
    words = lines[i + 4].split()[3:]
    triclinic = words[:3] == ["xy", "xz", "yz"]
    flags = words[3:] if triclinic else words
    if len(flags) > 3 or (not triclinic and any(w in ("xy", "xz", "yz") for w in words)):
        raise DumpFormatError(f"{path}: unreadable BOX BOUNDS line ({lines[i + 4].strip()}): "
                              "expected 'ITEM: BOX BOUNDS [xy xz yz] f1 f2 f3'")
    ncol = 3 if triclinic else 2
    try:
        rows = np.array([[float(v) for v in lines[i + 5 + a].split()[:ncol]] for a in range(3)])
    except (ValueError, IndexError) as exc:
        raise DumpFormatError(f"{path}: malformed BOX BOUNDS near line {i + 5} ({exc})") from exc
    if rows.shape != (3, ncol):
        raise DumpFormatError(f"{path}: malformed BOX BOUNDS near line {i + 5}: {ncol} numbers per "
                              "axis expected")
    flags = flags if len(flags) == 3 else None
    if not triclinic:
        return rows, flags, None
    xy, xz, yz = rows[:, 2]
    box = rows[:, :2].copy()
    box[0, 0] -= min(0.0, xy, xz, xy + xz)
    box[0, 1] -= max(0.0, xy, xz, xy + xz)
    box[1, 0] -= min(0.0, yz)
    box[1, 1] -= max(0.0, yz)
    return box, flags, np.array([xy, xz, yz])


def read_dump(path, snapshot: int = -1, layouts=None, timestep: int | None = None) -> Dump:
    """Snapshot ``snapshot`` (index, default the last) or the one at ``timestep`` of a text dump."""
    from .layouts import builtin_layouts
    path = Path(path)
    if not path.exists():
        raise DumpFormatError(f"{path}: no such file")
    layouts = builtin_layouts() if layouts is None else layouts
    lines = read_lines(path)
    snaps = _scan(lines, path)
    i, step, n = _pick(snaps, path, snapshot, timestep)
    box, bounds, tilt = _box(lines, i, path)
    head = lines[i + 8]
    kind = "atoms" if head.startswith("ITEM: ATOMS") else "local"
    start, stop = i + 9, i + 9 + n
    rows = [ln.split() for ln in lines[start:stop]]
    names = _resolve(head.split()[2:], path, layouts, len(rows[0]) if rows else None)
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
    return Dump(str(path), step, box, cols, bounds, kind, tuple(s[1] for s in snaps), tilt)


def header_names(path, layouts) -> list[str]:
    """Column names of the first snapshot's header (named as :func:`read_dump` names them)."""
    path = Path(path)
    lines = read_lines(path, limit=10)
    if len(lines) < 9 or not lines[8].startswith("ITEM: "):
        raise DumpFormatError(f"{path}: not a LIGGGHTS/LAMMPS text dump (no 'ITEM:' header)")
    n_values = len(lines[9].split()) if len(lines) > 9 else None
    return _resolve(lines[8].split()[2:], path, layouts, n_values)
