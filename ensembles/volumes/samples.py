"""Container of elementary-cell samples and its ESS summary."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InvalidInputError
from ..stats.mcmc import ess as _ess

__all__ = ["CellSamples", "summarise_ess"]

#: ESS is summarised over at most this many cells (evenly spaced) to bound its cost.
ESS_CELLS = 64


@dataclass
class CellSamples:
    """Samples of C elementary-cell volumes (rows = samples, chains concatenated in order)."""

    excess: np.ndarray          # (n, C) excess volumes v_i - v_min
    v_min: float
    method: str
    chains: int
    thin: int
    steps: int                  # hit-and-run steps, pilot and burn-in included (0 when exact)
    seconds: float
    seed: int | None
    ess: dict = field(default_factory=dict)

    @property
    def volumes(self) -> np.ndarray:
        """(n, C) cell volumes v_min + excess (use ``excess`` when chi << v_min)."""
        return self.excess + self.v_min

    @property
    def n(self) -> int:
        return self.excess.shape[0]

    def per_chain(self, values: np.ndarray) -> np.ndarray:
        """Reshape per-sample values (n, ...) to (chains, n / chains, ...)."""
        values = np.asarray(values)
        return values.reshape((self.chains, -1) + values.shape[1:])


def summarise_ess(s: CellSamples) -> dict:
    """Smallest multi-chain ESS over (up to ESS_CELLS evenly spaced) cells.

    A cell constant in every chain at one value is fixed by the constraints (a class of one
    cell, or a one-point set: no step taken) when the run moved at all or took no step: it
    counts as n exact draws. Any other constant chain is stuck: ESS 0, not n."""
    cells = np.unique(np.linspace(0, s.excess.shape[1] - 1, min(ESS_CELLS, s.excess.shape[1])).astype(int))
    moved = s.steps == 0 or bool(np.any(np.ptp(s.excess, axis=0) > 0))
    values = []
    for i in cells:
        v = s.per_chain(s.excess[:, i])
        if moved and np.ptp(v) == 0:                   # fixed by the constraints
            values.append(float(s.n))
        elif np.any(np.ptp(v, axis=1) == 0):           # a chain that never moved
            values.append(0.0)
        else:
            try:
                values.append(float(_ess(v)))
            except InvalidInputError:                  # too short for an estimate
                values.append(0.0)
    return {"min_cell": min(values) if values else math.nan}
