"""The billiard sampler (ensembles.forces.samplers.billiard): chord kernel, law, constraints, resume."""
from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest

from ensembles.errors import InvalidInputError
from ensembles.forces import Cluster, SingleGrain, random_grain
from ensembles.forces.samplers import billiard, billiard_cache, chains
from ensembles.forces.samplers.hit_and_run import HitAndRunOptions
from ensembles.forces.barrier_metric import constraint_rows
from ensembles.kernels.billiard import component_major, first_exit
from stat_checks import assert_cluster_law
from test_cluster import fcc_ball, two_grains


def _inside(cone, x):
    f, t = x[:cone.z], x[cone.z:].reshape(cone.z, -1)
    return np.all(f >= 0) and (not cone.frictional or
                               np.all(np.sum(t ** 2, axis=1) <= (cone.mu * f) ** 2))


@pytest.mark.parametrize("d,mu", [(3, 0.5), (2, 0.3), (3, 0.0)])
def test_first_exit_is_where_the_line_leaves_the_cones(d, mu):
    """Against bisection on the membership test, for random directions from an interior point
    (the kernel's component-major layout); a point on a cone's boundary moving inward is not
    stopped there (``last``); rays that stay inside (a cone's own axis) never leave."""
    g = SingleGrain(random_grain(6 if d == 3 else 5, d=d, rng=np.random.default_rng(2)), mu=mu)
    cone, x = g.cone, g.interior.x
    width = d if mu > 0 else 1
    perm, out = component_major(cone.z, width), np.empty(cone.z)

    def exit_(x, u, last=-1):
        return first_exit(x[perm], u[perm], cone.z, width, mu, last, out)
    rng = np.random.default_rng(3)
    for _ in range(20):
        u = rng.standard_normal(cone.m)
        s, j = exit_(x, u)
        assert 0 < s < np.inf and 0 <= j < cone.z
        assert _inside(cone, x + (1 - 1e-9) * s * u) and not _inside(cone, x + (1 + 1e-6) * s * u)
        # from the hit point back along -u (its cone taken as active): the whole chord
        behind, _ = exit_(x, -u)
        back, _ = exit_(x + s * u, -u, j)
        assert back == pytest.approx(s + behind, rel=1e-9)
    axis = np.zeros(cone.m)
    axis[:cone.z] = 1.0                       # every f grows, tau fixed: inside for ever
    assert exit_(x, axis) == (np.inf, -1)


@pytest.fixture()
def short_burn():
    return billiard.BilliardOptions(rounds=2)


@pytest.mark.parametrize("mu,n", [(0.5, 2000), pytest.param(0.0, 3000, marks=pytest.mark.slow)])
def test_billiard_same_law_as_dense_factorised(mu, n):
    """4 fcc grains, free boundaries: per-grain shares p_i / P and slice ratios f_j / P against
    the dense factorised chain (P ~ Gamma(dof) is drawn apart: not tested); no path refused."""
    assert_same_law_as_factorised(mu, n, billiard.BilliardOptions())


def test_billiard_float32_columns_same_law():
    """The projector's columns cached in float32 (half the memory and the bytes read per
    reflection): the same law tests as float64."""
    assert_same_law_as_factorised(0.5, 2000, billiard.BilliardOptions(cache_dtype="float32"))


def assert_same_law_as_factorised(mu, n, options):
    kw = dict(grains=[1, 2, 3, 4], mu=mu)
    cl = Cluster.from_packing(fcc_ball(), basis="sparse", **kw)
    dense = Cluster.from_packing(fcc_ball(), basis="dense", **kw)
    a = cl.sample(1.0, n, seed=5, chains=2, method="billiard", options=options)
    b = dense.sample(1.0, 20000, seed=6, chains=2, method="factorised")
    assert a.method == "billiard" and cl.dof == dense.dof
    assert all(c["rejected"] == 0 and c["reflections_per_step"] > 1 for c in a.ess["billiard_chains"])
    assert_cluster_law(a, b, grains=(0, 2), contacts=(0, 5))


