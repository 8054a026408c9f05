"""A periodic simple cubic lattice packing (the DEM analysis tests' exact case), optionally
sheared in xy inside its tilted cell."""
from __future__ import annotations

import numpy as np

from dem_reference import cell
from dem_reference.packing import Packing

PER = np.array([True, True, True])


def cubic_lattice(n=8, a=1e-2, f=2e-3, gamma=0.0, overlap=1e-3, shift=0.3):
    """(packing, shear): n^3 grains of radius a/2 (1 + overlap) at spacing a, centres at
    fractional (i + 0.5 + shift) / n of the periodic box [0, n a)^3, wrapped; sheared by gamma in
    xy (x += gamma y, tilt xy = gamma n a; gamma = 0: an orthorhombic box without tilt). Every
    bond carries a normal force f along it; the target pressure is f / a^2 (the lattice's
    stress when unsheared)."""
    idx = np.array(np.meshgrid(*[np.arange(n)] * 3, indexing="ij")).reshape(3, -1).T
    box = np.array([[0.0, n * a]] * 3)
    tilt = np.array([gamma * n * a, 0.0, 0.0]) if gamma else None
    pos = cell.wrap(cell.cartesian((idx + 0.5 + shift) / n, box, tilt), box, PER, tilt)
    shear = np.array([[1.0, gamma, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    ids = np.arange(1, n ** 3 + 1)
    lin = lambda v: np.ravel_multi_index(tuple(np.mod(v, n).T), (n, n, n))   # noqa: E731
    pairs, force = [], []
    for axis in range(3):
        step = np.zeros(3, int)
        step[axis] = 1
        pairs.append(np.column_stack([ids, ids[lin(idx + step)]]))
        bond = shear @ (step * a)
        # the force on i (at -bond from its partner): pushed away from it
        force.append(np.tile(-f * bond / np.linalg.norm(bond), (len(ids), 1)))
    pairs, force = np.concatenate(pairs), np.concatenate(force)
    zero = np.zeros_like(force)
    packing = Packing(ids=ids, positions=pos, radii=np.full(len(ids), 0.5 * a * (1 + overlap)),
                      pairs=pairs, force=force, force_normal=force.copy(), force_tangential=zero,
                      contact_point=zero.copy(), wall_index=np.zeros(0, np.int64),
                      wall_grain=np.zeros(0, np.int64), wall_force=np.zeros((0, 3)), box=box,
                      meta={"pressure": f / a ** 2}, periodic=PER.copy(), tilt=tilt)
    return packing, shear
