"""The billiard's column cache: for one metric, the projector's columns at each contact's
variables, S P E_j (component-major, as the path kernel reads them) and the block P_jj.

A reflection at contact j needs n = P E_j S_j grad g_j; with j's columns cached it is O(m) in the
kernel (``ensembles.kernels.billiard``), without them one projection (a sparse solve). A slot per
contact while the cache has room: every contact at once when all fit (``prefill``), else a
contact at its ``admit_after``-th reflection without columns (a chain of its own), or the
contacts hit most (``admit_hottest``: chains that share one cache, ``billiard_group``). Which
contact holds which slot, the miss counts and the fill groups are part of a chain's state, so a
resumed chain caches the same contacts with the same bits (``refill``). The OS commits a slot's
memory when it is filled.
"""
from __future__ import annotations

import mmap
import time

import numpy as np

__all__ = ["ColumnCache", "huge_empty"]


def huge_empty(shape, min_bytes=64 << 20, dtype=np.float64):
    """np.empty(shape) in memory the kernel may back with 2 MB pages (transparent huge pages,
    madvise): a reflection reads one contact's columns, m x w doubles somewhere in gigabytes of
    cache, and with 4 kB pages each of its ~150 pages costs a page walk (whole interior, a
    virtual machine: 2.6 GB/s; benchmarks/cluster_profile.py). Committed on first touch, as
    np.empty's is; plain np.empty where madvise is unavailable or below ``min_bytes``."""
    dtype = np.dtype(dtype)
    nbytes = dtype.itemsize * int(np.prod(shape))
    advice = getattr(mmap, "MADV_HUGEPAGE", None)
    if advice is None or nbytes < min_bytes or nbytes == 0:
        return np.empty(shape, dtype=dtype)
    buf = mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    try:
        buf.madvise(advice)
    except OSError:
        pass
    return np.frombuffer(buf, dtype=dtype).reshape(shape)


