"""DEM reference packings made with LIGGGHTS: protocol, runner, readers and packing analysis."""
from .packing import Packing

__all__ = ["Packing"]
