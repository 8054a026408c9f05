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
    #: the sampler's own diagnostics (stuck_fraction, per-chain records), also listed in ``ess``
    diagnostics: dict = field(default_factory=dict)
    grain_pressure: np.ndarray | None = None   # (n, grains) per-grain pressures (clusters only)
    point_slice: bool = False          # the slice {p = 1} is one point: every f_j / p is determined
    _ess: dict | None = field(default=None, init=False, repr=False)

    @property
    def ess(self) -> dict:
        """ESS of p, of u = f_1/p and the smallest over the f_j/p (``summary_ess``), with
        ``diagnostics``. Computed on first access and kept: a caller that only wants the
        draws does not pay for z + 1 autocorrelation analyses of long series."""
        if self._ess is None:
            self._ess = {**summary_ess(self, point_slice=self.point_slice), **self.diagnostics}
        return self._ess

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
    samples.point_slice = model.dof == 1 and not cone.affine
    samples.diagnostics["stuck_fraction"] = stuck / max(steps if attempts is None else attempts, 1)
    return samples


#: A chain whose spread is at most this, relative to its size, is constant: round-off, not
#: motion (a factorised chain stuck on its slice stores p u with u fixed, and f_j / p then
#: varies by ~1e-16; dof 1 gives f_j / p = (p u_j) / sum(p u) likewise).
CONSTANT_RTOL = 1e-12


def _constant(v) -> bool:
    lo, hi = float(v.min()), float(v.max())
    return hi - lo <= CONSTANT_RTOL * max(abs(lo), abs(hi), 1e-300)


def series_ess(values: np.ndarray, determined: bool = False) -> float:
    """Multi-chain ESS of per-chain values (chains, n).

    A constant chain (to CONSTANT_RTOL) has no ESS estimate. Where the model says the value is
    determined (``determined``: a one-point slice, where the constant is the law itself), a
    constant series counts as n exact draws. Otherwise a chain that never changed is stuck:
    ESS 0 (no effective draw: every MCSE from it is infinite and any ESS threshold fails; 0
    rather than NaN keeps min() over series meaningful), not n as the catch-all used to report.
    Fewer than 4 draws per chain: no estimate either, 0.
    """
    v = np.atleast_2d(np.asarray(values, float))
    if determined and _constant(v):
        return float(v.size)
    if any(_constant(chain) for chain in v):
        return 0.0
    try:
        return float(_ess(v))
    except InvalidInputError:      # too short (fewer than 4 draws per chain): no estimate
        return 0.0


def summary_ess(s: ForceSamples, point_slice: bool = False) -> dict:
    """ESS of p, of u = f_1/p, and the smallest over all f_j/p (multi-chain estimator).

    ``point_slice``: the slice {p = 1} is one point (free boundaries, dof 1), so every f_j/p is
    determined and reports n; otherwise a stuck series reports 0 (``series_ess``)."""
    ratios = np.empty(s.normal.shape[::-1])          # (z, n): each contact's series contiguous
    np.divide(s.normal.T, s.pressure, out=ratios)

    def one(v, determined=False):
        return series_ess(s.per_chain(v), determined)
    per_contact = [one(row, point_slice) for row in ratios]
    return {"pressure": one(s.pressure), "f1_over_p": per_contact[0], "min_f_over_p": min(per_contact)}