@pytest.mark.slow
def test_billiard_two_grains_dense_basis():
    """Only the balance rows are used: a dense-basis cluster runs it too."""
    cl = Cluster.from_packing(two_grains(5), grains=[1, 2], mu=0.5, basis="dense")
    a = cl.sample(1.0, 3000, seed=1, chains=2, method="billiard")
    b = cl.sample(1.0, 20000, seed=2, chains=2, method="factorised")
    assert_cluster_law(a, b, contacts=(0, 4))


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_billiard_keeps_every_sample_balanced_and_in_its_cones(short_burn, dtype):
    """13 grains: every kept network balances every grain to 1e-9 (relative) and lies in the
    friction cones (float32 columns too: each path's end is projected back onto the slice);
    the metric is re-estimated in burn-in and then fixed."""
    cl = Cluster.from_packing(fcc_ball(), grains=list(range(1, 14)), mu=0.5, basis="sparse")
    options = dataclasses.replace(short_burn, cache_dtype=dtype)
    out = cl.sample(1.0, 200, seed=2, chains=2, method="billiard", options=options, burn=30)
    assert all(c["max_reflections"] < short_burn.max_reflections_burn for c in out.ess["billiard_chains"])
    x = np.concatenate([out.normal, np.einsum("cak,nca->nck", cl.cone.tangents, out.tangential)
                        .reshape(len(out.normal), -1)], axis=1)
    rel = np.abs(cl.cone.A @ x.T) / np.maximum(abs(cl.cone.A) @ np.abs(x.T), 1e-300)
    assert rel.max() < 1e-9
    assert np.all(np.linalg.norm(out.tangential, axis=2) <= 0.5 * out.normal * (1 + 1e-9) + 1e-12)
    assert np.std(cl.mixing_values(out)[:, 0]) > 0


def test_billiard_same_seed_same_samples(short_burn):
    cl = Cluster.from_packing(fcc_ball(), grains=list(range(1, 14)), mu=0.5, basis="sparse")
    a = cl.sample(1.0, 20, seed=9, method="billiard", options=short_burn, burn=8)
    b = cl.sample(1.0, 20, seed=9, method="billiard", options=short_burn, burn=8)
    assert np.array_equal(a.normal, b.normal) and np.array_equal(a.tangential, b.tangential)
    c = cl.sample(1.0, 20, seed=9, method="billiard", options=short_burn, burn=8, total_pressure=3.0)
    np.testing.assert_allclose(c.pressure, 3.0)


def test_billiard_refuses_what_it_cannot_sample():
    g = SingleGrain(random_grain(6, rng=np.random.default_rng(1)), mu=0.5)
    with pytest.raises(InvalidInputError, match="billiard sampler is for clusters"):
        g.sample(1.0, 10, method="billiard")
    pk = fcc_ball()
    cl = Cluster.from_packing(pk, grains=[1, 2, 3, 4], mu=0.5)
    with pytest.raises(InvalidInputError, match="the billiard sampler takes a BilliardOptions"):
        cl.sample(1.0, 10, method="billiard", options=HitAndRunOptions(direction="gaussian"))
    s = cl.sample(1.0, 50, seed=1, method="rounded")
    from test_cluster import _with_dem_forces
    fixed = Cluster.from_packing(_with_dem_forces(pk, cl, (s.normal[-1], s.tangential[-1])),
                                 grains=[1, 2, 3, 4], mu=0.5, boundary="stress")
    with pytest.raises(InvalidInputError, match="free-boundary clusters"):
        fixed.sample(1.0, 10, method="billiard")


