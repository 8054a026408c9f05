"""Assertions with tolerances from the Monte Carlo standard error (ESS-based), 5 sigma by default."""
from __future__ import annotations

import numpy as np

from ensembles.stats import ess

NSIG = 5.0


def chain_mean_se(values: np.ndarray, chains: int = 1):
    """Mean and its MCSE for per-sample values of a (possibly multi-chain) run."""
    v = np.asarray(values, float).reshape(chains, -1)
    if np.ptp(v) == 0:
        return float(v.mean()), 0.0
    return float(v.mean()), float(v.std(ddof=1) / np.sqrt(ess(v)))


def assert_mean(values, expected, expected_se=0.0, chains=1, nsig=NSIG, what="mean"):
    m, se = chain_mean_se(values, chains)
    tol = nsig * np.hypot(se, expected_se)
    assert abs(m - expected) <= tol, f"{what}: {m:.6g} vs {expected:.6g} (tolerance {tol:.3g} = {nsig} sigma)"


def assert_same_law(chain_values, reference, chains=1, levels=(0.1, 0.25, 0.5, 0.75, 0.9),
                    reference_iid=True, reference_chains=1, what="law"):
    """Chain vs reference: mean and the fraction below each reference quantile, within 5 sigma.

    The reference is iid (exact sampler) or another chain (then its MCSE is used too).
    """
    ref = np.asarray(reference, float)

    def ref_mean_se(v):
        if reference_iid:
            return float(v.mean()), float(v.std(ddof=1) / np.sqrt(len(v)))
        return chain_mean_se(v, reference_chains)

    m, se = ref_mean_se(ref)
    assert_mean(chain_values, m, se, chains, what=f"{what} mean")
    for lev in levels:
        qv = np.quantile(ref, lev)
        r, rse = ref_mean_se((ref <= qv).astype(float))
        assert_mean((np.asarray(chain_values) <= qv).astype(float), r, rse, chains,
                    what=f"{what} P(<= q{lev})")


def assert_cluster_law(a, b, grains=(), contacts=(), chains=2, reference_chains=2):
    """Two cluster runs (ForceSamples) in the same law: chosen grains' pressures p_i and contacts'
    slice ratios f_j / p, each by ``assert_same_law`` against the chain ``b``."""
    for g in grains:
        assert_same_law(a.grain_pressure[:, g], b.grain_pressure[:, g], chains=chains,
                        reference_iid=False, reference_chains=reference_chains, what=f"p of grain {g}")
    for k in contacts:
        assert_same_law(a.ratios[:, k], b.ratios[:, k], chains=chains, reference_iid=False,
                        reference_chains=reference_chains, what=f"f_{k}/p")
