"""Weighted straight lines and weighted means whose errors carry the scatter of their points.

``linear_fit`` is the one line fit (the weighted lines through per-class fit parameters,
``ClassFits.line``: k_v(s), k_f(z); the s-z link of ``ensembles.joint``; Fig. 4 with errors in x
and y by effective variance) and ``weighted_mean`` the one inverse-variance mean (theta over
classes, Eq. 5's A, S/N across pressures). Both report chi^2 and its degrees of freedom and, when
chi^2/dof > 1 (the points scatter more than their errors say), multiply the weights' error by the
Birge ratio sqrt(chi^2/dof) (``birge_ratio``): the reported error is then the one the scatter of
the points supports, never smaller than the weights' own.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import FitError, InvalidInputError

__all__ = ["LineFit", "WeightedMean", "birge_ratio", "linear_fit", "weighted_mean"]


def birge_ratio(chi2, dof) -> float:
    """max(1, sqrt(chi^2 / dof)): the factor applied to a weighted fit's error; 1 when dof <= 0
    (a fit through as many points as parameters cannot judge its scatter) or chi2 is None."""
    if chi2 is None or dof is None or dof <= 0:
        return 1.0
    return float(max(1.0, np.sqrt(chi2 / dof)))


@dataclass(frozen=True)
class LineFit:
    """y = slope x + intercept, with the 2x2 covariance of (slope, intercept).

    Weighted fits: ``chi2`` and ``dof`` (n - 2) of the points about the line, and ``birge`` the
    factor already applied to the errors (``cov`` is the weights' covariance times birge^2)."""

    slope: float
    intercept: float
    cov: np.ndarray
    n: int
    weighted: bool
    chi2: float | None = None
    dof: int | None = None
    birge: float = 1.0

    @property
    def slope_err(self) -> float:
        return float(np.sqrt(self.cov[0, 0]))

    @property
    def intercept_err(self) -> float:
        return float(np.sqrt(self.cov[1, 1]))

    def __call__(self, x):
        return self.slope * np.asarray(x, dtype=float) + self.intercept

    def as_dict(self) -> dict:
        return {"slope": self.slope, "slope_err": self.slope_err, "intercept": self.intercept,
                "intercept_err": self.intercept_err, "n": self.n, "weighted": self.weighted,
                "chi2": self.chi2, "dof": self.dof, "birge": self.birge}


@dataclass(frozen=True)
class WeightedMean:
    """Inverse-variance mean with its error (the weights' error times ``birge``), chi^2 of the
    values about it and dof = n - 1. Unpacks as ``value, err = weighted_mean(...)``."""

    value: float
    err: float
    chi2: float
    dof: int
    birge: float

    def __iter__(self):
        return iter((self.value, self.err))

    def as_dict(self) -> dict:
        return {"value": self.value, "err": self.err, "chi2": self.chi2, "dof": self.dof,
                "birge": self.birge}


def _checked(name, a, shape=None, positive=False):
    a = np.asarray(a, dtype=float)
    if a.ndim != 1 or (shape is not None and a.shape != shape):
        raise InvalidInputError(f"{name} must be a 1D array{'' if shape is None else f' of shape {shape}'}, "
                                f"got shape {a.shape}")
    if not np.all(np.isfinite(a)) or (positive and np.any(a <= 0)):
        raise InvalidInputError(f"{name} must be finite{' and > 0' if positive else ''}; "
                                "drop or fix the offending points")
    return a


def weighted_mean(values, errors) -> WeightedMean:
    """Inverse-variance mean of ``values`` with 1-sigma ``errors`` (> 0).

    Reported error: 1/sqrt(sum w) times the Birge ratio sqrt(chi^2 / (n - 1)) when that exceeds 1
    (values scattered beyond their errors), else 1/sqrt(sum w)."""
    v = _checked("values", values)
    e = _checked("errors", errors, v.shape, positive=True)
    if v.size == 0:
        raise FitError("a weighted mean needs at least one value")
    w = 1.0 / e ** 2
    mean = float(np.sum(w * v) / np.sum(w))
    chi2, dof = float(np.sum(w * (v - mean) ** 2)), v.size - 1
    birge = birge_ratio(chi2, dof)
    return WeightedMean(mean, float(birge / np.sqrt(np.sum(w))), chi2, dof, birge)


def linear_fit(x, y, yerr=None, xerr=None, iters: int = 50) -> LineFit:
    """Least-squares line y = slope x + intercept.

    ``yerr`` given: weighted by 1/yerr^2; with ``xerr`` too, by the effective variance
    1/(yerr^2 + slope^2 xerr^2), iterated to convergence (the slope keeps the attenuation of
    errors in x, by var(x) / (var(x) + xerr^2): small while xerr << the spread of x). Reported
    errors: the weights' covariance times chi^2/dof when chi^2/dof > 1 (Birge ratio; chi2, dof =
    n - 2 and the factor are in the result). No ``yerr``: ordinary least squares with the residual variance
    (which carries the scatter by itself; chi2 is then None)."""
    x = _checked("x", x)
    y = _checked("y", y, x.shape)
    n = len(x)
    if n < 2 or np.ptp(x) == 0:
        raise FitError(f"a line needs at least 2 distinct x values, got {n} points")
    a = np.stack([x, np.ones(n)], axis=1)
    if yerr is None:
        if xerr is not None:
            raise InvalidInputError("xerr needs yerr (an effective-variance fit weights both)")
        if n < 3:
            raise FitError("an unweighted line needs at least 3 points for an error estimate")
        cov0 = np.linalg.inv(a.T @ a)
        beta = cov0 @ a.T @ y
        res = y - a @ beta
        return LineFit(float(beta[0]), float(beta[1]), cov0 * (res @ res) / (n - 2), n, False)
    ey = _checked("yerr", yerr, x.shape, positive=True)
    ex = None if xerr is None else _checked("xerr", xerr, x.shape)
    beta, cov = _weighted(a, y, ey ** 2)
    for _ in range(iters if ex is not None else 0):
        previous = beta[0]
        beta, cov = _weighted(a, y, ey ** 2 + (beta[0] * ex) ** 2)
        if abs(beta[0] - previous) <= 1e-12 * max(1.0, abs(beta[0])):
            break
    var = ey ** 2 + (0.0 if ex is None else (beta[0] * ex) ** 2)
    chi2, dof = float(np.sum((y - a @ beta) ** 2 / var)), n - 2
    birge = birge_ratio(chi2, dof)
    return LineFit(float(beta[0]), float(beta[1]), cov * birge ** 2, n, True, chi2, dof, birge)


def _weighted(a, y, var):
    """(beta, covariance) of the weighted least-squares line with point variances ``var``."""
    w = 1.0 / var
    normal = a.T @ (w[:, None] * a)
    try:
        cov = np.linalg.inv(normal)
    except np.linalg.LinAlgError:
        raise FitError("the weighted line fit is singular (points with zero variance or one "
                       "distinct x value); give the classes' spread or more classes") from None
    if not np.all(np.isfinite(cov)) or np.linalg.cond(normal) > 1e14:
        raise FitError("the weighted line fit is singular to machine precision (weights over "
                       f"{w.max() / w.min():.2g} apart: a class with ~zero variance); give the "
                       "classes' spread or drop that class") from None
    return cov @ a.T @ (w * y), cov
