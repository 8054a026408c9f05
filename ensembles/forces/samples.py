"""Samples of a force network ensemble, as every sampler returns them."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InvalidInputError
from ..stats.mcmc import ess as _ess


@dataclass
class ForceSamples:
    """Samples of contact forces (rows = samples, chains concatenated in order).

    For a cluster, ``pressure`` is the total sum_i p_i over its grains (internal contacts count
    twice) and ``grain_pressure`` holds each grain's p_i.
    """

    normal: np.ndarray                 # (n, z) normal force magnitudes f_j
    tangential: np.ndarray | None      # (n, z, d) tangential force vectors t_j, None if mu = 0
    pressure: np.ndarray               # (n,) p = sum_j f_j
    chains: int
    seconds: float                     # sampling wall time (set-up excluded, see setup_seconds)
    setup_seconds: float
    method: str
    alpha: float
    dof: int
    thin: int
    steps: int                         # steps taken (hit-and-run moves, reflections, integrator steps)
    seed: int | None
    ess: dict = field(default_factory=dict)
    grain_pressure: np.ndarray | None = None   # (n, grains) per-grain pressures (clusters only)

    @property
    def n(self) -> int:
        return self.pressure.shape[0]

    @property
    def ratios(self) -> np.ndarray:
        """Slice coordinates f_j / p, shape (n, z)."""
        return self.normal / self.pressure[:, None]

    def per_chain(self, values: np.ndarray) -> np.ndarray:
        """Reshape per-sample values (n, ...) to (chains, n / chains, ...)."""
        return values.reshape((self.chains, -1) + values.shape[1:])


def package(model, x, chains, seconds, setup, method, alpha, thin, steps, seed, stuck=0,
            attempts=None) -> ForceSamples:
    """ForceSamples of ``model`` from stored points x (n, m) in force units; ``stuck`` of
    ``attempts`` moves (default: ``steps``) did not move. Clusters add per-grain pressures."""
    cone = model.cone
    f, t = cone.split(x)
    samples = ForceSamples(f.copy(), t, x[:, :cone.z] @ cone.c[:cone.z], chains, seconds, setup,
                           method, alpha, model.dof, thin, steps, seed)
    grain_pressure = getattr(model, "grain_pressures", None)
    if grain_pressure is not None:
        samples.grain_pressure = grain_pressure(samples.normal)
    samples.ess = summary_ess(samples)
    samples.ess["stuck_fraction"] = stuck / max(steps if attempts is None else attempts, 1)
    return samples


def summary_ess(s: ForceSamples) -> dict:
    """ESS of p, of u = f_1/p, and the smallest over all f_j/p (multi-chain estimator)."""
    def one(v):
        try:
            return float(_ess(s.per_chain(v)))
        except InvalidInputError:      # a constant: determined exactly (e.g. a one-point slice)
            return float(v.shape[0])
    ratios = s.ratios
    out = {"pressure": one(s.pressure), "f1_over_p": one(ratios[:, 0])}
    out["min_f_over_p"] = min(one(ratios[:, j]) for j in range(ratios.shape[1]))
    return out
