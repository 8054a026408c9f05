"""Force network ensemble (FNE) samplers: one grain now, clusters of a packing later."""
from .cluster import Cluster
from .feasibility import InteriorPoint, interior_point
from .geometry import NormalsWarning, near_degenerate_grain, random_grain, validate_normals
from .single_grain import ForceSamples, SingleGrain

__all__ = ["SingleGrain", "Cluster", "ForceSamples", "random_grain", "near_degenerate_grain",
           "validate_normals", "interior_point", "InteriorPoint", "NormalsWarning"]
