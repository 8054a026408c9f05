"""What a force network ensemble model is to the samplers: a cone (``cone.ForceCone``), an
interior point, an optional force cap, and a cache of derived geometry the samplers fill.

``SingleGrain`` and ``Cluster`` are models; they hold no sampling code. ``model.sample(...)`` is
``samplers.sample(model, ...)`` and ``model.method_for(m)`` is ``samplers.choose(model, m)``.
"""
from __future__ import annotations


class ForceModel:
    """Base of the force models: subclasses set ``cone``, ``interior``, ``f_max`` and
    ``setup_seconds`` (samplers add the time of the geometry they derive and cache)."""

    cone = None
    interior = None
    f_max = None
    setup_seconds = 0.0

    @property
    def cache(self) -> dict:
        """Derived geometry (rounding maps, triangulations), computed once by the samplers."""
        if "_cache" not in self.__dict__:
            self._cache = {}
        return self._cache

    @property
    def z(self) -> int:
        return self.cone.z

    @property
    def d(self) -> int:
        return self.cone.d

    @property
    def dof(self) -> int:
        """Dimension of the force cone: z - d frictionless, 3z - 6 (3D) or 2z - 3 (2D) frictional."""
        return self.cone.dof

    @property
    def t_star(self) -> float:
        return self.interior.t_star

    def sample(self, alpha, n, **options):
        """Draw ``n`` samples at angoricity 1/``alpha``: ``ensembles.forces.samplers.sample``."""
        import inspect

        from ..errors import InvalidInputError
        from .samplers import sample
        known = inspect.signature(sample).parameters
        unknown = sorted(set(options) - set(known))
        if unknown:
            raise InvalidInputError(
                f"sample() takes no argument {', '.join(map(repr, unknown))}: a sampler's own "
                "settings go in options=, e.g. options=HitAndRunOptions(direction='gaussian') "
                "(ensembles.forces.samplers.options_class(method) names the class)")
        return sample(self, alpha, n, **options)

    def method_for(self, method: str = "auto", constraints=None, n=None) -> str:
        """The sampler ``sample(alpha, n, method=method)`` runs on this model
        (``samplers.choose``; n None: the choice for any number of samples)."""
        from .samplers import choose
        return choose(self, method, constraints, n)

    def force_variables(self):
        """The model's forces as cvxpy expressions (``conditioning.ForceVariables``), made once:
        constraints on them condition ``sample(..., constraints=[...])``."""
        if "variables" not in self.cache:
            from .conditioning import ForceVariables
            self.cache["variables"] = ForceVariables(self)
        return self.cache["variables"]
