"""DEM reference packings made with LIGGGHTS: protocol, runner, readers and packing analysis."""
from .analysis import GrainTable, analyse
from .analysis_summary import summary
from .packing import Packing
from .readers import load
from .reference import available, reference

__all__ = ["Packing", "load", "GrainTable", "analyse", "summary", "reference", "available"]