@pytest.mark.parametrize("cached", [None, 3])
def test_billiard_checkpoint_resumes_to_the_same_samples(tmp_path, monkeypatch, short_burn, cached):
    """Killed during burn-in (metric half adapted) and again while sampling, the run resumes from
    its checkpoint and ends with the samples of an uninterrupted run; with the projector's
    columns cached for every contact, or for only 3 (the resumed chain caches the same 3). Its
    sampling seconds include the killed runs' (each of their saved steps took >= 20 ms)."""
    cl = Cluster.from_packing(fcc_ball(), grains=[1, 2, 3, 4], mu=0.5, basis="sparse")
    options = dataclasses.replace(short_burn, cache_bytes=None if cached is None
                                  else 8 * cl.cone.m * 3 * cached)
    kw = dict(seed=3, chains=2, method="billiard", options=options, burn=40)
    full = cl.sample(1.0, 40, **kw)
    path = tmp_path / "run.npz"
    monkeypatch.setattr(chains, "CHECKPOINT_SECONDS", 0.0)      # save after every path
    step = billiard.BilliardChain.step
    # chain 0's burn-in after its first re-rounding (at 15 paths); then, counted from the
    # resumed step 19, chain 1's fifth sample (chain 0: 60 steps, chain 1: 40 burn-in + 20)
    for die_at in (20, 86):
        calls = {"n": 0}

        def dying_step(self, rng, adapt=False):
            calls["n"] += 1
            if calls["n"] == die_at:
                raise KeyboardInterrupt
            time.sleep(0.02)
            return step(self, rng, adapt)
        monkeypatch.setattr(billiard.BilliardChain, "step", dying_step)
        with pytest.raises(KeyboardInterrupt):
            cl.sample(1.0, 40, checkpoint=path, **kw)
    monkeypatch.setattr(billiard.BilliardChain, "step", step)
    t0 = time.perf_counter()
    resumed = cl.sample(1.0, 40, checkpoint=path, **kw)
    last = time.perf_counter() - t0
    assert np.array_equal(resumed.normal, full.normal)
    assert resumed.ess["billiard_chains"] == full.ess["billiard_chains"]
    killed_steps = 19 + 85                  # saved before each KeyboardInterrupt
    # the killed runs' saved seconds are counted (not a timing test: the sleeps bound them below)
    assert resumed.seconds >= 0.02 * killed_steps and resumed.seconds > last, (resumed.seconds, last)
    # a finished checkpoint read again: its chains' restarts (slowed here) are no sampling time
    restart = billiard.BilliardChain.restart
    monkeypatch.setattr(billiard.BilliardChain, "restart",
                        lambda self, *a: (time.sleep(0.2), restart(self, *a))[1])
    again = cl.sample(1.0, 40, checkpoint=path, **kw)
    assert np.array_equal(again.normal, full.normal)
    assert again.seconds <= resumed.seconds + 0.05, (again.seconds, resumed.seconds)
    with pytest.raises(InvalidInputError, match="belongs to another run"):
        cl.sample(1.0, 40, checkpoint=path, **{**kw, "seed": 4})


def test_auto_picks_billiard_on_free_and_rhmc_on_prescribed_sparse_clusters():
    pk, grains = fcc_ball(), list(range(1, 14))
    free = Cluster.from_packing(pk, grains=grains, mu=0.5, basis="sparse")
    assert free.method_for() == "billiard" and free.method_for("rhmc") == "rhmc"
    s = Cluster.from_packing(pk, grains=grains, mu=0.5).sample(1.0, 50, seed=1, method="rounded")
    from test_cluster import _with_dem_forces
    stress = Cluster.from_packing(_with_dem_forces(pk, free, (s.normal[-1], s.tangential[-1])),
                                  grains=grains, mu=0.5, boundary="stress", basis="sparse")
    assert stress.method_for() == "rhmc"
    with pytest.raises(InvalidInputError, match="free-boundary clusters"):
        stress.method_for("billiard")


def test_billiard_without_burn_in_keeps_the_burn_in_cap():
    cl = Cluster.from_packing(fcc_ball(), grains=[1, 2, 3, 4], mu=0.5, basis="sparse")
    out = cl.sample(1.0, 10, seed=1, method="billiard", burn=0)
    assert out.ess["billiard_chains"][0]["max_reflections"] == billiard.BilliardOptions().max_reflections_burn


