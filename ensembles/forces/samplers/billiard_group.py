"""Billiard chains that share one metric, one projector and one column cache
(``BilliardOptions(share_metric=True)``).

A chain of ``billiard`` re-rounds its metric from its own burn-in windows and fills every
projector column for each metric: on a whole interior four metrics per chain at ~75-80 s each
(two thirds of the run) and one cache per chain (~2.5 GB in float32). Here the chains run their
burn-in in lockstep: at each re-rounding the windows of all chains are pooled into one
covariance per contact (with two chains, twice the paths per estimate, and the spread between
the chains counts), one metric is set, its columns filled once, and every chain goes on with it.
After burn-in the metric is frozen and the chains are independent, as before.

A cache too small for every contact (the old 20000-grain packing's 8780-grain interior: ~60% of its contacts in 10 GB of
float32) is shared too, and which contacts it holds never depends on the threads' timing: each
chain counts its reflections per contact in its window; while the cache has room, the burn-in
runs in lockstep one path at a time and after each the free slots go to the uncached contacts
hit most over all chains' windows; a re-rounding fills the new metric's cache with the contacts
hit most in the pooled window. After burn-in the cached set is fixed; a reflection at another
contact costs one projection (a sparse solve, under the lock).

The chains run in threads of one process (``workers`` at a time; the path kernel releases the
GIL; the projector's solves are serialised by a lock), so the cache exists once. The samples are
bitwise the same for any ``workers``: a chain's arithmetic does not depend on the others' timing.
Checkpoints are ``chains.run_chains``' files, written at each re-rounding and every
``CHECKPOINT_SECONDS`` of burn-in or sampling; a resumed run ends with the samples of an
uninterrupted one (its cache refilled admission by admission, ``ColumnCache.refill``).
"""
from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from tqdm.auto import tqdm

from ...errors import InvalidInputError
from . import chains as chains_mod


def _group(build, chains, states, points):
    """The chains (``build(c, with_metric)``), chain 0's metric shared by all: the start's, or
    a checkpoint's."""
    lock = threading.Lock()
    group = []
    for c in range(chains):
        st = states[c]
        chain = build(c, c == 0 and st is None)
        if st is not None:
            chain.restart(points[c], st["chain"], metric=c == 0)
            if c == 0 and chain.cache.slots < chain.cone.z:
                chain.cache.refill()              # the checkpoint's cached contacts, filled at once
        if c:
            chain.adopt_metric(group[0])
        chain.shared, chain._lock = True, lock
        group.append(chain)
    if not group[0].options.prefill:
        raise InvalidInputError("share_metric needs prefill=True: the chains' threads share one "
                                "column cache, filled only at points of the run that do not "
                                "depend on their timing")
    return group


def run_group(build, m, n, chains, chain_seeds, thin, burn, *, sig, name, progress=False,
              checkpoint=None, workers=1):
    """``chains.run_chains`` for chains that share one metric (module docstring). ``build(c,
    with_metric)``: chain c, with the start's metric (chain 0 of a fresh run) or none yet.
    Returns (stored (n, m), seconds, chain summaries)."""
    run = _GroupRun(build, m, n, chains, chain_seeds, thin, burn, sig, name, progress,
                    checkpoint)
    with ThreadPoolExecutor(max_workers=max(1, min(workers, chains))) as pool:
        run.burn_in(pool)
        run.sample(pool)
    run.bar.close()
    if not run.summaries or run.stepped:
        run.summaries = [ch.summary() for ch in run.group]
    return run.stored, run.seconds(), run.summaries


