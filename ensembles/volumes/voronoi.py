"""Voronoi cells made of elementary cells: the k-gamma law of their volumes (paper Eq. 3).

A Voronoi cell with s faces is made of k_v(s) elementary cells, so in the canonical ensemble its
volume is V = k_v v_min + (sum of k_v iid exponentials of mean chi), a k-gamma law with shape k_v,
scale chi and location V_min = k_v v_min. A real (non-integer) k_v is the continuous extension:
a Gamma(k_v, chi) draw. In the microcanonical ensemble the cells of one configuration share the
fixed total excess volume K chi (K = sum of their k_v): exactly a Dirichlet(k_1..k_N) split.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from ..errors import InvalidInputError
from ..stats import KGamma
from . import _checks as ck
from .elementary import flat_dirichlet

__all__ = ["VoronoiCellModel"]

METHODS = ("auto", "cells", "gamma")
ENSEMBLES = ("canonical", "microcanonical")


#: Most elementary cells method 'cells' draws in one call ('auto' draws the Gamma / Dirichlet law
#: directly beyond: a k_v of 1e13 asked for 1e13 numbers at once).
MAX_CELLS = 10_000_000


class VoronoiCellModel:
    """Voronoi-cell volumes by face count: ``VoronoiCellModel(k_v_of_s, chi, v_min)``.

    ``k_v_of_s``: a callable s -> k_v (called on each distinct face count, e.g.
    ``lambda s: 2.9 * s - 19``) or a mapping {s: k_v}. Every k_v used must be finite and > 0;
    a face count missing from the mapping, or with k_v <= 0, raises InvalidInputError naming it.
    """

    def __init__(self, k_v_of_s, chi, v_min):
        if not (callable(k_v_of_s) or isinstance(k_v_of_s, Mapping)):
            raise InvalidInputError("k_v_of_s must be a callable s -> k_v or a dict {s: k_v}, got "
                                    f"{type(k_v_of_s).__name__}")
        if isinstance(k_v_of_s, Mapping):
            table = {}
            for s, k in k_v_of_s.items():
                s_int = ck.integer_array(s, "face count s (dict key)")
                if s_int.ndim != 0:
                    raise InvalidInputError(f"dict keys must be single face counts, got {s!r}")
                table[int(s_int)] = self._check_k(k, int(s_int))
            self._table = table
            self._fun: Callable | None = None
        else:
            self._table, self._fun = None, k_v_of_s
        self.chi = ck.positive(chi, "chi (compactivity)", "; chi is the mean free volume per elementary cell")
        self.v_min = ck.v_min_ok(v_min)

    def __repr__(self):
        src = f"{len(self._table)} face classes" if self._table is not None else "callable"
        return f"VoronoiCellModel({src}, chi={self.chi!r}, v_min={self.v_min!r})"

    @staticmethod
    def _check_k(k, s):
        try:
            k = float(np.asarray(k, dtype=float))
        except (TypeError, ValueError):
            raise InvalidInputError(f"k_v({s}) must be a real number, got {k!r}") from None
        if not np.isfinite(k) or k <= 0:
            raise InvalidInputError(f"k_v({s}) = {k}: the number of elementary cells per Voronoi cell "
                                    "must be finite and > 0; restrict the face counts to those where "
                                    "k_v(s) > 0")
        return k

    def _k_of(self, s):
        if self._table is not None:
            if s not in self._table:
                raise InvalidInputError(f"face count s = {s} has no k_v in the dict (known: "
                                        f"{sorted(self._table)}); add it or drop those cells")
            return self._table[s]
        try:
            value = self._fun(s)
        except Exception as exc:  # the user's callable failed: say where
            raise InvalidInputError(f"k_v_of_s({s}) raised {type(exc).__name__}: {exc}") from exc
        return self._check_k(value, s)

    def _classes(self, s):
        s = ck.integer_array(s, "s (face counts)")
        uniq, inverse = np.unique(s, return_inverse=True)
        ks = np.array([self._k_of(int(v)) for v in uniq])
        return s, uniq, inverse.reshape(s.shape), ks

    def k_v(self, s):
        """Elementary cells per Voronoi cell for face count(s) ``s`` (float, or array like s)."""
        s, _, inverse, ks = self._classes(s)
        out = ks[inverse]
        return float(out) if out.ndim == 0 else out

    def distribution(self, s) -> KGamma:
        """Canonical law of the volume of a cell with ``s`` faces: KGamma(k_v, chi, k_v v_min)."""
        s_arr = ck.integer_array(s, "s (face count)")
        if s_arr.ndim != 0:
            raise InvalidInputError(f"distribution() takes one face count, got shape {s_arr.shape}")
        k = self._k_of(int(s_arr))
        return KGamma(k, self.chi, k * self.v_min)

    def sample(self, s, rng=None, *, n=None, ensemble="canonical", method="auto", excess=False):
        """Volumes of Voronoi cells with face counts ``s`` (any shape): shape s.shape, or (n,) + s.shape.

        A single face count gives a float (n=None).

        ``ensemble='canonical'``: cells independent, each k-gamma (``distribution``).
        ``'microcanonical'``: the cells of ``s`` form one system whose total excess volume is fixed
        at K chi (K = sum of their k_v), i.e. total volume K (v_min + chi); n configurations.
        ``method``: 'cells' sums k_v elementary cells explicitly (integer k_v only), 'gamma' draws
        the Gamma (canonical) or Dirichlet (microcanonical) law directly; 'auto' uses 'cells' when
        every k_v is an integer and at most ``MAX_CELLS`` cells are drawn. ``excess=True`` returns
        V - k_v v_min (exact even when chi << v_min).
        """
        if ensemble not in ENSEMBLES:
            raise InvalidInputError(f"ensemble must be one of {ENSEMBLES}, got {ensemble!r}")
        if method not in METHODS:
            raise InvalidInputError(f"method must be one of {METHODS}, got {method!r}")
        reps = 1 if n is None else ck.count(n, "n (number of configurations)")
        s, uniq, inverse, ks = self._classes(s)
        flat = inverse.ravel()
        integral = bool(np.all(ks == np.round(ks)))
        if method == "cells" and not integral:
            bad = uniq[np.flatnonzero(ks != np.round(ks))[0]]
            raise InvalidInputError(f"method='cells' needs integer k_v; k_v({bad}) = {self._k_of(int(bad))}"
                                    " is not: use method='gamma' (or 'auto')")
        cells = float(reps) * float(np.sum(ks[flat]))      # elementary cells 'cells' would draw
        if method == "cells" and cells > MAX_CELLS:
            raise InvalidInputError(f"method='cells' would draw {cells:.3g} elementary cells (more than "
                                    f"{MAX_CELLS:.0e}): use method='gamma' (the same law) or 'auto'")
        use_cells = method == "cells" or (method == "auto" and integral and cells <= MAX_CELLS)
        gen = ck.make_rng(rng)
        if flat.size == 0:
            out = np.empty((reps, 0))
        elif ensemble == "canonical":
            out = self._canonical(gen, reps, flat, ks, use_cells)
        else:
            out = self._microcanonical(gen, reps, flat, ks, use_cells)
        if not excess:
            out += ks[flat] * self.v_min
        out = out.reshape((reps,) + s.shape)
        if n is None:
            return float(out[0]) if s.ndim == 0 else out[0]
        return out

    def _canonical(self, gen, reps, flat, ks, use_cells):
        out = np.empty((reps, flat.size))
        for c, k in enumerate(ks):
            idx = np.flatnonzero(flat == c)
            if use_cells:
                out[:, idx] = gen.standard_exponential((reps, idx.size, int(k))).sum(axis=2)
            else:
                out[:, idx] = gen.standard_gamma(k, (reps, idx.size))
        out *= self.chi
        return out

    def _microcanonical(self, gen, reps, flat, ks, use_cells):
        k_cells = ks[flat]
        total = k_cells.sum() * self.chi
        if use_cells:
            counts = k_cells.astype(np.int64)
            starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
            out = np.add.reduceat(flat_dirichlet(gen, reps, int(counts.sum())), starts, axis=1)
        else:
            g = gen.standard_gamma(np.broadcast_to(k_cells, (reps, k_cells.size)))
            out = g / g.sum(axis=1, keepdims=True)
        out *= total
        return out