@pytest.mark.parametrize("mu", [0.5, 0.0])
def test_billiard_cache_size_changes_only_round_off(monkeypatch, mu):
    """Reflections from cached projector columns (all contacts filled at once in block solves or
    one at a time at their first reflection, a few, none: one projection per reflection) give
    the same path to round-off (before the billiard's chaos amplifies it)."""
    cl = Cluster.from_packing(fcc_ball(), grains=list(range(1, 14)), mu=mu, basis="sparse")
    width = 3 if mu > 0 else 1
    runs = []
    for contacts, prefill in ((None, True), (None, False), (5, True), (0, True)):
        options = billiard.BilliardOptions(
            cache_bytes=None if contacts is None else 8 * cl.cone.m * width * contacts,
            prefill=prefill, fill_batch=4)
        runs.append(cl.sample(1.0, 3, seed=4, chains=1, method="billiard", burn=1, options=options))
    assert runs[0].ess["billiard_chains"][0]["reflections_per_step"] > 5
    for other in runs[1:]:
        np.testing.assert_allclose(other.normal, runs[0].normal, rtol=1e-6)
        assert other.ess["billiard_chains"] == runs[0].ess["billiard_chains"]


def test_partial_cache_gives_slots_to_contacts_hit_twice(monkeypatch):
    """A cache smaller than the cluster fills a contact's slot at its second reflection (first-come
    slots went to whatever the first path hit); a complete cache without prefill fills at the
    first."""
    cl = Cluster.from_packing(fcc_ball(), grains=list(range(1, 14)), mu=0.5, basis="sparse")
    start = constraint_rows(cl)[3][0]
    blocks = billiard.dikin_blocks(cl.cone, start)
    for slots, admit in ((8, 2), (cl.cone.z, 1)):
        options = billiard.BilliardOptions(cache_bytes=8 * cl.cone.m * 3 * slots, prefill=False)
        chain = billiard.BilliardChain(cl.cone, start, blocks, 5.0 * np.sqrt(cl.dof), 0, options)
        rng = np.random.default_rng(2)
        for _ in range(6):
            chain.step(rng)
        assigned = chain.cache.assigned >= 0
        assert 0 < assigned.sum() <= slots
        assert np.all(chain.cache.misses[assigned] >= admit)
        if admit > 1:     # contacts reflected once, no slot
            assert np.any((chain.cache.misses == 1) & ~assigned)



def test_cache_in_huge_pages_gives_the_same_samples():
    """The column cache in memory advised for huge pages (as large caches get it) is an ordinary
    writable array, and the samples are bitwise those with np.empty's memory."""
    a = billiard_cache.huge_empty((3, 5, 2), min_bytes=0)
    a[:] = 1.5
    assert a.shape == (3, 5, 2) and a.flags.writeable and a.flags.c_contiguous and a.sum() == 45
    cl = Cluster.from_packing(fcc_ball(), grains=list(range(1, 14)), mu=0.5, basis="sparse")
    huge = billiard_cache.huge_empty
    runs = []
    for small in (False, True):
        billiard_cache.huge_empty = (lambda shape, min_bytes=0, **kw: huge(shape, 0, **kw)) if small else huge
        try:
            runs.append(cl.sample(1.0, 20, seed=7, chains=2, method="billiard", burn=10))
        finally:
            billiard_cache.huge_empty = huge
    assert np.array_equal(runs[0].normal, runs[1].normal)


