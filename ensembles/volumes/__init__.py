"""Volume ensemble of Aste and Di Matteo (paper section 2, Eqs. 1-5): elementary-cell samplers.

Public API:

- :func:`sample_canonical` (C, chi, v_min, n): iid exponential excess volumes of mean chi (Eq. 1).
- :func:`sample_microcanonical` (C, V_T, v_min, n): exact, uniform on the simplex sum v = V_T.
- :class:`ConstrainedSimplex`: the microcanonical cells with fixed volume per class of cells, upper
  bounds and linear equalities; exact where it can be, hit-and-run through the force sampler's
  kernel otherwise. Samples come back as :class:`CellSamples`.
- :class:`VoronoiCellModel` (k_v_of_s, chi, v_min): Voronoi cells of k_v(s) elementary cells,
  k-gamma volumes (Eq. 3); ``.sample(s, rng)``, ``.distribution(s)`` -> ``KGamma``.
- :func:`entropy` (Eq. 2) and :func:`compactivity` chi = V_T / C - v_min.

Bad input raises ``InvalidInputError``; constraint sets without interior raise
:class:`InfeasibleConstraintsError` (a subclass of it). Excess volumes are available everywhere
(``excess=True`` or ``CellSamples.excess``) for chi << v_min, where v_min + v' rounds.

Names load on first use (PEP 562): ``import ensembles.volumes`` imports no sampler.
"""
from __future__ import annotations

from dem_reference.lazy import lazy_names

#: public name -> module (relative to this package) that defines it
_LAZY = {
    "InfeasibleConstraintsError": "._checks", "PrecisionWarning": "._checks",
    "CellSamples": ".constrained", "ConstrainedSimplex": ".constrained",
    "compactivity": ".elementary", "entropy": ".elementary", "sample_canonical": ".elementary",
    "sample_microcanonical": ".elementary", "VoronoiCellModel": ".voronoi",
}

__all__ = [
    "sample_canonical", "sample_microcanonical", "ConstrainedSimplex", "CellSamples",
    "VoronoiCellModel", "entropy", "compactivity",
    "InfeasibleConstraintsError", "PrecisionWarning",
]

__getattr__, __dir__ = lazy_names(__name__, _LAZY, __all__)
