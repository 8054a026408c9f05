"""Per-grain force statistics of a whole packing from buffered tiles of the cluster FNE.

    python -m studies.cluster_tiles --packing DIR --out results/tiles [--core-grains 125]
                                    [--buffer 4] [--samples 1200] [--burn 100] [--seed 1]
                                    [--cache-gb G] [--tiles K]

One free-boundary cluster of the whole packing costs ~grains^2 per effective sample (the
billiard's O(m) reflections times its O(dof) reflections a path; records/benchmarks/RESULTS.md),
so at 80000 grains it is out of reach. The statistics the studies compare with the DEM are
per-grain marginals pooled by contact class, so: the target grains (interior non-rattlers) are
cut into spatial blocks of ~``core_grains``; each block (its core) plus every target grain within
``buffer`` contact steps of it is one tile, a free-boundary cluster sampled by the billiard at
the DEM's alpha, and only its core grains that are inner non-rattlers of the tile are kept. Each
kept grain lies >= ``buffer`` contact steps inside its tile's cut; the cost is linear in the
grains at a fixed tile size. The price, measured against one cluster of the whole walled
10000-grain interior on its 2508 inner grains (records/studies/cluster_tiles_N10000_2026-12-25;
core blocks of ~125 grains, so a kept grain lies from ``buffer`` to a few more steps inside the
cut): with each block's mean divided out on both sides, the sampled k per class is 9-16% high at
a buffer of 1 and still 3-7% high at a buffer of 4; a tile's pressure scale at the same alpha is
1.2-1.9x the whole cluster's, differing from tile to tile, so the tiles' pressures are compared
block-normalised (``block_normalised``) with the DEM's normalised alike.

Tiles run one after another (the chains of a tile on two threads), each written to
``OUT/tiles/tile_NNNNN.npz`` when done: rerun the same command to resume (a folder of another
plan, i.e. other targets, alpha or settings, is refused). Writes cluster_tiles.json and
cluster_tiles.md (per class: the block-normalised sampled k beside the DEM's of the same grains
normalised alike, and both raw; ESS and R-hat of the shares p_i / P_tile over every kept grain)
and cluster_tiles_samples.npz (the kept grains' ids, their raw samples, their tile).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import time
from dataclasses import dataclass

import numpy as np
from tqdm.auto import tqdm

from dem_reference.checks import count
from ensembles.errors import InvalidInputError
from ensembles.forces.contact_network import grow_shells
from ensembles.provenance import provenance, write_json_atomic
from ensembles.stats import fit_by_class, fit_moments

from . import data
from .args import at_least, packing_folder
from .cluster_fne import (BATCHES, DEM_ALL_MIN, DEM_SAME_MIN, MIN_PLOT_GRAINS, _class_fits, _line,
                          boundary_depth, inner_nonrattlers, pooled_class_fits, sample_cluster,
                          share_mixing)

CHAINS = 2


@dataclass(frozen=True)
class Tile:
    """One tile: ``core`` (atom ids whose samples are kept) and ``grains`` (the cluster sampled:
    the core and the target grains within the buffer's contact steps of it)."""
    core: np.ndarray
    grains: np.ndarray


def plan_tiles(packing, targets, core_grains: int, buffer: int) -> list[Tile]:
    """The tiles covering ``targets`` (atom ids): spatial blocks of ~``core_grains`` target
    grains (a grid over the targets' bounding box, cells as near cubic as the box allows), each
    with a halo of ``buffer`` contact steps through the targets. Empty blocks give no tile."""
    core_grains, buffer = count(core_grains, "core_grains", 1), count(buffer, "buffer", 0)
    targets = np.unique(np.asarray(targets, dtype=np.int64))
    if targets.size == 0:
        raise InvalidInputError("no target grains to tile: the packing has no interior non-rattlers")
    pos = np.asarray(packing.positions, float)[packing.rows(targets)]
    lo, hi = pos.min(axis=0), pos.max(axis=0)
    extent = np.maximum(hi - lo, 1e-12)
    side = (np.prod(extent) * core_grains / targets.size) ** (1.0 / 3.0)
    nb = np.maximum(1, np.round(extent / side)).astype(int)
    cell = np.minimum((((pos - lo) / extent) * nb).astype(int), nb - 1)
    key = np.ravel_multi_index(cell.T, nb)
    tiles = []
    for k in np.unique(key):
        core = targets[key == k]
        tiles.append(Tile(core=core, grains=grow_shells(packing, core, buffer, within=targets)))
    return tiles


def tile_seed(seed: int, index: int) -> int:
    """The sampler's seed of tile ``index`` (distinct streams for distinct tiles)."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0])


def sample_tile(pk, table, tile, alpha, samples, seed, burn=None, cache_bytes=None) -> dict:
    """Sample one tile (free boundary, billiard, two chains sharing a metric) and return its kept
    grains' samples: the core grains that are inner non-rattlers of the tile (no contact leaving
    it: as ``studies.cluster_fne`` compares only those, a grain at the packing's interior edge or
    beside a rattler is not kept), their ids, p (samples, grains) as float32, the ESS and split
    R-hat of their shares p_i / P_tile, their depth below the tile's boundary, and the tile's
    sizes and times; ``dropped``: the core grains not kept."""
    cl, s, _ = sample_cluster(pk, tile.grains, "free", alpha, samples, seed, CHAINS, "billiard",
                              burn, cache_bytes=cache_bytes, progress=False)
    ok, _ = inner_nonrattlers(cl, table)
    cols = np.flatnonzero(ok & np.isin(cl.grain_ids, tile.core))
    kept = np.asarray(cl.grain_ids)[cols].astype(np.int64)
    ess, rhat = share_mixing(s, cl.mixing_values(s), cols, CHAINS)
    return {"ids": kept, "p": s.grain_pressure[:, cols].astype(np.float32), "ess": ess, "rhat": rhat,
            "depth": boundary_depth(cl)[cols],
            "dropped": np.setdiff1d(tile.core, kept), "grains": cl.n_grains, "dof": cl.dof,
            "setup_s": cl.setup_seconds, "sample_s": s.seconds}


def _save_npz(path, result):
    tmp = path + ".tmp.npz"
    np.savez(tmp, **{k: np.asarray(v) for k, v in result.items()})
    os.replace(tmp, path)


def run_tiles(folder, out, core_grains=125, buffer=4, samples=1200, burn=100, seed=1,
              cache_bytes=None, max_tiles=None, progress=True) -> dict:
    """Tile the interior non-rattlers of packing ``folder``, sample every tile (resuming those
    already in ``out/tiles``) and return the pooled results (module docstring); arrays under keys
    starting with _."""
    pk, table = data.analysed(folder)
    interior = table.select(interior=True, rattler=False)
    alpha = 1.0 / fit_moments(interior.pressure, 0.0).theta
    if samples % (CHAINS * BATCHES):
        raise InvalidInputError(f"samples must be a multiple of {CHAINS * BATCHES} ({CHAINS} chains x "
                                f"{BATCHES} batches for the per-class errors), got {samples}")
    tiles = plan_tiles(pk, interior.id, core_grains, buffer)
    plan = {"folder": data.label(folder), "core_grains": core_grains, "buffer": buffer,
            "samples": samples, "burn": burn, "seed": seed, "tiles": len(tiles), "alpha": alpha,
            "targets_sha1": hashlib.sha1(np.sort(interior.id).astype(np.int64).tobytes()).hexdigest()}
    tdir = os.path.join(out, "tiles")
    os.makedirs(tdir, exist_ok=True)
    plan_path = os.path.join(tdir, "plan.json")
    if os.path.exists(plan_path):
        with open(plan_path) as fh:
            had = json.load(fh)
        if had != plan:
            raise InvalidInputError(f"{tdir} holds tiles of another plan ({had}); this run's is "
                                    f"{plan}: use another --out or remove that folder")
    else:
        write_json_atomic(plan_path, plan)
    todo = range(len(tiles) if max_tiles is None else min(max_tiles, len(tiles)))
    parts, t0 = [], time.perf_counter()
    for i in tqdm(todo, disable=not progress, desc="tiles", unit="tile"):
        path = os.path.join(tdir, f"tile_{i:05d}.npz")
        if not os.path.exists(path):
            _save_npz(path, sample_tile(pk, table, tiles[i], alpha, samples, tile_seed(seed, i), burn,
                                        cache_bytes))
        with np.load(path) as z:
            parts.append({k: z[k] for k in z.files} | {"index": i})
    return pooled(parts, pk, table, interior, alpha, plan, time.perf_counter() - t0)


def block_normalised(ps):
    """Per-tile arrays [(rows, grains) each] side by side, each divided by its own mean and
    multiplied by the mean over all of them (grain-weighted), and each one's mean over that
    overall mean (its scale). Applied to the tiles' samples and, like for like, to the DEM's
    pressures of the same grains: a tile's pressure scale at a given alpha is its own (1.2-1.9x
    the whole cluster's on the same grains, differing from tile to tile: module docstring), so
    raw pooling would mix the tiles' scales into the shapes; dividing out block means on both
    sides compares shapes within blocks."""
    means = np.array([q.mean() for q in ps], float)
    overall = float(np.average(means, weights=[q.shape[1] for q in ps]))
    return np.concatenate([q.astype(float) * (overall / m) for q, m in zip(ps, means)],
                          axis=1), means / overall


def pooled(parts, pk, table, interior, alpha, plan, wall_s) -> dict:
    """The tiles' kept grains together: per-class fits of the block-normalised samples beside
    the DEM's block-normalised pressures of the same grains (and the raw ones of both), mixing,
    sizes, times. Tiles that kept no grain (e.g. a block of interior-edge grains) are left out."""
    ran = len(parts)
    parts = [q for q in parts if q["ids"].size]
    if not parts:
        raise InvalidInputError(f"none of the {ran} tiles run kept a grain (every core grain at "
                                f"the interior's edge or beside a rattler): run more tiles or "
                                f"larger cores (--tiles, --core-grains)")
    ids = np.concatenate([q["ids"] for q in parts])
    raw = np.concatenate([q["p"] for q in parts], axis=1).astype(float)
    rows = pk.rows(ids)                     # the table's rows are the packing's
    z, dem_p = table.contacts[rows], table.pressure[rows]
    p, scale = block_normalised([q["p"] for q in parts])
    cuts = np.cumsum([0] + [q["ids"].size for q in parts])
    dem_n, _ = block_normalised([dem_p[None, a:b] for a, b in zip(cuts[:-1], cuts[1:])])
    ess = np.concatenate([q["ess"] for q in parts])
    rhat = np.concatenate([q["rhat"] for q in parts])
    depth = np.concatenate([q["depth"] for q in parts])
    sampled, sampled_raw = pooled_class_fits(p, z, CHAINS), pooled_class_fits(raw, z, CHAINS)
    dem_fit = fit_by_class(dem_n[0], z, methods=("moments",), min_count=DEM_SAME_MIN)
    dem_all = fit_by_class(interior.pressure, interior.contacts, methods=("moments",),
                           min_count=DEM_ALL_MIN)
    dem, dem_interior = _class_fits(dem_fit), _class_fits(dem_all)
    res = dict(plan, tiles_run=ran, tiles_kept=len(parts), kept_grains=int(ids.size),
               target_grains=int(interior.id.size),
               dropped=int(sum(q["dropped"].size for q in parts)),
               tile_grains={"median": float(np.median([q["grains"] for q in parts])),
                            "max": int(max(q["grains"] for q in parts))},
               tile_dof_median=float(np.median([q["dof"] for q in parts])),
               min_depth=int(depth.min()), setup_s=float(sum(q["setup_s"] for q in parts)),
               sample_s=float(sum(q["sample_s"] for q in parts)), wall_s=wall_s,
               ess_worst=float(ess.min()), ess_median=float(np.median(ess)),
               rhat_median=float(np.median(rhat)), rhat_max=float(rhat.max()),
               tile_scale_over_tiles_mean={"min": float(scale.min()), "median": float(np.median(scale)),
                                           "max": float(scale.max())},
               sampled=sampled, dem_kept=dem, sampled_raw=sampled_raw, dem_interior=dem_interior,
               k_over_dem={c: sampled[c]["k"] / dem[c]["k"] for c in sampled if c in dem},
               corr_dem_p_vs_sampled_mean=float(np.corrcoef(dem_p, raw.mean(axis=0))[0, 1]))
    drawn = [c for c in sampled if c in dem and sampled[c]["grains"] >= MIN_PLOT_GRAINS]
    if len(drawn) >= 2:
        res["k_f_of_z_sampled"] = _line(sampled, drawn)
        res["k_f_of_z_dem_kept"] = dem_fit.line("moments").as_dict()
    res["_ids"], res["_p"] = ids, raw
    res["_tile"] = np.repeat([q.get("index", k) for k, q in enumerate(parts)], np.diff(cuts))
    return res


def report_lines(r) -> list[str]:
    """cluster_tiles.md: the run's sizes, mixing and times, then the classes."""
    lines = [f"# Buffered tiles of the cluster FNE: {r['folder']}", "",
             f"{r['tiles_run']} of {r['tiles']} tiles, core ~{r['core_grains']} grains, buffer "
             f"{r['buffer']} contact steps (kept grains' depth >= {r['min_depth']}); tile grains "
             f"median {r['tile_grains']['median']:.0f}, max {r['tile_grains']['max']}; kept "
             f"{r['kept_grains']} of {r['target_grains']} target grains ({r['dropped']} core grains not kept: "
             f"at the interior's edge, beside a rattler or dropped by the cut).",
             f"{r['samples']} paths a tile (burn-in {r['burn']}), {CHAINS} chains; set-up "
             f"{r['setup_s']:.0f} s, sampling {r['sample_s']:.0f} s, wall {r['wall_s']:.0f} s; "
             f"share ESS worst / median {r['ess_worst']:.0f} / {r['ess_median']:.0f}, split R-hat "
             f"median / max {r['rhat_median']:.3f} / {r['rhat_max']:.3f}.",
             f"Block-normalised: each tile's samples, and the DEM's pressures of the same grains, "
             f"divided by their own mean (tiles' scales over their mean "
             f"{r['tile_scale_over_tiles_mean']['min']:.2f}-{r['tile_scale_over_tiles_mean']['max']:.2f}); "
             f"raw: as sampled, and the DEM's whole interior.", "",
             "| z | kept grains | sampled k | DEM k (same grains) | ratio | sampled k, raw | DEM k, interior |",
             "|---|---|---|---|---|---|---|"]
    fmt = lambda f: f"{f['k']:.3f}({f['k_err']:.3f})" if f else "-"  # noqa: E731
    for c, f in sorted(r["sampled"].items()):
        d = r["dem_kept"].get(c)
        lines.append(f"| {c} | {f['grains']} | {fmt(f)} | {fmt(d)} | "
                     + (f"{f['k'] / d['k']:.3f}" if d else "-")
                     + f" | {fmt(r['sampled_raw'].get(c))} | {fmt(r['dem_interior'].get(c))} |")
    for key, name in (("k_f_of_z_sampled", "sampled"), ("k_f_of_z_dem_kept", "DEM, same grains")):
        if key in r:
            ln = r[key]
            lines.append(f"\nk_f(z) slope, {name} (block-normalised): {ln['slope']:.3f}"
                         f"({ln['slope_err']:.3f}) [chi^2/dof {ln['chi2']:.1f}/{ln['dof']}]")
    return lines