def test_chains_in_processes_give_the_sequential_samples(tmp_path, short_burn):
    """workers=2: each chain in its own process, bitwise the samples and summaries of the chains
    run one after the other; with a checkpoint, the file it leaves resumes (finished: no steps)
    to the same samples, sequentially or in processes."""
    cl = Cluster.from_packing(fcc_ball(), grains=[1, 2, 3, 4], mu=0.5, basis="sparse")
    kw = dict(seed=3, chains=2, method="billiard", burn=20)
    one = cl.sample(1.0, 30, options=short_burn, **kw)
    par = dataclasses.replace(short_burn, workers=2)
    two = cl.sample(1.0, 30, options=par, **kw)
    assert np.array_equal(one.normal, two.normal) and np.array_equal(one.tangential, two.tangential)
    assert one.ess["billiard_chains"] == two.ess["billiard_chains"]
    path = tmp_path / "run.npz"
    saved = cl.sample(1.0, 30, options=par, checkpoint=path, **kw)
    assert np.array_equal(saved.normal, one.normal)
    for options in (short_burn, par):
        again = cl.sample(1.0, 30, options=options, checkpoint=path, **kw)
        assert np.array_equal(again.normal, one.normal)
        assert again.ess["billiard_chains"] == one.ess["billiard_chains"]
    with pytest.raises(InvalidInputError, match="workers"):
        billiard.BilliardOptions(workers=0)


@pytest.mark.parametrize("mu", [0.5, 0.0])
def test_unit_columns_are_the_projections_of_unit_vectors(mu):
    """NullProjector.unit_columns (one block solve) against project() of each unit vector, and
    a prefilled cache against the one-contact fills."""
    cl = Cluster.from_packing(fcc_ball(), grains=list(range(1, 14)), mu=mu, basis="sparse")
    start = constraint_rows(cl)[3][0]
    blocks = billiard.dikin_blocks(cl.cone, start)
    chain = billiard.BilliardChain(cl.cone, start, blocks, 1.0, 0, billiard.BilliardOptions())
    rows = np.array([0, 3, cl.cone.m - 1, 7])
    e = np.zeros((cl.cone.m, len(rows)))
    e[rows, np.arange(len(rows))] = 1.0
    np.testing.assert_allclose(chain.proj.unit_columns(rows), chain.proj.project(e), atol=1e-13)
    assert chain.cache.fills == cl.cone.z and np.all(chain.cache.slot_of == np.arange(cl.cone.z))
    lazy = billiard.BilliardChain(cl.cone, start, blocks, 1.0, 0,
                                  billiard.BilliardOptions(prefill=False))
    assert lazy.cache.fills == 0 and np.all(lazy.cache.slot_of < 0)
    for j in (0, cl.cone.z - 1):
        lazy.cache.fill(j, j)
        np.testing.assert_allclose(chain.cache.columns[j], lazy.cache.columns[j], atol=1e-13)
        np.testing.assert_allclose(chain.cache.pjj[j], lazy.cache.pjj[j], atol=1e-13)


def test_cache_dtype_is_checked():
    with pytest.raises(InvalidInputError, match="cache_dtype must be"):
        billiard.BilliardOptions(cache_dtype="float16")
    with pytest.raises(InvalidInputError, match="fill_batch must be"):
        billiard.BilliardOptions(fill_batch=0)


def test_shared_metric_same_law_one_fill_per_metric(monkeypatch):
    """share_metric: the chains pool their burn-in windows into one metric and share its
    projector and cache (threads). The same law tests; 3 metrics (start + 2 re-roundings) cost 3
    fills of every column for the 2 chains, not 6."""
    fills = {"n": 0}
    fill_all = billiard_cache.ColumnCache.fill_all

    def counted(self):
        fills["n"] += 1
        return fill_all(self)
    monkeypatch.setattr(billiard_cache.ColumnCache, "fill_all", counted)
    assert_same_law_as_factorised(0.5, 2000, billiard.BilliardOptions(share_metric=True,
                                                                      workers=2))
    assert fills["n"] == 1 + billiard.BilliardOptions().rounds