class ColumnCache:
    """Cached projector columns of one metric (module docstring). ``proj``: its NullProjector;
    ``idx`` (z, w): each contact's variables; ``perm``: the kernel's component-major order;
    ``slots``: how many contacts fit (``BilliardOptions.cache_slots``)."""

    def __init__(self, proj, idx, perm, slots, options):
        z, width = idx.shape
        self.proj, self._s, self._idx, self._perm = proj, proj.metric, idx, perm
        self._batch = options.fill_batch
        shape = (max(slots, 1), width, len(perm))          # m = z w variables
        dtype = np.dtype(options.cache_dtype)
        self.columns = (huge_empty(shape, dtype=dtype) if options.huge_pages
                        else np.empty(shape, dtype=dtype))
        self.pjj = np.empty((max(slots, 1), width, width))
        self.slots = slots
        self.admit = 1 if slots == z else options.admit_after
        self.misses = np.zeros(z, dtype=np.int64)          # reflections without columns
        self.assigned = np.full(z, -1, dtype=np.int64)     # slot of each contact, or -1
        self.slot_of = np.full(z, -1, dtype=np.int64)      # filled slot, or -1 (the kernel's)
        self.used = 0
        self.groups = []       # contacts per fill_contacts call, in slot order (refill replays them)
        # column fills and their seconds under this metric, by every chain that shares it (not
        # part of the state)
        self.fills, self.fill_seconds = 0, 0.0

    @property
    def room(self):
        """Whether free slots remain."""
        return self.used < self.slots

    def slot_for(self, j, may_admit=True):
        """The slot contact j's columns go to at this reflection without them: its assigned
        one, a new one at its ``admit``-th miss while the cache has room (``may_admit``), or -1."""
        if may_admit and self.assigned[j] < 0 and self.room:
            self.misses[j] += 1
            if self.misses[j] >= self.admit:
                self.assigned[j] = self.used
                self.used += 1
        return int(self.assigned[j])

    def unit_columns(self, j):
        """P E_j, (m, w) in y-space: the projector's columns at contact j's variables."""
        idx = self._idx[j]
        e = np.zeros((len(self._perm), len(idx)))
        e[idx, np.arange(len(idx))] = 1.0
        return self.proj.project(e)

    def fill(self, j, slot):
        """Contact j's columns S P E_j and block P_jj into slot ``slot``."""
        t = time.perf_counter()
        cols = self.unit_columns(j)
        self.pjj[slot] = cols[self._idx[j]]
        self.columns[slot] = (self._s @ cols)[self._perm].T
        self.slot_of[j] = slot
        self.fills += 1
        self.fill_seconds += time.perf_counter() - t

    def fill_all(self):
        """Every contact's columns into its own slot (slot j for contact j)."""
        self.fill_contacts(np.arange(len(self.assigned)))

    def fill_contacts(self, contacts):
        """The columns of ``contacts`` (none cached yet) into the next free slots, in that
        order, ``fill_batch`` contacts per block solve (``NullProjector.unit_columns``)."""
        t = time.perf_counter()
        contacts = np.asarray(contacts, dtype=np.int64)
        m, width = len(self._perm), self._idx.shape[1]
        slots = self.used + np.arange(len(contacts))
        for first in range(0, len(contacts), self._batch):
            js, sl = contacts[first:first + self._batch], slots[first:first + self._batch]
            cols = self.proj.unit_columns(self._idx[js].ravel())          # (m, len(js) w)
            scaled = (self._s @ cols)[self._perm].reshape(m, len(js), width)
            self.columns[sl] = scaled.transpose(1, 2, 0)
            own = cols.reshape(m, len(js), width)
            self.pjj[sl] = own[self._idx[js], np.arange(len(js))[:, None], :]
        self.assigned[contacts] = slots
        self.slot_of[contacts] = slots
        self.used += len(contacts)
        if len(contacts):
            self.groups.append(int(len(contacts)))
        self.fills += len(contacts)
        self.fill_seconds += time.perf_counter() - t

    def admit_hottest(self, hits):
        """Fill the free slots with the uncached contacts of most ``hits`` (reflections per
        contact; ties: the lower index; a contact never hit stays out). Returns how many.
        Chains sharing one cache admit this way, at points of the run that do not depend on
        the threads' timing (``billiard_group``)."""
        hits = np.asarray(hits)
        free = self.slots - self.used
        cand = np.flatnonzero((hits > 0) & (self.assigned < 0))
        if free <= 0 or not len(cand):
            return 0
        chosen = cand[np.lexsort((cand, -hits[cand]))][:free]
        self.fill_contacts(chosen)
        return len(chosen)

    def refill(self):
        """Fill at once the slots of every contact assigned one (a restart's assignment), in
        the order of their slots, admission by admission as the run filled them: a block
        solve's last bits depend on how many columns it solves together, so the columns are
        those of the run that was saved."""
        held = np.flatnonzero(self.assigned >= 0)
        held = held[np.argsort(self.assigned[held], kind="stable")][:self.slots]
        groups = self.groups if sum(self.groups) == len(held) else [len(held)]
        self.assigned[:] = -1
        self.slot_of[:] = -1
        self.used = 0
        self.groups = []
        first = 0
        for size in groups:
            self.fill_contacts(held[first:first + size])
            first += size

    def state(self):
        return {"slots": self.assigned.tolist(), "misses": self.misses.tolist(),
                "fill_groups": list(self.groups)}

    def restore(self, state):
        """The assignment, miss counts and fill groups of ``state()`` (a chain's checkpoint);
        the slots are filled again as contacts are hit, or at once by ``refill``. A cache
        filled already (prefilled: every contact in its own slot) keeps its assignment."""
        if "slots" in state and self.used == 0:
            assigned = np.array(state["slots"], dtype=np.int64)
            assigned[assigned >= self.slots] = -1          # a machine with a smaller cache
            self.assigned = assigned
            self.used = int(assigned.max() + 1)
            self.groups = [int(g) for g in state.get("fill_groups", [])]
        if "misses" in state:
            self.misses = np.array(state["misses"], dtype=np.int64)
