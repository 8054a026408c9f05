"""granular-ensembles: force network and volume ensembles of static granular packings."""
from . import errors, stats
from .forces import ForceSamples, SingleGrain, random_grain

__version__ = "0.1.0"
__all__ = ["SingleGrain", "ForceSamples", "random_grain", "stats", "errors", "__version__"]
