"""Statistics of the ensembles: the k-gamma law, its fits (per class, per analysed packing),
straight lines through them, and MCMC diagnostics. Imports nothing from joint, forces, volumes."""

from .classes import ClassFits, fit_by_class
from .kgamma import KGamma, KGammaFit, SmallSampleWarning
from .kgamma_fit import fit_kgamma, fit_lsq, fit_mle, fit_moments
from .lines import LineFit, WeightedMean, birge_ratio, linear_fit, weighted_mean
from .mcmc import autocorr_time, ess, mcse, mcse_between_chains, split_rhat, thin_by_tau
from .packing import fit_packing, summary_with_fits

__all__ = [
    "KGamma", "KGammaFit", "SmallSampleWarning", "ClassFits", "fit_by_class",
    "fit_kgamma", "fit_lsq", "fit_mle", "fit_moments",
    "LineFit", "WeightedMean", "birge_ratio", "linear_fit", "weighted_mean",
    "fit_packing", "summary_with_fits",
    "autocorr_time", "ess", "mcse", "mcse_between_chains", "split_rhat", "thin_by_tau",
]
