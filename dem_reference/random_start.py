"""A random start of non-overlapping equal spheres in a periodic cube, as a LAMMPS data file.

LAMMPS' ``create_atoms random`` of the Debian build (29 Sep 2021) has no overlap check and
LIGGGHTS' ``fix insert/pack`` does not exist there, so the LAMMPS deck
(``decks/compress_periodic_tilt_lammps.in``) reads its stage-1 state from a file written here:
random sequential addition (uniform trial centres, a trial kept if it lies at least
``gap`` x 2 r from every kept centre's nearest periodic image), the same law as a LIGGGHTS
insertion with ``overlapcheck yes`` at the same packing fraction (0.2: far below the
addition's jamming limit, ~0.38, so it finishes in a few trials per grain).

    python -m dem_reference.random_start N SIDE RADIUS SEED DENSITY OUT
"""
from __future__ import annotations

import argparse
import math
import os
import tempfile

import numpy as np

from .errors import InvalidInputError

#: Kept centres are at least GAP x 2 r apart (a clean start: no contact at step 0).
GAP = 1.01
#: Packing fraction above which the addition is refused (its jamming limit is ~0.38).
PHI_MAX = 0.3


def random_spheres(n: int, side: float, radius: float, seed: int, max_trials: int = 1000):
    """Centres (n, 3) of n spheres of ``radius`` in the periodic cube [0, side)^3, none closer
    than GAP x 2 radius to another's nearest image, by random sequential addition."""
    if n < 1 or side <= 0 or radius <= 0:
        raise InvalidInputError(f"random_spheres needs n >= 1, side > 0, radius > 0; got {n}, {side}, {radius}")
    phi = n * 4.0 / 3.0 * math.pi * radius**3 / side**3
    if phi > PHI_MAX:
        raise InvalidInputError(f"packing fraction {phi:.3f} is above {PHI_MAX}: random addition would "
                            "stall; start dilute (phi_insert 0.2) and grow the grains")
    dmin = GAP * 2.0 * radius
    cells = max(1, int(side // dmin))
    if cells < 3:                       # a 3x3x3 neighbourhood must not wrap onto itself
        raise InvalidInputError(f"the box (side {side}) is under 3 contact distances: too small")
    width = side / cells
    grid: dict = {}
    out = np.empty((n, 3))
    rng = np.random.default_rng(seed)
    kept = 0
    trials = 0
    while kept < n:
        trials += 1
        if trials > max_trials * n:
            raise InvalidInputError(f"random addition placed {kept} of {n} grains in {trials - 1} trials")
        p = rng.random(3) * side
        c = (p // width).astype(int) % cells
        if _clear(p, c, grid, out, cells, side, dmin):
            out[kept] = p
            grid.setdefault(tuple(c), []).append(kept)
            kept += 1
    return out


def _clear(p, c, grid, centres, cells, side, dmin):
    """No kept centre of the 27 cells around c within dmin of p (minimum image)."""
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            for dz in (-1, 0, 1):
                members = grid.get(((c[0] + dx) % cells, (c[1] + dy) % cells, (c[2] + dz) % cells))
                if not members:
                    continue
                d = centres[members] - p
                d -= side * np.round(d / side)
                if (d * d).sum(axis=1).min() < dmin * dmin:
                    return False
    return True


def write_data(path, centres: np.ndarray, side: float, radius: float, density: float,
               triclinic: bool = True, note: str = "") -> None:
    """A LAMMPS data file (atom_style sphere: id type diameter density x y z), written
    atomically; ``triclinic`` adds zero tilt factors so the box can tilt later."""
    lines = [f"dem_reference.random_start {note}".rstrip(), "", f"{len(centres)} atoms", "1 atom types", ""]
    lines += [f"0 {side!r} {a}lo {a}hi" for a in "xyz"]
    if triclinic:
        lines.append("0 0 0 xy xz yz")
    lines += ["", "Atoms # sphere", ""]
    lines += [f"{i} 1 {2 * radius!r} {density!r} {float(x)!r} {float(y)!r} {float(z)!r}"
              for i, (x, y, z) in enumerate(centres, 1)]
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".start-")
    with os.fdopen(fd, "w") as f:
        f.write("\n".join(lines) + "\n")
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("n", type=int)
    ap.add_argument("side", type=float)
    ap.add_argument("radius", type=float)
    ap.add_argument("seed", type=int)
    ap.add_argument("density", type=float)
    ap.add_argument("out")
    a = ap.parse_args(argv)
    centres = random_spheres(a.n, a.side, a.radius, a.seed)
    write_data(a.out, centres, a.side, a.radius, a.density, note=f"N={a.n} seed={a.seed}")


if __name__ == "__main__":
    main()
