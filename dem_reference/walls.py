"""The box of a run: where its six walls are, and which wall each dumped wall contact touches.

Per face (xlo xhi ylo yhi zlo zhi), the first source that knows it:

1. our deck's ``walls.txt`` (exact plate positions; mesh index k is face k);
2. a ``wall/gran/local`` dump: each mesh's face is found from its contacts (the side of the
   contact points, with ``pos``, else the direction of the forces on the grains, which must be
   along one axis), its position from the contact points (``pos``: exact) or from the grain
   surfaces (the plane at the least overlapping grain's surface: within the smallest overlap);
3. planar ``fix wall/gran`` walls of the deck or log (LIGGGHTS ``primitive ... xplane X``,
   LAMMPS ``xplane LO HI``);
4. the grains' extent (the plane touching the outermost grain) plus ``margin`` mean diameters.

Periodic axes (``pp`` bounds) have no walls: their box is the dump's bounds. ``sources`` says,
per face, where each position came from.
"""
from __future__ import annotations

import numpy as np

from .errors import DumpFormatError

FACES = ("xlo", "xhi", "ylo", "yhi", "zlo", "zhi")


def mesh_faces(mesh, rows, force, positions, radii, contact=None, path="walls"):
    """{mesh index: face} and {face: (position, how)} from the contacts of a wall dump."""
    faces, where = {}, {}
    for m in np.unique(mesh):
        sel = mesh == m
        r = rows[sel]
        if contact is not None and np.any(contact[sel]):
            gap = positions[r] - contact[sel]               # from the wall to the grain centre
            axis = int(np.argmax(np.abs(gap).mean(axis=0)))
            lo = bool(np.median(gap[:, axis]) > 0)
            pos, how = float(np.median(contact[sel][:, axis])), "contact points"
        else:
            total = force[sel].sum(axis=0)
            axis = int(np.argmax(np.abs(total)))
            if np.abs(total[axis]) < 0.9 * np.linalg.norm(total) or not np.any(total):
                raise DumpFormatError(
                    f"{path}: the contacts of wall mesh {int(m)} push the grains along "
                    f"{total.tolist()}, not along one axis: the analysis needs six axis-aligned "
                    "planar walls. Dump the wall contacts with 'pos' (wall/gran/local pos id "
                    "force) or pass the box (walls.txt).")
            lo = bool(total[axis] > 0)                      # a lo wall pushes towards +axis
            surf = positions[r, axis] + (-1 if lo else 1) * radii[r]
            pos = float(surf.max() if lo else surf.min())
            how = "grain surfaces at its contacts (within the smallest overlap)"
        face = 2 * axis + (0 if lo else 1)
        faces[int(m)] = face
        where.setdefault(face, (pos, f"{path}: mesh {int(m)}, {how}"))
    return faces, where


def deck_faces(planes, positions, deck="deck"):
    """{face: (position, how)} of the planar walls of a deck (sides of one-value planes found
    from the grains: the plane is a lo wall if most centres lie above it)."""
    where = {}
    for axis, side, value in planes:
        if side is None:
            side = "lo" if np.mean(positions[:, axis] > value) > 0.5 else "hi"
        face = 2 * axis + (0 if side == "lo" else 1)
        where.setdefault(face, (value, f"{deck}: fix wall/gran {'xyz'[axis]}plane"))
    return where


def resolve_box(positions, radii, bounds_box, periodic, known, margin=0.0):
    """(box (3, 2), sources {face or axis: how}) from the faces already ``known`` ({face:
    (position, how)}), periodic axes and the grains' extent plus ``margin`` mean diameters."""
    box = np.zeros((3, 2))
    sources = {}
    d = 2.0 * float(np.mean(radii))
    for axis in range(3):
        if periodic[axis]:
            box[axis] = bounds_box[axis]
            sources["xyz"[axis]] = "periodic (the dump's box bounds)"
            continue
        for side in (0, 1):
            face = 2 * axis + side
            if face in known:
                box[axis, side], sources[FACES[face]] = known[face]
                continue
            if side == 0:
                value = float(np.min(positions[:, axis] - radii)) - margin * d
            else:
                value = float(np.max(positions[:, axis] + radii)) + margin * d
            box[axis, side] = value
            sources[FACES[face]] = f"the grains' extent + {margin:g} d"
    return box, sources
