"""Joining the ensembles: s-z link, joint entropy S(z) and the equation of state."""
from .entropy import (LAMBDA_OVER_D, entropy_per_grain, entropy_slope, eos_alpha_inv, eos_exponent,
                      force_entropy_per_dof, reference_length, reference_pressure,
                      volume_entropy_per_cell)
from .link import LineFit, bootstrap, class_means, compose_kv_of_z, joint_counts, linear_fit

__all__ = ["LAMBDA_OVER_D", "entropy_per_grain", "entropy_slope", "eos_alpha_inv", "eos_exponent",
           "force_entropy_per_dof", "reference_length", "reference_pressure",
           "volume_entropy_per_cell", "LineFit", "bootstrap", "class_means", "compose_kv_of_z",
           "joint_counts", "linear_fit"]
