"""k-gamma fits per class: Voronoi volumes by face number s, grain pressures by contact number z.

``fit_by_class`` fits every class with at least ``min_count`` members by each method and returns a
``ClassFits`` table; smaller classes are listed with their counts but not fitted. The shape k of
each class against the class label then gives the paper's linear laws k_v(s) and k_f(z)
(``ClassFits.line``), and the scale theta its compactivity chi (volumes) or angoricity
alpha^-1 (pressures) per class.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from dem_reference.checks import count

from ..errors import FitError, InvalidInputError
from .kgamma import KGammaFit, SmallSampleWarning
from .kgamma_fit import fit_kgamma
from .lines import linear_fit, weighted_mean


@dataclass
class ClassFits:
    """Per-class fits: ``fits[method][label]`` is a KGammaFit; ``counts[label]`` every class size."""

    counts: dict
    fits: dict = field(default_factory=dict)
    min_count: int = 0
    loc_per_unit_k: float | None = None

    def labels(self, method):
        if method not in self.fits:
            raise InvalidInputError(f"no {method!r} fits in these ClassFits (fitted: "
                                    f"{sorted(self.fits)}); refit with methods=(..., {method!r})")
        return sorted(self.fits[method])

    def column(self, method, name):
        """(labels, values, errors) of a fitted parameter ('k' or 'theta') over the fitted classes."""
        labels = self.labels(method)
        vals = np.array([getattr(self.fits[method][s], name) for s in labels])
        errs = np.array([getattr(self.fits[method][s], f"{name}_err") for s in labels])
        return np.array(labels, dtype=float), vals, errs

    def line(self, method="moments", between=None):
        """Weighted line k = a label + b through the fitted classes (a :class:`.lines.LineFit`,
        errors Birge-scaled when the classes scatter beyond their errors). ``between=(lo, hi)``:
        through the fitted classes lo <= label <= hi only, so that packings of different sizes
        (more classes pass ``min_count`` in a larger one) are compared over the same classes."""
        x, k, e = self.column(method, "k")
        if between is not None:
            try:
                lo, hi = (float(b) for b in between)
            except (TypeError, ValueError):
                raise InvalidInputError(f"between must be a pair (lo, hi) of class labels, got {between!r}") from None
            if not lo <= hi:
                raise InvalidInputError(f"between = {between!r}: lo must not exceed hi")
            keep = (x >= lo) & (x <= hi)
            if keep.sum() < 2:
                raise FitError(f"only {int(keep.sum())} fitted class(es) in {lo:g}..{hi:g} (fitted: "
                               f"{[int(v) for v in x]}); widen the range or lower min_count")
            x, k, e = x[keep], k[keep], e[keep]
        return linear_fit(x, k, e)

    def weighted_theta(self, method="moments"):
        """Inverse-variance mean of theta over the fitted classes (a :class:`.lines.WeightedMean`:
        unpacks as value, error; the error carries the classes' scatter by the Birge ratio)."""
        _, t, e = self.column(method, "theta")
        return weighted_mean(t, e)

    def as_rows(self):
        """One dict per (class, method) for CSV/JSON; unfitted classes with their count only."""
        rows = []
        for s in sorted(self.counts):
            fitted = [m for m in self.fits if s in self.fits[m]]
            if not fitted:
                rows.append({"class": int(s), "count": int(self.counts[s]), "method": None})
            for m in fitted:
                f: KGammaFit = self.fits[m][s]
                rows.append({"class": int(s), "count": int(self.counts[s]), "method": m,
                             "k": f.k, "k_err": f.k_err, "theta": f.theta, "theta_err": f.theta_err,
                             "loc": f.loc, "errors": f.errors})
        return rows


def values_and_classes(values, classes):
    """``values`` as finite floats and ``classes`` beside them, both 1D of one length (the input
    check of every per-class computation); InvalidInputError otherwise."""
    v = np.asarray(values, dtype=float)
    c = np.asarray(classes)
    if v.ndim != 1 or v.shape != c.shape:
        raise InvalidInputError(f"values and classes must be 1D of one length, got {v.shape}, {c.shape}")
    if not np.all(np.isfinite(v)):
        raise InvalidInputError("values contain NaN or inf; drop those grains first")
    return v, c


def _integer_labels(c):
    """The class labels as integers (face or contact counts); anything else is refused, so that
    labels 4.2 and 4.7 are never merged into class 4."""
    if c.dtype.kind in "iu":
        return c.astype(np.int64)
    whole = (np.isfinite(c) & (c == np.round(c))) if c.dtype.kind == "f" else np.zeros(c.shape, bool)
    if whole.all():
        return c.astype(np.int64)
    bad = c[~whole][0]
    raise InvalidInputError(f"classes must hold integer labels (face or contact counts); got "
                            f"{bad} (dtype {c.dtype}): round or bin them first")


def fit_by_class(values, classes, *, methods=("moments", "mle", "lsq"), min_count: int = 50,
                 loc=0.0, loc_per_unit_k: float | None = None) -> ClassFits:
    """Fit each class of ``values`` grouped by integer ``classes``.

    Location: ``loc`` (a number) for every class, or, for volumes, ``loc_per_unit_k`` = v_min so
    that each class's location is k v_min (Eq. 3, V_min = k_v v_min): then the moments fit solves
    k = (mean - k v_min)^2 / var self-consistently, and the MLE/LSQ fits use the moments' k for
    the location.
    """
    v, c = values_and_classes(values, classes)
    c = _integer_labels(c)
    min_count = count(min_count, "min_count", 3)
    if isinstance(methods, str):
        raise InvalidInputError(f"methods must be a sequence of method names, e.g. ({methods!r},), "
                                f"not the string {methods!r}")
    labels, counts = np.unique(c, return_counts=True)
    out = ClassFits({int(s): int(n) for s, n in zip(labels, counts)}, {m: {} for m in methods},
                    int(min_count), loc_per_unit_k)
    for s, n in zip(labels, counts):
        if n < min_count:
            continue
        x = v[c == s]
        class_loc = loc if loc_per_unit_k is None else _self_consistent_loc(x, loc_per_unit_k)
        for m in methods:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", SmallSampleWarning)
                    out.fits[m][int(s)] = fit_kgamma(x, method=m, loc=class_loc)
            except FitError as err:
                warnings.warn(f"class {s} ({n} values): {m} fit failed: {err}", RuntimeWarning)
    return out


def _self_consistent_loc(x, v_min):
    """Location k v_min with k = (mean - k v_min)^2 / var (the moments fit of Eq. 4 with V_min = k v_min)."""
    mean, var = float(np.mean(x)), float(np.var(x, ddof=1))
    # k var = (mean - k v_min)^2  ->  v_min^2 k^2 - (2 mean v_min + var) k + mean^2 = 0, smaller root
    a, b, cc = v_min ** 2, -(2 * mean * v_min + var), mean ** 2
    if a == 0:
        return 0.0
    disc = b * b - 4 * a * cc
    if disc < 0:
        raise FitError("no self-consistent location k v_min for this class")
    k = (-b - np.sqrt(disc)) / (2 * a)
    loc = k * v_min
    if loc >= x.min():
        raise FitError(f"self-consistent location {loc:.6g} is above the smallest value {x.min():.6g}")
    return loc
