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

Chains in processes (``run_chains(workers=N)``): N chains at a time, each in a spawned process
that runs the same loop and sends its new points, state and generator state to the parent every
``CHECKPOINT_SECONDS`` (with a checkpoint) and at its end; the parent writes the one checkpoint,
so a run may be resumed with another number of workers, and the samples are bitwise those of
the chains run one after the other.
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


def load_checkpoint(checkpoint, sig, stored, chains):
    """(states, points, summaries, seconds) of a run's checkpoint, its samples copied into
    ``stored``; (None per chain, empty points, [], 0) where there is none yet. A checkpoint of
    another run (``sig``) is refused."""
    check_checkpoint_path(checkpoint)
    if checkpoint is None or not os.path.exists(checkpoint):
        return [None] * chains, [np.zeros(0)] * chains, [], 0.0
    with np.load(checkpoint) as saved:
        meta = json.loads(str(saved["state"]))
        if meta["signature"] != sig:
            raise InvalidInputError(
                f"the checkpoint {checkpoint} belongs to another run (other cluster, seed or "
                "arguments): pass another path, or remove it to start afresh")
        stored[:] = saved["stored"]
        return (meta["chains"], [saved[f"x{c}"] for c in range(chains)], meta["summaries"],
                float(meta.get("seconds", 0.0)))


def _advance(chain, rng, done, burn, thin, per_chain, keep, save):
    """Chain loop of one chain from ``done`` = [burn-in steps, stored points]: ``keep(kept, x)``
    stores a point, ``save(done, finished)`` is called after every step (it decides whether to
    write); returns whether a step was made."""
    burned, kept = done
    stepped = False
    while burned < burn * thin or kept < per_chain:
        stepped = True
        if burned < burn * thin:
            chain.step(rng, adapt=True)
            burned += 1
            if burned == burn * thin:
                chain.end_adaptation()
        else:
            for _ in range(thin):
                chain.step(rng)
            keep(kept, chain.x)
            kept += 1
        save([burned, kept], burned == burn * thin and kept == per_chain)
    return stepped


def _start(make_chain, c, seed, state, point, burn, thin):
    chain = make_chain(c)
    rng = np.random.default_rng(seed)
    done = [0, 0]
    if state is not None:
        chain.restart(point, state["chain"])
        rng.bit_generator.state = state["rng"]
        done = list(state["done"])
    elif burn * thin == 0:
        chain.end_adaptation()
    return chain, rng, done


def _worker(conn, make_chain, c, seed, state, point, m, burn, thin, per_chain, every):
    """One chain in its own process (``run_chains(workers=...)``): sends ("save", ...) messages
    with the new stored points, the chain's state and its point every ``every`` seconds (None:
    only at the end), then ("end", ...), or ("error", text)."""
    try:
        chain, rng, done = _start(make_chain, c, seed, state, point, burn, thin)
        rows = np.empty((per_chain, m))
        sent = [done[1], time.perf_counter()]

        def keep(k, x):
            rows[k] = x

        def send(done, finished, kind="save"):
            conn.send((kind, c, {"chain": chain.state(), "rng": rng.bit_generator.state,
                                 "done": list(done)}, chain.x, sent[0], rows[sent[0]:done[1]].copy(),
                       chain.summary() if finished else None))
            sent[0] = done[1]

        def save(done, finished):
            now = time.perf_counter()
            if every is not None and not finished and now - sent[1] > every:
                send(done, False)
                sent[1] = now
        stepped = _advance(chain, rng, done, burn, thin, per_chain, keep, save)
        done = [burn * thin, per_chain]
        send(done, True, "end" if stepped else "idle")
    except BaseException:               # noqa: BLE001 - the parent raises it
        import traceback
        conn.send(("error", c, traceback.format_exc()))
    finally:
        conn.close()


