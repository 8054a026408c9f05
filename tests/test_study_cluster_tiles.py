"""studies.cluster_tiles: the tiling, one tile's samples, and a resumable run."""
import json
import os

import numpy as np
import pytest

import dem_reference
from ensembles.errors import InvalidInputError
from ensembles.forces.contact_network import grow_shells, select_shells
from studies import cluster_tiles, data
from studies.cluster_fne import centre_grain


@pytest.fixture(scope="module")
def packed():
    return data.analysed(dem_reference.reference(55.5))


def _neighbours(pairs):
    nbr = {}
    for a, b in pairs:
        nbr.setdefault(int(a), set()).add(int(b))
        nbr.setdefault(int(b), set()).add(int(a))
    return nbr


def test_grow_shells_is_a_breadth_first_search_through_the_allowed_grains(packed):
    pk, table = packed
    seed = centre_grain(pk, table)
    within = table.select(rattler=False).id
    nbr = _neighbours(pk.pairs[np.isin(pk.pairs, within).all(axis=1)])
    have, frontier = {seed}, {seed}
    for _ in range(3):
        frontier = {h for g in frontier for h in nbr.get(g, ())} - have
        have |= frontier
    assert grow_shells(pk, [seed], 3, within=within).tolist() == sorted(have)
    assert select_shells(pk, seed, 3).tolist() == grow_shells(pk, [seed], 3).tolist()
    assert grow_shells(pk, [seed], 0).tolist() == [seed]


def test_tiles_partition_the_targets_and_hold_each_core_s_buffer(packed):
    pk, table = packed
    targets = grow_shells(pk, [centre_grain(pk, table)], 7, within=table.select(rattler=False).id)
    buffer = 2
    tiles = cluster_tiles.plan_tiles(pk, targets, 60, buffer)
    cores = np.concatenate([t.core for t in tiles])
    assert len(tiles) > 3 and np.array_equal(np.sort(cores), np.sort(targets))   # disjoint, covering
    nbr = _neighbours(pk.pairs[np.isin(pk.pairs, targets).all(axis=1)])
    for t in tiles:
        # by a search of its own: the grains within `buffer` steps (through the targets) of the
        # core, so a core grain lies >= buffer steps inside the tile's cut
        ball, frontier = set(t.core.tolist()), set(t.core.tolist())
        for _ in range(buffer):
            frontier = {h for g in frontier for h in nbr.get(g, ())} - ball
            ball |= frontier
        assert set(t.grains.tolist()) == ball and set(t.grains) <= set(targets)


@pytest.mark.parametrize("kw, match", [({"core_grains": 0}, "core_grains"), ({"buffer": -1}, "buffer"),
                                       ({"targets": []}, "no target grains")])
def test_bad_tiling_arguments_are_refused(packed, kw, match):
    pk, table = packed
    args = {"targets": table.select(interior=True, rattler=False).id, "core_grains": 100, "buffer": 2}
    args.update(kw)
    with pytest.raises(InvalidInputError, match=match):
        cluster_tiles.plan_tiles(pk, **args)


def test_a_tile_keeps_its_core_s_inner_grains_with_their_own_samples(packed):
    """A tile's kept grains are inner non-rattlers of its core, and their samples are the
    columns of exactly those grains in the tile's cluster sampled directly (no column mixed up);
    the sampled mean pressure follows the DEM's grain by grain."""
    pk, table = packed
    from studies.cluster_fne import inner_nonrattlers, sample_cluster
    targets = grow_shells(pk, [centre_grain(pk, table)], 6, within=table.select(rattler=False).id)
    tiles = cluster_tiles.plan_tiles(pk, targets, 80, 2)
    tile = max(tiles, key=lambda t: t.core.size)
    assert 0 < tile.core.size < tile.grains.size
    alpha = 1.0 / 2.3e-3
    r = cluster_tiles.sample_tile(pk, table, tile, alpha, 200, seed=5)
    cl, s, _ = sample_cluster(pk, tile.grains, "free", alpha, 200, 5, 2, "billiard")
    ok, _ = inner_nonrattlers(cl, table)
    ids = np.asarray(cl.grain_ids)
    want = ok & np.isin(ids, tile.core)
    assert r["ids"].size > 5 and np.array_equal(r["ids"], ids[want])
    np.testing.assert_array_equal(r["p"], s.grain_pressure[:, want].astype(np.float32))
    assert np.array_equal(np.sort(np.concatenate([r["ids"], r["dropped"]])), tile.core)
    dem = table.pressure[pk.rows(r["ids"])]
    # 0.86-0.95 on such clusters (test_study_cluster_fne); a mixed-up grain order gives ~0 +- 0.2
    assert np.corrcoef(dem, r["p"].mean(axis=0))[0, 1] > 0.5
    assert r["depth"].min() >= 1 and np.all(r["ess"] > 10) and np.all(np.isfinite(r["rhat"]))


