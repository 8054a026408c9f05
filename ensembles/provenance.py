"""Provenance of results and atomic JSON writes: re-exported from :mod:`dem_reference.provenance`
(their one home, at the first stage of the pipeline)."""
from dem_reference.provenance import PACKAGES, provenance, versions, write_json_atomic

__all__ = ["PACKAGES", "provenance", "versions", "write_json_atomic"]
