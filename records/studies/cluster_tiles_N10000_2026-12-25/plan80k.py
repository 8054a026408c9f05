"""The buffer-4 tile plan of the 80000-grain reference (planned only, nothing sampled).

    python records/studies/cluster_tiles_N10000_2026-12-25/plan80k.py     (~1 min: the analysis)
"""
import numpy as np

from studies import data
from studies.cluster_tiles import plan_tiles

pk, table = data.analysed("data/packings/P55.5_N80000_tilt")
targets = table.select(interior=True, rattler=False).id
tiles = plan_tiles(pk, targets, 125, 4)
g, c = np.array([t.grains.size for t in tiles]), np.array([t.core.size for t in tiles])
print(f"targets {targets.size}; {len(tiles)} tiles; core grains median {np.median(c):.0f} "
      f"(min {c.min()}, max {c.max()}); tile grains median {np.median(g):.0f} (min {g.min()}, max {g.max()})")
