"""k_v(s) and k_f(z) lines over common class ranges: the tilted N = 10000 and 80000 references at 55.5 Pa.

Run from the repository root: python records/dem/finite_size_tilt_N80000_2026-12-25/class_ranges.py
(per class: moments fits of the interior non-rattlers, V_min = 1.325 v_grain, classes of >= 100 grains;
lines weighted, slope error Birge-scaled where chi^2/dof > 1; [chi^2/dof])."""
import numpy as np
from studies.volumes import analyse_volumes
from studies.forces import analyse_forces
from ensembles.stats.lines import linear_fit

def line(rows, lo, hi):
    r = [c for c in rows if lo <= c[0] <= hi]
    x, y, e = (np.array(t, float) for t in zip(*r))
    f = linear_fit(x, y, e)
    return f"{f.slope:.2f}({f.slope_err:.2f}) [{f.chi2:.1f}/{f.dof}]"

for folder in ["data/packings/P55.5_N10000_tilt", "data/packings/P55.5_N10000_tilt_seed2", "data/packings/P55.5_N80000_tilt"]:
    v = analyse_volumes(folder, 100)["by_vmin"]["fixed"]["classes"]
    kv = [(c["class"], c["k"], c["k_err"]) for c in v if c.get("method") == "moments"]
    f = analyse_forces(folder, 100)["classes"]
    kf = [(c["class"], c["k"], c["k_err"]) for c in f if c.get("method") == "moments"]
    print(folder)
    print("  k_v:", " ".join(f"{s}:{k:.2f}({e:.2f})" for s, k, e in kv))
    print("  k_v(s) all", line(kv, 0, 99), "12-18", line(kv, 12, 18), "13-17", line(kv, 13, 17))
    print("  k_f:", " ".join(f"{s}:{k:.2f}({e:.2f})" for s, k, e in kf))
    print("  k_f(z) all", line(kf, 0, 99), "3-7", line(kf, 3, 7), "3-6", line(kf, 3, 6), "4-7", line(kf, 4, 7))
