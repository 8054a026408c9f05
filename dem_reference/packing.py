"""The in-memory form of a static DEM packing: grains, grain-grain contacts, wall contacts, box."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .cell import minimum_image
from .errors import InvalidInputError


@dataclass
class Packing:
    """A packing read from LIGGGHTS output (see :func:`dem_reference.load`).

    Grain arrays are indexed by row; ``ids`` maps rows to LIGGGHTS atom ids.
    Contact arrays: ``pairs[c] = (id_i, id_j)`` (LIGGGHTS ids), ``force[c]`` is the force on grain
    ``id_i`` exerted by ``id_j`` (so ``-force[c]`` acts on ``id_j``), split into ``force_normal`` and
    ``force_tangential``; ``contact_point[c]`` is the contact point. Wall contacts: ``wall_index[w]``
    (0..5 = xlo xhi ylo yhi zlo zhi), ``wall_grain[w]`` (atom id) and ``wall_force[w]`` (force on the
    grain). ``box[a] = (lo, hi)`` is the wall position along axis a, or the period along a
    periodic axis (``periodic[a]`` True: no walls there, branch vectors by minimum image);
    ``tilt`` = (xy, xz, yz) of a triclinic periodic box (zeros: orthorhombic; see
    :mod:`dem_reference.cell`).
    ``meta`` holds provenance (pressure, LIGGGHTS version, deck parameters, time step, ...).
    """

    ids: np.ndarray
    positions: np.ndarray
    radii: np.ndarray
    pairs: np.ndarray
    force: np.ndarray
    force_normal: np.ndarray
    force_tangential: np.ndarray
    contact_point: np.ndarray
    wall_index: np.ndarray
    wall_grain: np.ndarray
    wall_force: np.ndarray
    box: np.ndarray
    meta: dict = field(default_factory=dict)
    periodic: np.ndarray = field(default_factory=lambda: np.zeros(3, bool))
    tilt: np.ndarray = field(default_factory=lambda: np.zeros(3))   # (xy, xz, yz), triclinic box

    @property
    def n_grains(self) -> int:
        return int(self.ids.shape[0])

    @property
    def n_contacts(self) -> int:
        return int(self.pairs.shape[0])

    @property
    def mu(self) -> float:
        """The DEM's friction coefficient, from the deck parameters in ``meta``; 0.5 (the decks'
        value) where the run did not record one."""
        return float(self.meta.get("parameters", {}).get("mu", 0.5))

    def rows(self, ids) -> np.ndarray:
        """Row indices of the given LIGGGHTS atom ids (integers; InvalidInputError names the ids
        that are not in the packing, instead of another grain's row)."""
        ids = np.asarray(ids)
        if ids.size and (ids.dtype.kind not in "iu" and not (
                ids.dtype.kind == "f" and np.all(np.isfinite(ids)) and np.all(ids == np.round(ids)))):
            raise InvalidInputError(f"grain ids must be integers (atom ids), got dtype {ids.dtype}"
                                    + (": for a mask use packing.ids[mask]" if ids.dtype == bool else ""))
        order = np.argsort(self.ids)
        if order.size == 0:
            if ids.size:
                raise InvalidInputError("this packing has no grains: no id is a grain id of it")
            return np.zeros(0, dtype=np.int64)
        pos = np.minimum(np.searchsorted(self.ids, ids, sorter=order), len(order) - 1)
        rows = order[pos]
        absent = self.ids[rows] != ids
        if np.any(absent):
            missing = np.unique(np.asarray(ids)[absent])
            raise InvalidInputError(f"{missing.size} id(s) are not grain ids of this packing: "
                                    f"{missing[:5].tolist()}{' ...' if missing.size > 5 else ''} "
                                    f"(ids run {int(self.ids.min())}..{int(self.ids.max())})")
        return rows

    @property
    def branch_vectors(self) -> np.ndarray:
        """Vector from the centre of grain i to the centre of grain j, per contact (M, 3); along
        periodic axes the minimum image."""
        r = self.rows(self.pairs.ravel()).reshape(-1, 2)
        b = self.positions[r[:, 1]] - self.positions[r[:, 0]]
        periodic = np.asarray(self.periodic, bool)
        if periodic.any():
            b = minimum_image(b, self.box, periodic, self.tilt)
        return b