def run_chains(make_chain, m, n, chains, chain_seeds, thin, burn, *, sig, name, progress=False,
               checkpoint=None, workers=1):
    """Run ``chains`` chains (``make_chain(c)`` builds chain c) for ``burn`` x ``thin`` burn-in
    steps and ``n / chains`` stored points ``thin`` steps apart each. Returns (stored (n, m),
    seconds, chain summaries); a resumed run's seconds include those its checkpoint recorded
    (the sampling time of every run that added to it, up to its last save).

    ``workers`` > 1: that many chains at a time, each in its own process (``spawn``:
    ``make_chain`` must pickle, e.g. a functools.partial of a module-level function); the
    parent merges their points and writes the checkpoint. Each chain's arithmetic is that of a
    sequential run, so the samples are bitwise the same; the seconds are then the wall time."""
    per_chain = n // chains
    stored = np.empty((n, m))
    states, points, summaries, before = load_checkpoint(checkpoint, sig, stored, chains)
    # progress in transitions, burn-in included (a long burn-in shows as progress too)
    done_total = sum(0 if st is None else st["done"][0] + st["done"][1] * thin for st in states)
    bar = tqdm(total=chains * (burn + per_chain) * thin, initial=done_total, disable=not progress,
               desc=f"{name} (burn-in {burn} per chain)", unit="step")
    if workers > 1 and chains > 1:
        seconds, summaries = _run_parallel(make_chain, m, chains, chain_seeds, thin, burn, per_chain,
                                           sig, checkpoint, workers, stored, states, points,
                                           summaries, before, bar)
        bar.close()
        return stored, seconds, summaries
    spent = 0.0                               # this process's seconds on chains with steps left
    last_save = [time.perf_counter()]
    for c in range(chains):
        t_c = time.perf_counter()
        chain, rng, done = _start(make_chain, c, chain_seeds[c], states[c], points[c], burn, thin)
        count = [done[0] + done[1] * thin]

        def keep(k, x, c=c):
            stored[c * per_chain + k] = x

        def save(done, finished, c=c, chain=chain, rng=rng, t_c=t_c, count=count):
            total = done[0] + done[1] * thin
            bar.update(total - count[0])
            count[0] = total
            if checkpoint is None:
                return
            now = time.perf_counter()
            if finished or now - last_save[0] > CHECKPOINT_SECONDS:
                states[c] = {"chain": chain.state(), "rng": rng.bit_generator.state,
                             "done": list(done)}
                points[c] = chain.x
                _save(checkpoint, sig, stored, states, points,
                      summaries + ([chain.summary()] if finished else []),
                      before + spent + now - t_c)
                last_save[0] = now
        stepped = _advance(chain, rng, done, burn, thin, per_chain, keep, save)
        if len(summaries) <= c:
            summaries.append(chain.summary())
        if stepped:         # a chain its checkpoint had finished costs no sampling time
            spent += time.perf_counter() - t_c
    bar.close()
    return stored, before + spent, summaries


def _run_parallel(make_chain, m, chains, chain_seeds, thin, burn, per_chain, sig, checkpoint,
                  workers, stored, states, points, summaries, before, bar):
    import multiprocessing as mp
    from multiprocessing.connection import wait

    from ...errors import SamplerError
    ctx = mp.get_context("spawn")
    every = CHECKPOINT_SECONDS if checkpoint is not None else None
    finished = {c: s for c, s in enumerate(summaries)}        # chain -> summary
    todo = list(range(chains))
    running = {}                                             # connection -> (process, chain)
    t0 = time.perf_counter()
    stepped = False
    try:
        while todo or running:
            while todo and len(running) < workers:
                c = todo.pop(0)
                parent, child = ctx.Pipe(duplex=False)
                proc = ctx.Process(target=_worker, args=(
                    child, make_chain, c, int(chain_seeds[c]), states[c], points[c], m, burn, thin,
                    per_chain, every), daemon=True)
                proc.start()
                child.close()
                running[parent] = (proc, c)
            for conn in wait(list(running)):
                try:
                    msg = conn.recv()
                except EOFError:
                    proc, c = running.pop(conn)
                    proc.join()
                    raise SamplerError(f"chain {c}'s process ended without its samples "
                                       f"(exit code {proc.exitcode})") from None
                if msg[0] == "error":
                    raise SamplerError(f"chain {msg[1]} failed in its process:\n{msg[2]}")
                kind, c, state, x, start, rows, summary = msg
                prev = 0 if states[c] is None else states[c]["done"][0] + states[c]["done"][1] * thin
                stored[c * per_chain + start: c * per_chain + start + len(rows)] = rows
                states[c], points[c] = state, np.asarray(x)
                bar.update(state["done"][0] + state["done"][1] * thin - prev)
                stepped |= kind != "idle"
                if summary is not None:
                    finished[c] = summary
                if kind != "save":
                    proc, _ = running.pop(conn)
                    proc.join()
                if checkpoint is not None:
                    prefix = []
                    while len(prefix) in finished:
                        prefix.append(finished[len(prefix)])
                    _save(checkpoint, sig, stored, states, points, prefix,
                          before + (time.perf_counter() - t0 if stepped else 0.0))
    finally:
        for proc, _ in running.values():
            proc.terminate()
            proc.join()
    seconds = before + (time.perf_counter() - t0 if stepped else 0.0)
    return seconds, [finished[c] for c in range(chains)]