def parser():
    ap = argparse.ArgumentParser(prog="granular-ensembles cluster-tiles", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--packing", required=True, type=packing_folder, help="packing folder")
    ap.add_argument("--out", default="results/cluster_tiles", help="output folder (default: %(default)s)")
    ap.add_argument("--core-grains", type=at_least(1, "core grains"), default=125,
                    help="target grains per tile's core (default: %(default)s)")
    ap.add_argument("--buffer", type=at_least(0, "buffer contact steps"), default=4,
                    help="contact steps of halo around each core (default: %(default)s)")
    ap.add_argument("--samples", type=at_least(2 * CHAINS * 10), default=1200,
                    help="billiard paths a tile, both chains (default: %(default)s)")
    ap.add_argument("--burn", type=at_least(0), default=100, help="burn-in per chain (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=1, help="random seed (default: %(default)s)")
    ap.add_argument("--cache-gb", type=float, default=None,
                    help="a tile's column cache (default: a quarter of the memory)")
    ap.add_argument("--tiles", type=at_least(1, "tiles"), default=None,
                    help="run only the first K tiles (a trial; default: all)")
    return ap


def main(argv=None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    if args.cache_gb is not None and not args.cache_gb > 0:
        ap.error("--cache-gb must be > 0")
    cache_bytes = None if args.cache_gb is None else int(args.cache_gb * 1e9)
    os.makedirs(args.out, exist_ok=True)
    r = run_tiles(args.packing, args.out, args.core_grains, args.buffer, args.samples, args.burn,
                  args.seed, cache_bytes, args.tiles)
    lines = report_lines(r)
    with open(os.path.join(args.out, "cluster_tiles.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    np.savez_compressed(os.path.join(args.out, "cluster_tiles_samples.npz"), ids=r["_ids"],
                        p=r["_p"].astype(np.float32), tile=r["_tile"])
    write_json_atomic(os.path.join(args.out, "cluster_tiles.json"),
                      {"result": {k: v for k, v in r.items() if not k.startswith("_")},
                       "provenance": provenance(**vars(args))})
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
