"""Statistics of the ensembles: the k-gamma law, its fits, and MCMC diagnostics."""

from .classes import ClassFits, fit_by_class
from .kgamma import KGamma, KGammaFit, SmallSampleWarning
from .kgamma_fit import fit_kgamma, fit_lsq, fit_mle, fit_moments
from .mcmc import autocorr_time, ess, mcse, split_rhat, thin_by_tau

__all__ = [
    "KGamma", "KGammaFit", "SmallSampleWarning", "ClassFits", "fit_by_class",
    "fit_kgamma", "fit_lsq", "fit_mle", "fit_moments",
    "autocorr_time", "ess", "mcse", "split_rhat", "thin_by_tau",
]
