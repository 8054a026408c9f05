"""Canonical force network ensemble of one grain: density exp(-alpha p) on its force cone.

A model (``model.ForceModel``): the grain's cone and interior point; ``grain.sample(...)`` runs
one of the samplers of ``samplers`` (exact, factorised, rounded, plain).
"""
from __future__ import annotations

import time

from .cone import build_cone
from .feasibility import slice_interior_point
from .geometry import friction_coefficient, validate_normals
from .model import ForceModel
from .samples import ForceSamples
from .samplers import _positive

__all__ = ["SingleGrain", "ForceSamples"]


class SingleGrain(ForceModel):
    """One grain with contact normals ``normals`` (z, d), friction ``mu`` and optional cap ``f_max``.

    Construction validates the normals (see ``geometry.validate_normals``: non-unit normals are
    normalised with a warning), builds the cone and finds an interior point; a contact set that
    cannot hold the grain raises ``InfeasibleContactsError`` (with its t*).
    """

    def __init__(self, normals, mu: float = 0.0, f_max: float | None = None):
        t0 = time.perf_counter()
        self.normals = validate_normals(normals)
        self.mu = mu = friction_coefficient(mu)
        self.f_max = None if f_max is None else _positive("f_max", f_max)
        self.cone = build_cone(self.normals, mu)
        self.interior = slice_interior_point(self.cone)
        self.setup_seconds = time.perf_counter() - t0

    def __repr__(self):
        cap = "" if self.f_max is None else f", f_max={self.f_max:g}"
        return f"SingleGrain(z={self.z}, d={self.d}, mu={self.mu:g}{cap}, dof={self.dof})"
