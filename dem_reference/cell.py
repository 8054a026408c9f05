"""The simulation cell: the one home of periodic images, orthorhombic or triclinic.

A cell is ``box`` (3, 2) = (lo, hi) per axis, ``periodic`` (3,) and, for a triclinic (tilted)
box, ``tilt`` = (xy, xz, yz) in LAMMPS' convention: the edge vectors are a = (lx, 0, 0),
b = (xy, ly, 0), c = (xz, yz, lz) from the origin (xlo, ylo, zlo), with l = hi - lo. A point's
fractional coordinates s solve x = lo + H s with H = [a b c]; an image is a shift by H n with n
an integer vector that is zero along non-periodic axes. ``tilt`` None or zeros: the orthorhombic
box, where every function here reduces to the per-axis formulas it replaces (bitwise).
A tilt needs the axes it couples to be periodic (LAMMPS' own rule): xy needs y, xz and yz z.
"""
from __future__ import annotations

import numpy as np

from .errors import InvalidInputError


def _tilted(tilt) -> bool:
    return tilt is not None and bool(np.any(np.asarray(tilt, float) != 0.0))


def lattice(box, tilt=None) -> np.ndarray:
    """H (3, 3): the cell's edge vectors a, b, c as columns."""
    box = np.asarray(box, float)
    xy, xz, yz = (0.0, 0.0, 0.0) if tilt is None else (float(v) for v in tilt)
    lx, ly, lz = box[:, 1] - box[:, 0]
    return np.array([[lx, xy, xz], [0.0, ly, yz], [0.0, 0.0, lz]])


def check_tilt(tilt, periodic) -> None:
    """Refuse a tilt along an axis that is not periodic (LAMMPS' rule for triclinic boxes)."""
    if not _tilted(tilt):
        return
    xy, xz, yz = np.asarray(tilt, float)
    periodic = np.asarray(periodic, bool)
    if (xy != 0 and not periodic[1]) or ((xz != 0 or yz != 0) and not periodic[2]):
        raise InvalidInputError(f"tilt (xy, xz, yz) = {list(map(float, tilt))} with periodic "
                                f"{periodic.tolist()}: a tilt needs the axis it shears across "
                                "to be periodic (xy: y; xz, yz: z)")


def fractional(positions, box, tilt=None) -> np.ndarray:
    """Fractional coordinates s (n, 3) of positions: x = lo + H s."""
    box = np.asarray(box, float)
    d = np.asarray(positions, float) - box[:, 0]
    if not _tilted(tilt):
        return d / (box[:, 1] - box[:, 0])
    return np.linalg.solve(lattice(box, tilt), d.T).T


def cartesian(s, box, tilt=None) -> np.ndarray:
    """Positions lo + H s of fractional coordinates s (n, 3)."""
    box = np.asarray(box, float)
    s = np.asarray(s, float)
    if not _tilted(tilt):
        return box[:, 0] + s * (box[:, 1] - box[:, 0])
    return box[:, 0] + s @ lattice(box, tilt).T


def wrap(positions, box, periodic, tilt=None) -> np.ndarray:
    """Positions moved by whole cell vectors into the cell along the periodic axes."""
    box = np.asarray(box, float)
    out = np.array(positions, float)
    periodic = np.asarray(periodic, bool)
    if not _tilted(tilt):
        for a in np.flatnonzero(periodic):
            lo, length = box[a, 0], box[a, 1] - box[a, 0]
            out[:, a] = lo + np.mod(out[:, a] - lo, length)
        return out
    check_tilt(tilt, periodic)
    s = fractional(out, box, tilt)
    s[:, periodic] = np.mod(s[:, periodic], 1.0)
    return cartesian(s, box, tilt)


def minimum_image(vectors, box, periodic, tilt=None) -> np.ndarray:
    """Vectors shifted by whole cell vectors to their shortest image along the periodic axes
    (triclinic: rounding the fractional components, exact for vectors shorter than half the
    cell's smallest width when the tilt is small, as in the static packings here)."""
    box = np.asarray(box, float)
    out = np.array(vectors, float)
    periodic = np.asarray(periodic, bool)
    if not _tilted(tilt):
        for a in np.flatnonzero(periodic):
            length = box[a, 1] - box[a, 0]
            out[:, a] -= length * np.round(out[:, a] / length)
        return out
    check_tilt(tilt, periodic)
    h = lattice(box, tilt)
    s = np.linalg.solve(h, out.T).T
    s[:, periodic] -= np.round(s[:, periodic])
    return s @ h.T


def volume(box) -> float:
    """The cell's volume lx ly lz (a tilt does not change it)."""
    box = np.asarray(box, float)
    return float(np.prod(box[:, 1] - box[:, 0]))
