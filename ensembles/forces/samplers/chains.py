"""Running Markov chains of a cluster sampler with burn-in, thinning and checkpoint/resume.

One driver serves every sampler that keeps its state in a chain object (``rhmc.RHMCChain``,
``billiard.BilliardChain``). The chain object provides:

- ``x``: its current point (force variables, units alpha = 1);
- ``step(rng, adapt)``: one transition (``adapt``: burn-in, the chain may tune itself);
- ``end_adaptation()``: called once when burn-in ends (tuning frozen from then on);
- ``state()`` / ``restart(x, state)``: counters and tuning as JSON-able data, and back;
- ``summary()``: a dict for the samples' record.

Checkpoints (``run_chains(checkpoint=...)``): an npz written atomically every
``CHECKPOINT_SECONDS`` and at the end of each chain, with the stored samples, each chain's point,
its state and generator state, the sampling seconds so far, and a signature of the target and
the run's arguments; a run given the same file and arguments resumes where it stopped and ends
with bitwise the samples of an uninterrupted run on the same machine and libraries; another
run's file is refused.
"""
from __future__ import annotations

import hashlib
import json
import os
import time

import numpy as np
from scipy import sparse
from tqdm.auto import tqdm

from ...errors import InvalidInputError
from ...provenance import versions

#: Seconds between checkpoint writes.
CHECKPOINT_SECONDS = 120.0


def signature(ens, alpha, n, chains, chain_seeds, thin, burn, **options):
    """JSON text identifying a run: the target (balance rows, pressure vector, boundary forces,
    grains) and the sampler's arguments (``options``: the sampler's own settings)."""
    ids = getattr(ens, "grain_ids", None)
    cone = ens.cone
    a = sparse.csr_matrix(cone.A)
    digest = hashlib.sha1()
    for arr in (a.data, a.indices, a.indptr, cone.c, np.zeros(0) if cone.anchor is None else cone.anchor):
        digest.update(np.ascontiguousarray(arr).tobytes())
    return json.dumps({
        "target": digest.hexdigest(),
        "alpha": float(alpha), "n": int(n), "chains": int(chains),
        "chain_seeds": [int(c) for c in chain_seeds], "thin": thin, "burn": burn,
        "m": int(cone.m), "dof": int(ens.dof), "mu": float(cone.mu),
        "boundary": getattr(ens, "boundary", None),
        "grains": None if ids is None else hashlib.sha1(np.asarray(ids, np.int64).tobytes()).hexdigest(),
        **options,
    }, sort_keys=True)


def _save(path, sig, stored, chain_states, points, summaries, seconds):
    tmp = f"{path}.tmp"
    with open(tmp, "wb") as fh:
        np.savez(fh, stored=stored, state=np.array(json.dumps(
            {"signature": sig, "chains": chain_states, "summaries": summaries, "seconds": seconds,
             "versions": versions()})), **{f"x{c}": x for c, x in enumerate(points)})
    os.replace(tmp, path)


def check_checkpoint_path(checkpoint):
    if checkpoint is not None and not os.path.isdir(os.path.dirname(os.path.abspath(checkpoint))):
        raise InvalidInputError(f"the checkpoint's folder does not exist: {checkpoint} (create it "
                                "first; the run would fail at its first save)")


def run_chains(make_chain, m, n, chains, chain_seeds, thin, burn, *, sig, name, progress=False,
               checkpoint=None):
    """Run ``chains`` chains (``make_chain(c)`` builds chain c) for ``burn`` x ``thin`` burn-in
    steps and ``n / chains`` stored points ``thin`` steps apart each. Returns (stored (n, m),
    seconds, chain summaries); a resumed run's seconds include those its checkpoint recorded
    (the sampling time of every run that added to it, up to its last save)."""
    per_chain = n // chains
    stored = np.empty((n, m))
    states = [None] * chains                  # per chain: state, done (burn, samples), rng
    points = [np.zeros(0)] * chains
    summaries = []
    before = 0.0                              # sampling seconds of the runs before a resume
    check_checkpoint_path(checkpoint)
    if checkpoint is not None and os.path.exists(checkpoint):
        with np.load(checkpoint) as saved:
            meta = json.loads(str(saved["state"]))
            if meta["signature"] != sig:
                raise InvalidInputError(
                    f"the checkpoint {checkpoint} belongs to another run (other cluster, seed or "
                    "arguments): pass another path, or remove it to start afresh")
            stored[:] = saved["stored"]
            states = meta["chains"]
            points = [saved[f"x{c}"] for c in range(chains)]
            summaries = meta["summaries"]
            before = float(meta.get("seconds", 0.0))
    spent = 0.0                               # this process's seconds on chains with steps left
    last_save = time.perf_counter()
    # progress in transitions, burn-in included (a long burn-in shows as progress too)
    done_total = sum(0 if st is None else st["done"][0] + st["done"][1] * thin for st in states)
    bar = tqdm(total=chains * (burn + per_chain) * thin, initial=done_total, disable=not progress,
               desc=f"{name} (burn-in {burn} per chain)", unit="step")
    for c in range(chains):
        t_c = time.perf_counter()
        chain = make_chain(c)
        rng = np.random.default_rng(chain_seeds[c])
        burned, kept, stepped = 0, 0, False
        if states[c] is not None:
            chain.restart(points[c], states[c]["chain"])
            rng.bit_generator.state = states[c]["rng"]
            burned, kept = states[c]["done"]
        elif burn * thin == 0:
            chain.end_adaptation()
        while burned < burn * thin or kept < per_chain:
            stepped = True
            if burned < burn * thin:
                chain.step(rng, adapt=True)
                burned += 1
                bar.update(1)
                if burned == burn * thin:
                    chain.end_adaptation()
            else:
                for _ in range(thin):
                    chain.step(rng)
                stored[c * per_chain + kept] = chain.x
                kept += 1
                bar.update(thin)
            if checkpoint is not None:
                now = time.perf_counter()
                finished = burned == burn * thin and kept == per_chain
                if finished or now - last_save > CHECKPOINT_SECONDS:
                    states[c] = {"chain": chain.state(), "rng": rng.bit_generator.state,
                                 "done": [burned, kept]}
                    points[c] = chain.x
                    _save(checkpoint, sig, stored, states, points,
                          summaries + ([chain.summary()] if finished else []),
                          before + spent + now - t_c)
                    last_save = now
        if len(summaries) <= c:
            summaries.append(chain.summary())
        if stepped:         # a chain its checkpoint had finished costs no sampling time
            spent += time.perf_counter() - t_c
    bar.close()
    return stored, before + spent, summaries
