"""Straight-line fits with their covariance: the weighted line through per-class fit parameters
(``ClassFits.line``: k_v(s), k_f(z)) and the s-z link of ``ensembles.joint``."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import FitError, InvalidInputError

__all__ = ["LineFit", "linear_fit"]


@dataclass(frozen=True)
class LineFit:
    """y = slope x + intercept, with the 2x2 covariance of (slope, intercept)."""

    slope: float
    intercept: float
    cov: np.ndarray
    n: int
    weighted: bool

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
                "intercept_err": self.intercept_err, "n": self.n, "weighted": self.weighted}


def linear_fit(x, y, yerr=None) -> LineFit:
    """Least-squares line; weighted by 1/yerr^2 when given (errors then from the weights),
    else ordinary least squares with the residual variance."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise InvalidInputError(f"x and y must be 1D arrays of one length, got {x.shape} and {y.shape}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise InvalidInputError("x and y must be finite")
    n = len(x)
    if n < 2 or np.ptp(x) == 0:
        raise FitError(f"a line needs at least 2 distinct x values, got {n} points")
    a = np.stack([x, np.ones(n)], axis=1)
    if yerr is not None:
        e = np.asarray(yerr, dtype=float)
        if e.shape != x.shape or not np.all(np.isfinite(e)) or np.any(e <= 0):
            raise InvalidInputError("yerr must be finite, > 0 and of the shape of y")
        w = 1.0 / e ** 2
        cov = np.linalg.inv(a.T @ (w[:, None] * a))
        beta = cov @ a.T @ (w * y)
    else:
        if n < 3:
            raise FitError("an unweighted line needs at least 3 points for an error estimate")
        cov0 = np.linalg.inv(a.T @ a)
        beta = cov0 @ a.T @ y
        res = y - a @ beta
        cov = cov0 * (res @ res) / (n - 2)
    return LineFit(float(beta[0]), float(beta[1]), cov, n, yerr is not None)