def test_a_run_resumes_its_tiles_and_refuses_another_plan(tmp_path):
    folder = str(dem_reference.reference(55.5))
    argv = ["--packing", folder, "--out", str(tmp_path), "--core-grains", "125", "--buffer", "1",
            "--samples", "200", "--burn", "20", "--tiles", "1"]
    assert cluster_tiles.main(argv) == 0
    tile = tmp_path / "tiles" / "tile_00000.npz"
    first, stamp = json.load(open(tmp_path / "cluster_tiles.json"))["result"], os.stat(tile).st_mtime_ns
    assert cluster_tiles.main(argv) == 0                      # resumed: the tile is read, not rerun
    again = json.load(open(tmp_path / "cluster_tiles.json"))["result"]
    assert os.stat(tile).st_mtime_ns == stamp and again["sampled"] == first["sampled"]
    assert first["tiles_run"] == 1 and first["kept_grains"] > 0 and first["min_depth"] >= 1
    assert set(first["k_over_dem"]) <= set(first["dem_kept"]) and first["sampled_raw"]
    assert "Buffered tiles" in (tmp_path / "cluster_tiles.md").read_text()
    with pytest.raises(InvalidInputError, match="another plan"):
        cluster_tiles.main(argv[:7] + ["2"] + argv[8:])


def test_block_normalisation_divides_out_each_tile_s_scale():
    """Two tiles drawing one law at scales 1 and 3: normalised, the pooled shape is the law's
    (k = 4), not the mixture's (k = 64/36 ~ 1.8), and the scales are reported."""
    from studies.cluster_fne import pooled_class_fits
    rng = np.random.default_rng(3)
    a, b = rng.gamma(4.0, 1.0, size=(2000, 50)), 3.0 * rng.gamma(4.0, 1.0, size=(2000, 50))
    p, scale = cluster_tiles.block_normalised([a, b])
    fit = pooled_class_fits(p, np.full(100, 4), chains=2)[4]
    raw = pooled_class_fits(np.concatenate([a, b], axis=1), np.full(100, 4), chains=2)[4]
    assert abs(fit["k"] - 4.0) < 5 * fit["k_err"] and raw["k"] < 2.5
    assert scale == pytest.approx([0.5, 1.5], rel=0.02)


def test_samples_that_do_not_split_into_batches_and_tiles_without_grains_are_refused(packed, tmp_path):
    pk, table = packed
    with pytest.raises(InvalidInputError, match="multiple of 20"):
        cluster_tiles.run_tiles(dem_reference.reference(55.5), str(tmp_path), samples=1210)
    assert not (tmp_path / "tiles").exists()                  # refused before anything is sampled
    empty = {"ids": np.zeros(0, np.int64), "p": np.zeros((200, 0), np.float32)}
    with pytest.raises(InvalidInputError, match="none of the 2 tiles run kept a grain"):
        cluster_tiles.pooled([empty, empty], pk, table, table, 1.0, {}, 0.0)


def test_a_cache_size_that_is_not_positive_is_refused(capsys):
    with pytest.raises(SystemExit):
        cluster_tiles.main(["--packing", str(dem_reference.reference(55.5)), "--cache-gb", "0"])
    assert "--cache-gb must be > 0" in capsys.readouterr().err
