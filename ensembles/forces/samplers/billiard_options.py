"""Settings of the billiard walk (``billiard.BilliardOptions``, defaults measured on the
reference packings)."""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ...errors import InvalidInputError


@dataclass(frozen=True)
class BilliardOptions:
    """Settings of the billiard walk (defaults measured on the reference packings).

    - ``length``: mean path length per step in the rounded coordinates (each contact's forces
      have unit covariance there); None: 5 sqrt(dof).
    - ``rounds``: re-roundings during burn-in (at equal intervals of its first 3/4; the last
      quarter runs with the final metric).
    - ``min_window``: a re-rounding needs at least this many paths in its window (else the metric
      stays), and the previous metric enters its covariance as this many pseudo-samples: a
      window of a slowly moving chain can be nearly flat in some contact's block (whole
      interior, 25-path windows, no shrinkage: block eigenvalue ratios 1e-6, and a path trapped
      for 200000 reflections).
    - ``max_reflection_factor``: after burn-in a path with more reflections than this many times
      the burn-in's mean (at most ``max_reflections_burn``) is refused.
    - ``max_reflections_burn``: in burn-in, a path with more reflections than this is refused,
      or (after 5 paths) than 2 x ``max_reflection_factor`` times the mean so far, if smaller (a
      trapped path would otherwise cost half an hour on a whole interior, ~10 ms a reflection).
    - ``cache_bytes``: bytes of projector columns one chain keeps: m x w doubles per contact,
      m^2 doubles for all (0.66 GB at 1184 grains, ~5 GB for a packing's whole interior);
      contacts beyond the cap have their columns recomputed at every reflection. None: a
      quarter of the machine's physical memory (2 GiB where that is unknown).
    - ``admit_after``: with a cache too small for every contact, a contact gets a slot at its
      ``admit_after``-th reflection under the metric (before that it reflects with one
      projection), so the slots go to the contacts hit most: reflections are concentrated (on
      1184 grains the most-hit 18% of the contacts take 60% of them, 41% take 90%), and on the
      8780-grain interior of the old P55.5_N20000 (mechanisms/P55.5_N20000_overlap), whose cache holds 18% of its contacts, first-come
      slots served only 39%.
    - ``restore_above``: a kept point whose residual |A x| / (|A| |x|) exceeds this is projected
      back onto the slice.
    - ``huge_pages``: the cache in memory advised for transparent huge pages (``billiard_cache.huge_empty``).
    - ``workers``: chains run at a time, each in its own process (``chains.run_chains``; each
      keeps its own cache, so the memory is ``workers`` times one chain's), or with
      ``share_metric`` in threads of this process; 1: one after the other in this process. The
      samples are the same either way.
    - ``share_metric``: the chains adapt one metric from their pooled burn-in windows and share
      its projector and column cache (``billiard_group``): one fill per metric for all chains
      and one cache in memory. Needs ``prefill``; a cache too small for every contact holds
      those hit most in the pooled burn-in windows (``admit_after`` does not apply). Another
      sampler than the default (pooled adaptation): the samples differ from ``False``'s.
    - ``prefill``: when the cache holds every contact, fill all their columns as soon as a
      metric is set, ``fill_batch`` contacts per block solve, instead of one contact at its
      first reflection (a block solve costs less per column; on a whole interior nearly every
      contact is hit under each metric).
    - ``cache_dtype``: "float64" or "float32" for the cached columns S P E_j (P_jj stays
      float64). float32 halves the cache's memory and the bytes a reflection reads; the
      reflected direction then leaves the slice's tangent space by ~1e-7 per reflection, and
      the end point of each path is projected back (``restore_above``); the law tests pass
      with either.
    """

    length: float | None = None
    rounds: int = 3
    min_window: int = 10
    max_reflection_factor: float = 10
    max_reflections_burn: int = 200_000
    cache_bytes: int | None = None
    admit_after: int = 2
    restore_above: float = 1e-11
    huge_pages: bool = True
    workers: int = 1
    prefill: bool = True
    fill_batch: int = 32
    cache_dtype: str = "float64"
    share_metric: bool = False

    def __post_init__(self):
        if self.length is not None and not (np.isfinite(self.length) and self.length > 0):
            raise InvalidInputError(f"the billiard's path length must be finite and > 0, got "
                                    f"{self.length!r}")
        if self.cache_bytes is not None and not self.cache_bytes >= 0:
            raise InvalidInputError(f"cache_bytes must be >= 0 (or None), got {self.cache_bytes!r}")
        if self.cache_dtype not in ("float64", "float32"):
            raise InvalidInputError(f"cache_dtype must be 'float64' or 'float32', got "
                                    f"{self.cache_dtype!r}")
        if not isinstance(self.share_metric, bool):
            raise InvalidInputError(f"share_metric must be True or False, got {self.share_metric!r}")
        for name in ("rounds", "min_window", "max_reflections_burn", "admit_after", "workers",
                     "fill_batch"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < (0 if name == "rounds" else 1):
                raise InvalidInputError(f"{name} must be a positive integer, got {v!r}")

    def cache_slots(self, cone) -> int:
        """Contacts whose projector columns (m x w numbers of ``cache_dtype`` each, w = d, or 1
        with mu = 0) fit the cache; ``cone.z`` when all do."""
        width = cone.d if cone.frictional else 1
        per_contact = np.dtype(self.cache_dtype).itemsize * cone.m * width
        return int(min(cone.z, self.cache_limit() // per_contact))

    def cache_limit(self) -> int:
        """The column cache's size in bytes: ``cache_bytes``, or a quarter of physical memory."""
        if self.cache_bytes is not None:
            return int(self.cache_bytes)
        try:
            return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 4
        except (AttributeError, ValueError, OSError):
            return 2 * 1024 ** 3
