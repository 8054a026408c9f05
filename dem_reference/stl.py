"""The six square wall plates of the compression box, written as ASCII STL (no dependencies).

Plate k (0..5 = xlo xhi ylo yhi zlo zhi) lies in the plane x_a = lo or hi of axis a = k // 2 and
spans [lo - margin, hi + margin] along the two other axes, so that neighbouring plates overlap at
the edges and leave no gap while they move inwards.
"""
from __future__ import annotations

import os
from pathlib import Path

WALL_NAMES = ("xlo", "xhi", "ylo", "yhi", "zlo", "zhi")


def plate_triangles(k: int, lo: float, hi: float, margin: float):
    """Two triangles (3 vertices each) of plate ``k`` for the cube [lo, hi]^3."""
    a = k // 2
    b, c = (a + 1) % 3, (a + 2) % 3
    plane = lo if k % 2 == 0 else hi
    u0, u1 = lo - margin, hi + margin
    corners = []
    for ub, uc in ((u0, u0), (u1, u0), (u1, u1), (u0, u1)):
        p = [0.0, 0.0, 0.0]
        p[a], p[b], p[c] = plane, ub, uc
        corners.append(tuple(p))
    return [(corners[0], corners[1], corners[2]), (corners[0], corners[2], corners[3])]


def _normal(tri):
    (ax, ay, az), (bx, by, bz), (cx, cy, cz) = tri
    ux, uy, uz = bx - ax, by - ay, bz - az
    vx, vy, vz = cx - ax, cy - ay, cz - az
    n = (uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx)
    s = sum(x * x for x in n) ** 0.5
    return tuple(x / s for x in n)


def write_plates(folder, side: float, margin_frac: float = 0.02, lo: float = 0.0) -> list[Path]:
    """Write ``wall_xlo.stl`` ... ``wall_zhi.stl`` for the cube [lo, lo+side]^3 into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    hi = lo + side
    paths = []
    for k, name in enumerate(WALL_NAMES):
        lines = [f"solid wall_{name}"]
        for tri in plate_triangles(k, lo, hi, margin_frac * side):
            lines.append("  facet normal %.9e %.9e %.9e" % _normal(tri))
            lines.append("    outer loop")
            lines.extend("      vertex %.9e %.9e %.9e" % v for v in tri)
            lines.append("    endloop")
            lines.append("  endfacet")
        lines.append(f"endsolid wall_{name}")
        path = folder / f"wall_{name}.stl"
        tmp = path.with_suffix(".stl.tmp")
        tmp.write_text("\n".join(lines) + "\n")
        os.replace(tmp, path)
        paths.append(path)
    return paths
