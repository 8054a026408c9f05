"""Linear laws from per-class data and their composition: k_v(s), k_f(z), s(z) -> k_v(z).

The paper's s-z link: the mean number of faces s per contact-number class z follows
s = a_s z + b_s; with k_v = a_v s + b_v this gives k_v(z) = -M_v z + B with M_v = -a_v a_s and
B = a_v b_s + b_v; errors propagate through the fits' covariances (first order).
"""
from __future__ import annotations

import numpy as np

from ..errors import InvalidInputError
from ..stats.classes import values_and_classes
from ..stats.lines import LineFit, linear_fit  # noqa: F401  (their home is stats; kept importable here)


def class_means(values, classes, min_count: int = 1):
    """Per class: (class values, means, standard errors of the mean, counts); classes with fewer
    than ``min_count`` members are left out (they are reported by ``counts`` of the caller). A
    class of one member has no standard error: NaN (not 0, which would weigh it infinitely)."""
    v, c = values_and_classes(values, classes)
    keys, inv, counts = np.unique(c, return_inverse=True, return_counts=True)
    means = np.bincount(inv, weights=v) / counts
    sq = np.bincount(inv, weights=v ** 2) / counts
    var = np.maximum(sq - means ** 2, 0.0) * counts / np.maximum(counts - 1, 1)
    sem = np.where(counts > 1, np.sqrt(var / counts), np.nan)
    keep = counts >= min_count
    return keys[keep], means[keep], sem[keep], counts[keep]


def compose_kv_of_z(kv_of_s: LineFit, s_of_z: LineFit):
    """(M_v, B, cov) of k_v(z) = -M_v z + B from k_v(s) and s(z) (independent fits)."""
    for name, line in (("kv_of_s", kv_of_s), ("s_of_z", s_of_z)):
        if not isinstance(line, LineFit):
            raise InvalidInputError(f"{name} must be a LineFit (ensembles.stats.linear_fit), got "
                                    f"{type(line).__name__}")
    av, bv = kv_of_s.slope, kv_of_s.intercept
    a_s, b_s = s_of_z.slope, s_of_z.intercept
    m_v = -av * a_s
    b = av * b_s + bv
    # Jacobian of (M_v, B) wrt (av, bv, a_s, b_s)
    jac = np.array([[-a_s, 0.0, -av, 0.0], [b_s, 1.0, 0.0, av]])
    cov_in = np.zeros((4, 4))
    cov_in[:2, :2] = kv_of_s.cov
    cov_in[2:, 2:] = s_of_z.cov
    return m_v, b, jac @ cov_in @ jac.T


def joint_counts(s, z):
    """Joint distribution table of (s, z): (s values, z values, counts[s, z])."""
    s = np.asarray(s)
    z = np.asarray(z)
    if s.ndim != 1 or s.shape != z.shape:
        raise InvalidInputError(f"s and z must be 1D of one length, got {s.shape}, {z.shape}")
    sv, si = np.unique(s, return_inverse=True)
    zv, zi = np.unique(z, return_inverse=True)
    table = np.zeros((len(sv), len(zv)), dtype=np.int64)
    np.add.at(table, (si, zi), 1)
    return sv, zv, table


def bootstrap(statistic, arrays, n_boot: int = 1000, seed=None):
    """Replicates of ``statistic(*arrays)`` over rows resampled with replacement (grains);
    ``n_boot`` >= 1 (an error from the replicates' sd needs >= 2, and a stable one many more)."""
    if isinstance(n_boot, bool) or not isinstance(n_boot, (int, np.integer)) or n_boot < 1:
        raise InvalidInputError(f"n_boot must be an int >= 1, got {n_boot!r}")
    arrays = [np.asarray(a) for a in arrays]
    if not arrays or any(a.ndim == 0 for a in arrays) or len(arrays[0]) == 0:
        raise InvalidInputError("bootstrap needs a list of one or more non-empty arrays (rows: grains)")
    n = len(arrays[0])
    if any(len(a) != n for a in arrays):
        raise InvalidInputError("bootstrap arrays must have one length")
    rng = np.random.default_rng(seed)
    reps = []
    for _ in range(n_boot):
        idx = rng.integers(0, n, n)
        reps.append(statistic(*[a[idx] for a in arrays]))
    return np.asarray(reps)