class _GroupRun:
    """One run of ``run_group``: the chains, their generators and counts (burn-in steps,
    points kept), the checkpoint."""

    def __init__(self, build, m, n, chains, chain_seeds, thin, burn, sig, name, progress,
                 checkpoint):
        self.per_chain, self.thin, self.steps_burn = n // chains, thin, burn * thin
        self.sig, self.checkpoint = sig, checkpoint
        self.stored = np.empty((n, m))
        states, points, self.summaries, self.before = chains_mod.load_checkpoint(
            checkpoint, sig, self.stored, chains)
        self.group = _group(build, chains, states, points)
        self.rngs = [np.random.default_rng(int(s)) for s in chain_seeds[:chains]]
        self.done = [[0, 0] for _ in range(chains)]
        for c, st in enumerate(states):
            if st is not None:
                self.rngs[c].bit_generator.state = st["rng"]
                self.done[c] = list(st["done"])
        self.bar = tqdm(total=chains * (burn + self.per_chain) * thin, disable=not progress,
                        unit="step", initial=sum(d[0] + d[1] * thin for d in self.done),
                        desc=f"{name} (burn-in {burn} per chain, one shared metric)")
        self.t0 = time.perf_counter()
        self.stepped = False

    def seconds(self):
        return self.before + (time.perf_counter() - self.t0 if self.stepped else 0.0)

    def save(self, final=False):
        if self.checkpoint is None:
            return
        group = self.group
        st = [{"chain": ch.state(), "rng": r.bit_generator.state, "done": list(d)}
              for ch, r, d in zip(group, self.rngs, self.done)]
        chains_mod._save(self.checkpoint, self.sig, self.stored, st, [ch.x for ch in group],
                         [ch.summary() for ch in group] if final else [], self.seconds())

    def _burn_segment(self, c, until):
        ch, d = self.group[c], self.done[c]
        while d[0] < until:
            ch.step(self.rngs[c], adapt=True)
            d[0] += 1
            self.bar.update(1)
            if d[0] == self.steps_burn:
                ch.end_adaptation()

    def burn_in(self, pool):
        """Lockstep to each possible re-rounding (one path at a time while the cache has room),
        then pool the windows: re-round, or admit the hottest contacts to the free slots."""
        group, done, steps_burn = self.group, self.done, self.steps_burn
        if steps_burn == 0 and done[0][0] == 0 and done[0][1] == 0:
            for ch in group:
                ch.end_adaptation()
        first = group[0]
        last_save = time.perf_counter()
        while done[0][0] < steps_burn:
            self.stepped = True
            t = done[0][0]
            every = max(1, (3 * steps_burn) // (4 * max(first.options.rounds, 1)))
            until = min(steps_burn, (t // every + 1) * every)
            if first.cache.room:       # a cache with room: admit after every path
                until = t + 1
            list(pool.map(lambda c: self._burn_segment(c, until), range(len(group))))
            rounded = first.round_due()
            if rounded:
                for ch in group[1:]:
                    ch.drop_metric()
                first.reround([ch._window for ch in group])    # its window starts afresh
            elif first.cache.room:
                first.cache.admit_hottest(sum(ch._window[4] for ch in group))
            for ch in group[1:]:
                ch.adopt_metric(first)
                if rounded:
                    ch._reset_window()
            if rounded or time.perf_counter() - last_save >= chains_mod.CHECKPOINT_SECONDS:
                self.save()
                last_save = time.perf_counter()

    def _keep(self, c, deadline):
        ch, d = self.group[c], self.done[c]
        while d[1] < self.per_chain:            # at least one point per call
            for _ in range(self.thin):
                ch.step(self.rngs[c])
            self.stored[c * self.per_chain + d[1]] = ch.x
            d[1] += 1
            self.bar.update(self.thin)
            if time.perf_counter() >= deadline:
                return

    def sample(self, pool):
        """The metric frozen: every chain keeps its points, saved every CHECKPOINT_SECONDS."""
        every_s = chains_mod.CHECKPOINT_SECONDS if self.checkpoint is not None else np.inf
        done = self.done
        while any(d[1] < self.per_chain for d in done):
            self.stepped = True
            deadline = time.perf_counter() + every_s
            list(pool.map(lambda c: self._keep(c, deadline), range(len(self.group))))
            self.save(final=all(d[1] == self.per_chain for d in done))
