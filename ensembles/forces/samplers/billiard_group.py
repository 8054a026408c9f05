"""Billiard chains that share one metric, one projector and one column cache
(``BilliardOptions(share_metric=True)``).

A chain of ``billiard`` re-rounds its metric from its own burn-in windows and fills every
projector column for each metric: on a whole interior four metrics per chain at ~75-80 s each
(two thirds of the run) and one cache per chain (~2.5 GB in float32). Here the chains run their
burn-in in lockstep: at each re-rounding the windows of all chains are pooled into one
covariance per contact (with two chains, twice the paths per estimate, and the spread between
the chains counts), one metric is set, its columns filled once, and every chain goes on with it.
After burn-in the metric is frozen and the chains are independent, as before.

A cache too small for every contact (the 20000-grain interior: ~60% of its contacts in 10 GB of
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
``CHECKPOINT_SECONDS`` of sampling; a resumed run ends with the samples of an uninterrupted one.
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
            if c == 0 and chain._slots < chain.cone.z:
                chain.refill()              # the checkpoint's cached contacts, filled at once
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
    per_chain = n // chains
    stored = np.empty((n, m))
    states, points, summaries, before = chains_mod.load_checkpoint(checkpoint, sig, stored, chains)
    group = _group(build, chains, states, points)
    rngs = [np.random.default_rng(int(s)) for s in chain_seeds[:chains]]
    done = [[0, 0] for _ in range(chains)]
    for c, st in enumerate(states):
        if st is not None:
            rngs[c].bit_generator.state = st["rng"]
            done[c] = list(st["done"])
    steps_burn = burn * thin
    bar = tqdm(total=chains * (burn + per_chain) * thin, disable=not progress, unit="step",
               initial=sum(d[0] + d[1] * thin for d in done),
               desc=f"{name} (burn-in {burn} per chain, one shared metric)")
    t0 = last_save = time.perf_counter()
    stepped = False

    def save(final=False):
        if checkpoint is None:
            return
        st = [{"chain": ch.state(), "rng": r.bit_generator.state, "done": list(d)}
              for ch, r, d in zip(group, rngs, done)]
        chains_mod._save(checkpoint, sig, stored, st, [ch.x for ch in group],
                         [ch.summary() for ch in group] if final else [],
                         before + (time.perf_counter() - t0 if stepped else 0.0))

    def burn_segment(c, until):
        ch, d = group[c], done[c]
        while d[0] < until:
            ch.step(rngs[c], adapt=True)
            d[0] += 1
            bar.update(1)
            if d[0] == steps_burn:
                ch.end_adaptation()

    def keep(c, deadline):
        ch, d = group[c], done[c]
        while d[1] < per_chain:            # at least one point per call
            for _ in range(thin):
                ch.step(rngs[c])
            stored[c * per_chain + d[1]] = ch.x
            d[1] += 1
            bar.update(thin)
            if time.perf_counter() >= deadline:
                return

    with ThreadPoolExecutor(max_workers=max(1, min(workers, chains))) as pool:
        if steps_burn == 0 and done[0][0] == 0 and done[0][1] == 0:
            for ch in group:
                ch.end_adaptation()
        first = group[0]
        while done[0][0] < steps_burn:          # lockstep: to the next possible re-rounding
            stepped = True
            t = done[0][0]
            every = max(1, (3 * steps_burn) // (4 * max(first.options.rounds, 1)))
            until = min(steps_burn, (t // every + 1) * every)
            if first._used < first._slots:       # a cache with room: admit after every path
                until = t + 1
            list(pool.map(lambda c: burn_segment(c, until), range(chains)))
            rounded = first.round_due()
            if rounded:
                for ch in group[1:]:
                    ch.drop_metric()
                first.reround([ch._window for ch in group])    # its window starts afresh
            elif first._used < first._slots:
                first.admit_hottest(sum(ch._window[4] for ch in group))
            for ch in group[1:]:
                ch.adopt_metric(first)
                if rounded:
                    ch._reset_window()
            if rounded or time.perf_counter() - last_save >= chains_mod.CHECKPOINT_SECONDS:
                save()
                last_save = time.perf_counter()
        every_s = chains_mod.CHECKPOINT_SECONDS if checkpoint is not None else np.inf
        while any(d[1] < per_chain for d in done):
            stepped = True
            deadline = time.perf_counter() + every_s
            list(pool.map(lambda c: keep(c, deadline), range(chains)))
            save(final=all(d[1] == per_chain for d in done))
    bar.close()
    if not summaries or stepped:
        summaries = [ch.summary() for ch in group]
    return stored, before + (time.perf_counter() - t0 if stepped else 0.0), summaries