def _half_cache(cl, dtype="float64"):
    """cache_bytes for the columns of half a cluster's contacts."""
    return np.dtype(dtype).itemsize * cl.cone.m * cl.cone.d * (cl.cone.z // 2)


def test_shared_metric_with_a_partial_cache_same_law(monkeypatch):
    """share_metric with a cache for half the contacts: the hottest are cached, the others
    reflect by a projection (both happen), and the law tests pass as with every column."""
    calls = {"admit": 0, "here": 0}
    admit, here = billiard_cache.ColumnCache.admit_hottest, billiard.BilliardChain._reflect_here

    def counted_admit(self, hits):
        calls["admit"] += 1
        return admit(self, hits)

    def counted_here(self, x, u, j):
        calls["here"] += 1
        return here(self, x, u, j)
    monkeypatch.setattr(billiard_cache.ColumnCache, "admit_hottest", counted_admit)
    monkeypatch.setattr(billiard.BilliardChain, "_reflect_here", counted_here)
    cl = Cluster.from_packing(fcc_ball(), grains=[1, 2, 3, 4], mu=0.5, basis="sparse")
    options = billiard.BilliardOptions(share_metric=True, workers=2, cache_bytes=_half_cache(cl))
    assert 0 < options.cache_slots(cl.cone) < cl.cone.z
    assert_same_law_as_factorised(0.5, 2000, options)
    assert calls["admit"] > 0 and calls["here"] > 0


def test_admit_hottest_takes_the_most_hit_uncached_contacts():
    """The free slots go to the uncached contacts of most hits, ties to the lower index, never
    to a contact not hit; the filled columns are those of a fill one at a time."""
    cl = Cluster.from_packing(fcc_ball(), grains=[1, 2, 3, 4], mu=0.5, basis="sparse")
    start = constraint_rows(cl)[3][0]
    blocks = billiard.dikin_blocks(cl.cone, start)
    z = cl.cone.z
    opt = billiard.BilliardOptions(cache_bytes=8 * cl.cone.m * 3 * 3)          # three slots
    chain = billiard.BilliardChain(cl.cone, start, blocks, 1.0, 0, opt)
    assert chain.cache.used == 0 and chain.cache.slots == 3
    hits = np.zeros(z, dtype=np.int64)
    hits[[4, 7, 9]] = [5, 5, 1]
    hits[2] = 7
    assert chain.cache.admit_hottest(hits) == 3
    assert list(np.flatnonzero(chain.cache.slot_of >= 0)) == [2, 4, 7]
    assert chain.cache.slot_of[2] == 0 and chain.cache.slot_of[4] == 1 and chain.cache.slot_of[7] == 2
    assert chain.cache.admit_hottest(hits) == 0                                    # full
    lazy = billiard.BilliardChain(cl.cone, start, blocks, 1.0, 0, opt)
    lazy.cache.fill(7, 0)
    np.testing.assert_allclose(chain.cache.columns[2], lazy.cache.columns[0], atol=1e-13)
    np.testing.assert_allclose(chain.cache.pjj[2], lazy.cache.pjj[0], atol=1e-13)
    few = billiard.BilliardChain(cl.cone, start, blocks, 1.0, 0, opt)
    only = np.zeros(z, dtype=np.int64)
    only[5] = 1
    assert few.cache.admit_hottest(only) == 1 and few.cache.used == 1                  # none not hit


def test_refill_repeats_the_admissions_bitwise():
    """A restart's refill solves the columns in the same groups as the run did (a block
    solve's last bits depend on how many columns it holds): cache and P_jj bitwise equal
    after two admissions; a fresh chain restarted from the state refills them the same."""
    cl = Cluster.from_packing(fcc_ball(), grains=[1, 2, 3, 4], mu=0.5, basis="sparse")
    start = constraint_rows(cl)[3][0]
    blocks = billiard.dikin_blocks(cl.cone, start)
    z = cl.cone.z
    opt = billiard.BilliardOptions(cache_bytes=_half_cache(cl) * 2 - 8 * cl.cone.m * 3)
    chain = billiard.BilliardChain(cl.cone, start, blocks, 1.0, 0, opt)
    assert 3 < chain.cache.slots < z
    first, second = np.zeros(z, dtype=np.int64), np.zeros(z, dtype=np.int64)
    first[:3] = 1
    second[3:] = np.arange(z - 3) + 1
    assert chain.cache.admit_hottest(first) == 3
    assert chain.cache.admit_hottest(second) == chain.cache.slots - 3
    assert chain.cache.groups == [3, chain.cache.slots - 3]
    cache, pjj = chain.cache.columns[:chain.cache.slots].copy(), chain.cache.pjj[:chain.cache.slots].copy()
    state = chain.state()
    chain.cache.refill()
    assert np.array_equal(chain.cache.columns[:chain.cache.slots], cache)
    assert np.array_equal(chain.cache.pjj[:chain.cache.slots], pjj)
    again = billiard.BilliardChain(cl.cone, start, None, 1.0, 0, opt)
    again.restart(start, state)
    again.cache.refill()
    assert np.array_equal(again.cache.assigned, chain.cache.assigned)
    assert np.array_equal(again.cache.columns[:chain.cache.slots], cache)
    assert np.array_equal(again.cache.pjj[:chain.cache.slots], pjj)


@pytest.mark.parametrize("partial", [False, True])
def test_shared_metric_threads_and_checkpoints_give_the_same_samples(tmp_path, monkeypatch,
                                                                     short_burn, partial):
    """share_metric with 1 or 2 threads: bitwise the same samples; killed during burn-in and
    again while sampling, a checkpointed run resumes to them; with a cache for every contact
    and one for half of them (its contacts chosen at points that do not depend on the threads);
    without prefill it is refused."""
    cl = Cluster.from_packing(fcc_ball(), grains=[1, 2, 3, 4], mu=0.5, basis="sparse")
    kw = dict(seed=3, chains=2, method="billiard", burn=20)
    if partial:
        short_burn = dataclasses.replace(short_burn, cache_bytes=_half_cache(cl))
    one = cl.sample(1.0, 30, options=dataclasses.replace(short_burn, share_metric=True), **kw)
    par = dataclasses.replace(short_burn, share_metric=True, workers=2)
    two = cl.sample(1.0, 30, options=par, **kw)
    assert np.array_equal(one.normal, two.normal) and np.array_equal(one.tangential, two.tangential)
    assert one.ess["billiard_chains"] == two.ess["billiard_chains"]
    plain = cl.sample(1.0, 30, options=short_burn, **kw)
    assert not np.array_equal(plain.normal, one.normal)           # pooled adaptation: another chain
    path = tmp_path / "run.npz"
    monkeypatch.setattr(chains, "CHECKPOINT_SECONDS", 0.0)
    step = billiard.BilliardChain.step
    for die_at in (20, 50):   # burn-in (saved at its first re-rounding, 7 paths each), sampling
        calls = {"n": 0}

        def dying_step(self, rng, adapt=False):
            calls["n"] += 1
            if calls["n"] == die_at:
                raise KeyboardInterrupt
            return step(self, rng, adapt)
        monkeypatch.setattr(billiard.BilliardChain, "step", dying_step)
        with pytest.raises(KeyboardInterrupt):
            cl.sample(1.0, 30, options=par, checkpoint=path, **kw)
    monkeypatch.setattr(billiard.BilliardChain, "step", step)
    resumed = cl.sample(1.0, 30, options=par, checkpoint=path, **kw)
    assert np.array_equal(resumed.normal, one.normal)
    assert resumed.ess["billiard_chains"] == one.ess["billiard_chains"]
    with pytest.raises(InvalidInputError, match="share_metric needs prefill"):
        cl.sample(1.0, 30, options=dataclasses.replace(par, prefill=False), **kw)
    with pytest.raises(InvalidInputError, match="share_metric"):
        billiard.BilliardOptions(share_metric=1)


@pytest.mark.parametrize("width", [2, 3])
def test_exit_times_at_round_off_cases(width):
    """A contact whose velocity is zero never leaves (a balance-fixed force); a ray down a cone's
    axis leaves at the apex, s = f / |b|; one at the apex moving towards the other nappe leaves
    at once; one moving into the cone from the apex never."""
    from ensembles.kernels.billiard import exit_times
    z, mu = 4, 0.5
    x = np.zeros(z * width)
    u = np.zeros(z * width)
    x[:z] = [1.0, 2.0, 0.0, 0.0]            # f; tau = 0: on the axes, contacts 2, 3 at the apex
    u[:z] = [0.0, -0.5, -1.0, 1.0]          # contact 0 still; 1 down its axis; 2, 3 at the apex
    out = np.empty(z)
    exit_times(x, u, z, width, mu, out)
    assert out[0] == np.inf and out[1] == pytest.approx(4.0) and out[2] == 0.0 and out[3] == np.inf


def test_study_shares_the_metric_with_a_full_or_partial_cache():
    """studies.cluster_fne's billiard settings: float32 columns, one metric and one cache
    shared by the chains in threads, also where the cache holds only some contacts."""
    from studies.cluster_fne import billiard_options
    cl = Cluster.from_packing(fcc_ball(), grains=[1, 2, 3, 4], mu=0.5, basis="sparse")
    roomy = billiard_options(cl, None, 2)
    assert roomy.share_metric and roomy.workers == 2 and roomy.cache_dtype == "float32"
    assert roomy.cache_slots(cl.cone) == cl.cone.z
    small = billiard_options(cl, 4 * cl.cone.m * 3 * 2, 2)      # two contacts' columns
    assert small.share_metric and small.workers == 2 and small.cache_slots(cl.cone) == 2


def test_hit_and_run_chords_end_where_billiard_rays_leave():
    """One cone, two readings: a hit-and-run chord's upper end (``soc_interval``) is where the
    billiard's ray leaves (``exit_time``), and its lower end where the reversed ray leaves, on
    random lines through points inside the cone and in the round-off case where g rises towards
    the other nappe (a line through the apex: the end is where f reaches 0, not the point itself)."""
    from ensembles.kernels.cone import exit_time, soc_interval
    rng = np.random.default_rng(5)
    mu = 0.5
    cases = [(0.1, 0.01, 0.0, 1.0, -1.0), (0.1, -0.01, 0.0, 1.0, 1.0)]   # round-off: g rises
    for _ in range(2000):
        f = rng.uniform(0.1, 2.0)
        tau = rng.standard_normal(2)
        tau *= mu * f * rng.uniform(0.0, 0.99) / np.linalg.norm(tau)
        b, du = rng.standard_normal(), rng.standard_normal(2)
        cases.append((mu * mu * b * b - du @ du, mu * mu * f * b - tau @ du,
                      mu * mu * f * f - tau @ tau, f, b))
    for a, h, c, f, b in cases:
        lo, hi = soc_interval(a, h, c, f, b, -np.inf, np.inf)
        up, down = exit_time(a, h, c, f, b), exit_time(a, -h, c, f, -b)
        assert hi == pytest.approx(up, rel=1e-9) and -lo == pytest.approx(down, rel=1e-9)
    assert soc_interval(*cases[0], -np.inf, np.inf)[1] == pytest.approx(1.0)
    assert soc_interval(*cases[1], -np.inf, np.inf)[0] == pytest.approx(-1.0)


def test_kernel_caches_are_dropped_when_any_kernel_source_changes(tmp_path):
    """numba would keep a caller's compiled code after an edit of a kernel it calls from another
    file; ``ensembles.kernels`` drops every kernel cache when the sources' digest changes, and
    keeps them while it does not."""
    import os
    import subprocess
    import sys
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    run = "import ensembles.kernels.cone as c; c.exit_time(0.1, 0.01, 0.0, 1.0, -1.0)"

    def caches():
        return sorted(p.name for p in tmp_path.rglob("cone.*.nb[ic]"))

    subprocess.run([sys.executable, "-c", run], env=env, check=True)
    first = caches()
    stamps = list(tmp_path.rglob("ensembles-kernels.sha256"))
    assert first and len(stamps) == 1
    subprocess.run([sys.executable, "-c", "import ensembles.kernels"], env=env, check=True)
    assert caches() == first                         # same sources: kept
    stamps[0].write_text("an older digest")
    subprocess.run([sys.executable, "-c", "import ensembles.kernels"], env=env, check=True)
    assert caches() == []                            # sources changed: dropped
    from ensembles.kernels import sources_digest
    assert stamps[0].read_text() == sources_digest()
