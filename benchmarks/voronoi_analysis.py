"""Benchmark: analysis of a synthetic 80000-grain packing against the voro++ command-line tool.

    python benchmarks/voronoi_analysis.py [--grains 80000] [--repeat 1] [--json OUT]

Times, on the same points:
  * ``voro++`` round trip: write the centres to a text file, run
    ``voro++ -c "%i %v %s %n %f" -o x0 x1 y0 y1 z0 z1 FILE`` (volumes, face counts, neighbour ids,
    face areas), read FILE.vol back into arrays. This is the speed reference.
  * ``dem_reference.analysis.analyse`` (Voronoi cells, contacts, pressures, rattlers, interior,
    the whole GrainTable) with each Voronoi backend, and ``summary`` (stress, fits, sensitivity).
    numba compile time is excluded (a warm-up call on a small packing; it is cached on disk).
and prints analyse / voro++ for each backend (goal <= 2). Also checks that both agree with voro++
(face counts equal, volumes to voro++'s 6 printed digits).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dem_reference.analysis import analyse  # noqa: E402
from ensembles.stats.packing import summary_with_fits as summary  # noqa: E402 - stress, fits, sensitivity
from dem_reference.synthetic import synthetic_packing  # noqa: E402


def voro_cli(points, box, exe="voro++"):
    """Round trip through the voro++ command line: (volume, faces, neighbours list, areas list)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "points.txt")
        np.savetxt(path, np.column_stack([np.arange(len(points)), points]),
                   fmt="%d %.17g %.17g %.17g")
        args = [exe, "-c", "%i %v %s %n %f", "-o"] + [repr(float(v)) for v in box.ravel()] + [path]
        subprocess.run(args, check=True)
        with open(path + ".vol") as fh:
            rows = [ln.split() for ln in fh]
    n = len(rows)
    ids = np.fromiter((int(r[0]) for r in rows), np.int64, n)
    vol = np.fromiter((float(r[1]) for r in rows), float, n)
    s = np.fromiter((int(r[2]) for r in rows), np.int64, n)
    nb = [np.array(r[3:3 + int(r[2])], dtype=np.int64) for r in rows]
    area = [np.array(r[3 + int(r[2]):], dtype=float) for r in rows]
    order = np.argsort(ids)
    return vol[order], s[order], [nb[k] for k in order], [area[k] for k in order]


def _t(fn, *a, **kw):
    t = time.perf_counter()
    out = fn(*a, **kw)
    return out, time.perf_counter() - t


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grains", type=int, default=80000)
    ap.add_argument("--repeat", type=int, default=1, help="repetitions (the best time is kept)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", help="write the numbers here")
    args = ap.parse_args(argv)
    if shutil.which("voro++") is None:
        sys.exit("voro++ not on PATH (apt-get install -y voro++)")

    t0 = time.perf_counter()
    warm = synthetic_packing(300, seed=0)
    analyse(warm, voronoi_backend="numba")
    t_compile = time.perf_counter() - t0
    pk, t_syn = _t(synthetic_packing, args.grains, seed=args.seed)
    print(f"synthetic packing: {args.grains} grains in {t_syn:.1f} s (sweeps {pk.meta['sweeps']}, "
          f"deepest overlap {pk.meta['deepest_overlap_over_d_after_relaxation']:.2g} d, "
          f"phi {pk.meta['phi_contact_radius']:.3f}); warm-up incl. numba compile {t_compile:.1f} s")

    best = {"voro++": np.inf, "pyvoro2": np.inf, "numba": np.inf, "summary": np.inf}
    tables = {}
    for _ in range(args.repeat):
        cli, t = _t(voro_cli, pk.positions, pk.box)
        best["voro++"] = min(best["voro++"], t)
        for backend in ("numba", "pyvoro2"):
            tab, t = _t(analyse, pk, voronoi_backend=backend)
            best[backend] = min(best[backend], t)
            tables[backend] = tab
        _, t = _t(summary, pk, tables["numba"])
        best["summary"] = min(best["summary"], t)

    vol, s, _, _ = cli
    checks = {}
    for backend, tab in tables.items():
        checks[backend] = {"faces_differ_from_voro++": int(np.sum(tab.faces != s)),
                           "max_rel_volume_diff_voro++": float(np.max(np.abs(tab.volume - vol) / vol)),
                           "volume_sum_over_box": float(tab.volume.sum() / np.prod(np.diff(pk.box, axis=1)))}
    a, b = tables["numba"], tables["pyvoro2"]
    same = {"faces_differ": int(np.sum(a.faces != b.faces)),
            "max_abs_volume_diff_over_mean": float(np.max(np.abs(a.volume - b.volume)) / b.volume.mean())}
    print(f"voro++ command line round trip: {best['voro++']:.2f} s")
    for backend in ("numba", "pyvoro2"):
        r = best[backend] / best["voro++"]
        print(f"analyse (backend {backend:7s}): {best[backend]:.2f} s  ratio {r:.2f}  "
              f"[goal <= 2: {'met' if r <= 2 else 'NOT met'}]  checks {checks[backend]}")
    print(f"summary: {best['summary']:.2f} s; numba vs pyvoro2: {same}")
    res = {"grains": args.grains, "times_s": best, "synthetic_s": t_syn, "warmup_compile_s": t_compile,
           "ratio": {b: best[b] / best["voro++"] for b in ("numba", "pyvoro2")},
           "checks": checks, "numba_vs_pyvoro2": same, "cpus": os.cpu_count(),
           "load_average": os.getloadavg()}
    print(f"load average during the run: {res['load_average']}")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1))
    return res


if __name__ == "__main__":
    main()
