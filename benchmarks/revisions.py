"""One benchmark, run from two or more revisions of the code alternately in one script: the
before / after of a change as ratios side by side (the machines are shared and noisy).

    python benchmarks/revisions.py --revisions 67af121 HEAD --repeat 2 \\
        --keys phases.timed.us_per_reflection_excl_fills parts.first_hit_us \\
        --json records/benchmarks/out.json -- \\
        benchmarks/cluster_profile.py --packing dem_reference/packings/P55.5 --size 1000

Each revision is checked out (``git worktree``, detached) in a temporary folder; the benchmark
script runs there, as that revision has it, with the worktree first on PYTHONPATH (its own
``ensembles``) and a fresh numba cache (a kernel cached by another revision is never reused),
with ``--json`` a file in the worktree (a relative path: no machine path in the record). Runs
alternate between the revisions, ``--repeat`` rounds. The record holds every run's output and
the ratios of the ``--keys`` (dotted paths into the outputs) of each revision to the first's,
from their medians.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from ensembles.provenance import provenance, write_json_atomic


def _get(obj, dotted):
    for part in dotted.split("."):
        obj = obj[part]
    return obj


def _git(*args, cwd=None):
    return subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True,
                          text=True).stdout.strip()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--revisions", nargs="+", required=True, help="git revisions, the first the reference")
    ap.add_argument("--repeat", type=int, default=2, help="rounds of alternating runs")
    ap.add_argument("--keys", nargs="*", default=[], help="dotted paths into the outputs to compare")
    ap.add_argument("--json", default=None)
    ap.add_argument("command", nargs=argparse.REMAINDER,
                    help="-- then the benchmark script (path inside the repository) and its arguments")
    args = ap.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command or args.repeat < 1:
        ap.error("give the benchmark after '--', and --repeat >= 1")
    root = _git("rev-parse", "--show-toplevel")
    commits = [_git("rev-parse", r, cwd=root) for r in args.revisions]
    runs = {r: [] for r in args.revisions}
    with tempfile.TemporaryDirectory() as tmp:
        trees = {}
        for rev, commit in zip(args.revisions, commits):
            trees[rev] = os.path.join(tmp, commit[:12])
            _git("worktree", "add", "--detach", trees[rev], commit, cwd=root)
        try:
            for k in range(args.repeat):
                order = args.revisions if k % 2 == 0 else args.revisions[::-1]
                for rev in order:
                    out = f"revision_output_{k}.json"          # in the worktree: a relative path
                    env = dict(os.environ, PYTHONPATH=trees[rev] + os.pathsep + os.environ.get("PYTHONPATH", ""),
                               NUMBA_CACHE_DIR=os.path.join(tmp, f"numba_{commits[args.revisions.index(rev)][:12]}"))
                    print(f"[round {k + 1}] {rev}: {' '.join(command)}", flush=True)
                    t = time.perf_counter()
                    subprocess.run([sys.executable, *command, "--json", out], cwd=trees[rev], env=env,
                                   check=True)
                    with open(os.path.join(trees[rev], out)) as fh:
                        runs[rev].append({"wall_s": time.perf_counter() - t, "output": json.load(fh)})
        finally:
            for tree in trees.values():
                _git("worktree", "remove", "--force", tree, cwd=root)
    ref = args.revisions[0]
    table = {}
    for key in args.keys:
        med = {rev: float(np.median([_get(r["output"], key) for r in runs[rev]])) for rev in runs}
        ratio = {rev: med[rev] / med[ref] if med[ref] else None for rev in med}
        table[key] = {"median": med, "ratio_to_" + ref: ratio}
        print(key, " | ".join(f"{rev}: {med[rev]:.4g}" + ("" if ratio[rev] is None else
                                                          f" ({ratio[rev]:.3f}x {ref})") for rev in med))
    if args.json:
        write_json_atomic(args.json, {"revisions": dict(zip(args.revisions, commits)),
                                      "command": command, "runs": runs, "compared": table,
                                      "provenance": provenance(repeat=args.repeat)})


if __name__ == "__main__":
    main()
