"""Assertions with tolerances from the Monte Carlo standard error, 5 sigma by default.

The standard error of a multi-chain run is the larger of the ESS-based one and the spread of the
chains' means (``mcse_between_chains``): a slow mode that each chain explores only in part hides
from the ESS but not from the between-chain spread.
"""
from __future__ import annotations

import numpy as np

from ensembles.stats.mcmc import ess, mcse_between_chains

NSIG = 5.0


def chain_mean_se(values: np.ndarray, chains: int = 1):
    """Mean and its MCSE for per-sample values of a (possibly multi-chain) run: the larger of
    sd / sqrt(ESS) and (chains > 1) the between-chain standard error. A constant series has
    se 0 (only an exact match passes). A chain constant beside moving ones (an indicator of a
    tail one chain never entered, or a stuck chain) has no ESS of its own: the ESS is that of
    the chains run end to end as one series, whose long constant stretch counts as strong
    correlation (a finite error; an infinite one would pass anything)."""
    v = np.asarray(values, float).reshape(chains, -1)
    if np.ptp(v) == 0:
        return float(v.mean()), 0.0
    if np.any(np.ptp(v, axis=1) == 0):
        se = float(v.std(ddof=1) / np.sqrt(ess(v.ravel())))
    else:
        se = float(v.std(ddof=1) / np.sqrt(ess(v)))
    if chains > 1:
        se = max(se, mcse_between_chains(v))
    return float(v.mean()), se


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
    runs = np.asarray(chain_values, float).reshape(chains, -1)
    if np.ptp(ref) > 0:
        stuck = np.flatnonzero(np.ptp(runs, axis=1) == 0)
        assert stuck.size == 0, f"{what}: chain {stuck[0]} never moved (value {runs[stuck[0], 0]:.6g})"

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


def grain_shares(s) -> np.ndarray:
    """Per-grain shares p_i / P of a cluster run (P the total): slice quantities, which a
    sampler drawing P ~ Gamma(dof) apart from the slice cannot get right for free."""
    return s.grain_pressure / s.pressure[:, None]


def assert_cluster_law(a, b, grains=(), contacts=(), chains=2, reference_chains=2, shares=True):
    """Two cluster runs (ForceSamples) in the same law, by ``assert_same_law`` against the chain
    ``b``: chosen grains' shares p_i / P (``shares``; with prescribed boundaries, where P is
    not drawn apart, give shares=False for p_i itself) and contacts' slice ratios f_j / P."""
    for g in grains:
        va, vb = (grain_shares(a), grain_shares(b)) if shares else (a.grain_pressure, b.grain_pressure)
        assert_same_law(va[:, g], vb[:, g], chains=chains, reference_iid=False,
                        reference_chains=reference_chains,
                        what=f"{'p_i/P' if shares else 'p_i'} of grain {g}")
    for k in contacts:
        assert_same_law(a.ratios[:, k], b.ratios[:, k], chains=chains, reference_iid=False,
                        reference_chains=reference_chains, what=f"f_{k}/p")


def assert_prescribed_law(s, contacts, grain_ref, contact_ref, chains, contact_columns=None,
                          what="prescribed"):
    """A prescribed-boundary run (ForceSamples) against exact reference draws: every grain's
    pressure p_i (``grain_ref``: (n_ref, grains)) and the chosen contacts' normal forces f_c
    (``contact_ref``: (n_ref, contacts) in the run's contact order), mean and quantiles."""
    for g in range(grain_ref.shape[1]):
        assert_same_law(s.grain_pressure[:, g], grain_ref[:, g], chains=chains, what=f"{what} p_{g}")
    for k in contacts:
        assert_same_law(s.normal[:, k], contact_ref[:, k], chains=chains, what=f"{what} f_{k}")
