"""Microcanonical elementary cells under extra linear constraints: the constrained simplex.

The C excess volumes y_i = v_i - v_min are uniform on {y >= 0, sum y = E = V_T - C v_min} cut by

- fixed total volume per class of cells (``classes`` labels and ``class_volumes`` {label: volume});
- upper bounds v_i <= v_max_i (``v_max``: a scalar or one per cell; inf for none);
- any linear equalities A_eq v = b_eq on the volumes.

Sampling (``ConstrainedSimplex.sample``):

- 'exact' (class constraints only): the classes with fixed volume and the remaining free cells are
  independent flat Dirichlets scaled by their excess volumes; iid samples.
- 'hit-and-run' (any constraints): the shared kernel ``ensembles.kernels.hit_and_run.run_chain``
  on x = (y, s) / T. Upper bounds become slack variables s_i = u_i - y_i >= 0, so every
  coordinate has only the kernel's half-space constraint x_j >= 0 (no cap); the equalities
  define an affine set, which the kernel's re-projection (anchor + span(project), every 1024
  steps) keeps exact against drift. Moves: 'exchange' lines e_i - e_j within each block of cells
  (slacks compensated; all pairs of a small block, else three random Hamiltonian cycles; their
  chords scale with v'_i + v'_j, so no rounding is needed however the blocks' scales differ),
  or 'rounded' dense moves (Dikin ellipsoid at the analytic centre, checked by a pilot chain).
  Every step is uniform on its chord.

The kernel stores directions densely, (rows, C + slacks): memory and time per step grow as C^2
and C, fine for C up to a few thousand cells.
"""
from __future__ import annotations

import time
from collections.abc import Mapping

import numpy as np

from ..errors import InvalidInputError, SamplerError
from ..kernels.hit_and_run import seed_kernel_rng
from . import _checks as ck
from . import _polytope as poly
from .elementary import flat_dirichlet
from .samples import CellSamples, summarise_ess

__all__ = ["ConstrainedSimplex", "CellSamples"]

METHODS = ("auto", "exact", "hit-and-run")
MOVES = ("exchange", "rounded")


class ConstrainedSimplex:
    """Uniform law of C elementary-cell volumes at total volume V_T under extra linear constraints.

    ``ConstrainedSimplex(C, V_T, v_min, *, classes=None, class_volumes=None, v_max=None,
    A_eq=None, b_eq=None)``. ``classes``: one label per cell; ``class_volumes``: {label: total
    volume of that class} for the classes whose volume is fixed (cells of other classes share the
    rest of V_T). Construction checks shapes and values (InvalidInputError) and feasibility:
    constraints that no volumes satisfy, or that force cells onto v_min or v_max (no interior),
    raise InfeasibleConstraintsError. A class of one cell with fixed volume is allowed: that cell
    is then fixed.
    """

    def __init__(self, C, V_T, v_min, *, classes=None, class_volumes=None, v_max=None,
                 A_eq=None, b_eq=None):
        self.C = C = ck.count(C, "C (number of elementary cells)")
        self.V_T = ck.real(V_T, "V_T (total volume)")
        self.v_min = ck.v_min_ok(v_min)
        self.E = ck.free_volume(C, self.V_T, self.v_min)
        self._class_blocks(classes, class_volumes)
        self.u = self._bounds(v_max)
        self.A, self.b = self._equalities(A_eq, b_eq)
        self.exact_available = self.A.shape[0] == 0 and not np.isfinite(self.u).any()
        self._geometry = None
        if not self.exact_available:
            self._geometry = self._build()

    # ------------------------------------------------------------------ validation
    def _class_blocks(self, classes, class_volumes):
        """Blocks [(cell indices, excess volume)] of fixed classes, then the free cells."""
        C, E = self.C, self.E
        if classes is None:
            if class_volumes is not None:
                raise InvalidInputError("class_volumes needs classes (one label per cell)")
            self.blocks, self.free, self.free_excess, self.block_labels = [], np.arange(C), E, []
            return
        labels = np.asarray(classes)
        if labels.shape != (C,):
            raise InvalidInputError(f"classes must hold one label per cell, shape ({C},), got {labels.shape}")
        if labels.dtype.kind == "f" and np.isnan(labels).any():
            raise InvalidInputError("classes contains NaN labels; give every cell a label")
        if not isinstance(class_volumes, Mapping) or not class_volumes:
            raise InvalidInputError("class_volumes must be a non-empty dict {label: total volume of "
                                    "the class} when classes is given")
        blocks, fixed = [], np.zeros(C, bool)
        for label, volume in class_volumes.items():
            idx = np.flatnonzero(labels == label)
            if idx.size == 0:
                raise InvalidInputError(f"class_volumes has label {label!r}, which no cell has")
            volume = ck.real(volume, f"class_volumes[{label!r}]")
            e_c = volume - idx.size * self.v_min
            if not e_c > 0:
                raise ck.InfeasibleConstraintsError(
                    f"class {label!r}: volume {volume:g} <= {idx.size} cells * v_min = "
                    f"{idx.size * self.v_min:g}; its cells would have no free volume")
            blocks.append((idx, e_c))
            fixed[idx] = True
        self.block_labels = list(class_volumes)
        free = np.flatnonzero(~fixed)
        e_free = E - sum(e for _, e in blocks)
        total = sum(self.v_min * len(i) + e for i, e in blocks)
        if free.size == 0 and abs(e_free) > 1e-12 * E:
            raise ck.InfeasibleConstraintsError(
                f"every cell is in a class of fixed volume, but the class volumes sum to {total:.12g}"
                f" != V_T = {self.V_T:.12g}; make them agree")
        if free.size and not e_free > 1e-12 * E:
            raise ck.InfeasibleConstraintsError(
                f"the fixed classes take volume {total:g} of V_T = {self.V_T:g}, leaving the "
                f"{free.size} other cells no free volume; lower the class volumes or raise V_T")
        self.blocks, self.free = blocks, free
        self.free_excess = e_free if free.size else 0.0   # excess volume shared by the free cells

    def _bounds(self, v_max):
        """Excess-volume caps u_i = v_max_i - v_min (inf for none)."""
        if v_max is None:
            return np.full(self.C, np.inf)
        arr = np.asarray(v_max, dtype=float) if not isinstance(v_max, str) else None
        if arr is None or (arr.ndim and arr.shape != (self.C,)):
            raise InvalidInputError(f"v_max must be a number or one per cell (shape ({self.C},)), got "
                                    f"{np.shape(v_max) if arr is not None else v_max!r}")
        if np.isnan(arr).any():
            raise InvalidInputError("v_max contains NaN; use inf for cells without an upper bound")
        u = np.broadcast_to(arr, (self.C,)) - self.v_min
        if np.any(u <= 0):
            raise ck.InfeasibleConstraintsError(
                f"v_max = {np.broadcast_to(arr, (self.C,))[np.argmin(u)]:g} <= v_min = {self.v_min:g}: "
                "that cell would be forced to v_min; give v_max > v_min")
        return np.where(u < self.E, u, np.inf)   # caps >= E never bind (every y_i <= E)

    def _equalities(self, A_eq, b_eq):
        if A_eq is None and b_eq is None:
            return np.zeros((0, self.C)), np.zeros(0)
        if A_eq is None or b_eq is None:
            raise InvalidInputError("give both A_eq and b_eq (A_eq v = b_eq on the volumes), or neither")
        A = ck.finite_array(A_eq, "A_eq", ndim=2)
        if A.shape[1] != self.C:
            raise InvalidInputError(f"A_eq must have C = {self.C} columns (one per cell), got shape {A.shape}")
        b = ck.finite_array(b_eq, "b_eq", shape=(A.shape[0],))
        return A, b - self.v_min * A.sum(axis=1)          # on the excess volumes

    # ------------------------------------------------------------------ geometry
    def _build(self):
        """Kernel coordinates x = (y, s) / T (T = E + sum of the caps): scales, interior, bases.

        Without A_eq everything is analytic (O(m^2)); with A_eq an LP and an SVD (O(m^3)).
        """
        C, E = self.C, self.E
        bounded = np.flatnonzero(np.isfinite(self.u))
        m = C + bounded.size
        slack_of = np.full(m, -1)
        slack_of[bounded] = C + np.arange(bounded.size)
        T = E + self.u[bounded].sum()
        scale = np.full(m, E)                          # a-priori upper bounds of (y, s)
        scale[self.free] = self.free_excess
        for idx, e_c in self.blocks:
            scale[idx] = e_c
        scale[bounded] = np.minimum(scale[bounded], self.u[bounded])
        scale[C:] = self.u[bounded]
        g = dict(m=m, T=T, w=scale / T, slack_of=slack_of, bounded=bounded)
        if len(self.A) == 0:
            g["anchor"] = self._block_interior(bounded, m) / T
            g["project"] = poly.block_basis([i for i, _ in self._all_blocks()], slack_of)
        else:
            M, r_t = self._system(g)
            Mw, r_w = poly.normalise_rows(M * g["w"], r_t)
            poly.check_consistent(Mw, r_w, "fixed totals, bounds and A_eq")
            xi, t_star = poly.interior_point(Mw, r_w)
            if t_star <= poly.INTERIOR_TOL:
                raise ck.InfeasibleConstraintsError(
                    f"the constraints leave no interior (max-min scaled coordinate t* = {t_star:.2e}):"
                    " some cells are forced onto v_min or v_max; drop or relax the binding constraints")
            g["N"], _ = poly.null_space(Mw)
            xi = xi - np.linalg.lstsq(Mw, Mw @ xi - r_w, rcond=None)[0]   # onto the affine set
            g["anchor"] = g["w"] * xi
            g["project"] = np.linalg.qr(g["w"][:, None] * g["N"])[0] if g["N"].shape[1] else g["N"]
        g["dim"] = g["project"].shape[1]
        return g

    def _block_interior(self, bounded, m):
        """(y, s) strictly inside: y_i = theta min(u_i, E_b) in each block, theta = E_b / sum(min)."""
        var = np.empty(m)
        for (idx, e_b), label in zip(self._all_blocks(), self._block_names()):
            caps = self.u[idx]
            mins = np.minimum(caps, e_b)
            theta = e_b / mins.sum()
            if theta >= 1.0 - 1e-12 and np.any(caps <= e_b):
                what = "no cell volumes satisfy" if theta > 1.0 + 1e-12 else "no interior satisfies"
                raise ck.InfeasibleConstraintsError(
                    f"{what} the caps: {label} ({len(idx)} cells) must hold free volume {e_b:g}, "
                    f"but v_max - v_min sums to {mins.sum():g} there; raise v_max or lower the volume")
            var[idx] = theta * mins
        var[self.C:] = self.u[bounded] - var[bounded]
        return var

    def _block_names(self):
        names = [f"class {lab!r}" for lab in self.block_labels]
        return names + (["the cells of no fixed class"] if len(self.free) else [])

    def _system(self, g):
        """Dense constraints M x = r_t in kernel coordinates (total, classes, caps, A_eq)."""
        C, m, bounded = self.C, g["m"], g["bounded"]
        rows, rhs = [np.r_[np.ones(C), np.zeros(bounded.size)]], [self.E]
        for idx, e_c in self.blocks:
            row = np.zeros(m)
            row[idx] = 1.0
            rows.append(row)
            rhs.append(e_c)
        for j, i in enumerate(bounded):
            row = np.zeros(m)
            row[[i, C + j]] = 1.0
            rows.append(row)
            rhs.append(self.u[i])
        rows.extend(np.hstack([self.A, np.zeros((len(self.A), bounded.size))]))
        rhs.extend(self.b)
        return np.array(rows), np.array(rhs) / g["T"]

    @property
    def dim(self) -> int:
        """Dimension of the constrained simplex (free directions of the cell volumes)."""
        if self._geometry is not None:
            return self._geometry["dim"]
        return sum(len(i) - 1 for i, _ in self._all_blocks())

    def interior_point(self) -> np.ndarray:
        """A strictly interior configuration of cell volumes (C,)."""
        if self._geometry is None:
            y = np.empty(self.C)
            for idx, e in self._all_blocks():
                y[idx] = e / len(idx)
            return y + self.v_min
        g = self._geometry
        return g["T"] * g["anchor"][:self.C] + self.v_min

    def _all_blocks(self):
        blocks = list(self.blocks)
        if len(self.free):
            blocks.append((self.free, self.free_excess))
        return blocks

    def _null(self):
        """Orthonormal null basis of the scaled constraints (xi = x / w), computed once."""
        g = self._geometry
        if "N" not in g:
            M, r_t = self._system(g)
            g["N"], _ = poly.null_space(poly.normalise_rows(M * g["w"], r_t)[0])
        return g["N"]

    def _directions(self, moves, rng):
        """Move directions (q, m) in x (None for 'rounded'), the pilot's start, the centre."""
        g = self._geometry
        if moves == "exchange":
            d = poly.exchange_directions([i for i, _ in self._all_blocks()], g["m"], g["slack_of"], rng)
            if len(self.A):                            # onto the null space of A_eq as well
                N = self._null()
                d = ((d / g["w"]) @ N) @ N.T * g["w"]
                d = d[np.linalg.norm(d / g["w"], axis=1) > 1e-12]
            return d, g["anchor"], None
        if "centre" not in g:
            g["centre"] = poly.analytic_centre(g["anchor"] / g["w"], self._null())
        return None, g["w"] * g["centre"][0], g["centre"]

    # ------------------------------------------------------------------ sampling
    def sample(self, n, *, seed=None, method="auto", moves="exchange", chains=4, thin=None,
               burn=None, direction="coordinate") -> CellSamples:
        """Draw ``n`` configurations (split equally over ``chains`` for hit-and-run).

        ``method``: 'auto' (exact when only class constraints are given, else hit-and-run),
        'exact' or 'hit-and-run'. ``moves`` (hit-and-run): 'exchange' (default: lines e_i - e_j
        within each block of cells, projected onto the null space of A_eq when given; they adapt
        to every block's scale) or 'rounded' (the null space mapped by the Dikin ellipsoid at the
        analytic centre, checked and, if needed, replaced by a pilot chain's covariance; Newton
        steps cost O(dim^3): meant for dim up to a few hundred).
        ``thin``: steps between stored samples (default: ``dim``, about one sweep); ``burn``:
        stored samples discarded per chain (default 10% of n per chain, at least 50);
        ``direction``: 'coordinate' (the move directions in turn: the kernel's systematic scan) or
        'gaussian' (a random Gaussian combination of them). ``seed``: None or an int; the same
        seed and arguments give bitwise the same samples.
        """
        n = ck.count(n, "n (number of samples)")
        if seed is not None:
            seed = ck.count(seed, "seed", minimum=0)
        if method not in METHODS:
            raise InvalidInputError(f"method must be one of {METHODS}, got {method!r}")
        if method == "exact" and not self.exact_available:
            raise InvalidInputError("method='exact' needs class constraints only; with v_max or A_eq "
                                    "use method='hit-and-run' (or 'auto')")
        if moves not in MOVES:
            raise InvalidInputError(f"moves must be one of {MOVES}, got {moves!r}")
        if direction not in ("coordinate", "gaussian"):
            raise InvalidInputError(f"direction must be 'coordinate' or 'gaussian', got {direction!r}")
        if method == "auto":
            method = "exact" if self.exact_available else "hit-and-run"
        if method == "exact":
            return self._sample_exact(n, seed)
        chains = ck.count(chains, "chains")
        if n % chains:
            raise InvalidInputError(f"chains = {chains} must divide n = {n}")
        if self._geometry is None:
            self._geometry = self._build()
        g = self._geometry
        per_chain = n // chains
        thin = max(g["dim"], 1) if thin is None else ck.count(thin, "thin")
        burn = max(50, per_chain // 10) if burn is None else ck.count(burn, "burn", minimum=0)
        t0 = time.perf_counter()
        out, steps, stuck = self._hit_and_run(n, chains, thin, burn, moves,
                                              direction == "coordinate", seed)
        if not np.all(np.isfinite(out)):
            raise SamplerError("hit-and-run produced non-finite volumes; report the constraint set")
        excess = out[:, :self.C] * g["T"]
        np.maximum(excess, 0.0, out=excess)            # round-off at a face: never below v_min
        samples = CellSamples(excess, self.v_min, f"hit-and-run/{moves}", chains, thin, steps,
                              time.perf_counter() - t0, seed)
        samples.ess = summarise_ess(samples)
        samples.ess["stuck_fraction"] = stuck / max(steps, 1)
        return samples

    def _hit_and_run(self, n, chains, thin, burn, moves, coordinate, seed):
        """``chains`` chains of n / chains samples from distinct pilot points: (samples (n, m)
        in the kernel's variables, steps, stuck steps)."""
        g = self._geometry
        q, per_chain = g["dim"], n // chains
        ss = np.random.SeedSequence(seed)
        setup_seed, *chain_seeds = [int(s.generate_state(1)[0]) for s in ss.spawn(chains + 1)]
        out = np.empty((n, g["m"]))
        steps = stuck = 0
        if q == 0:                                     # a single point: every cell fixed
            out[:] = g["anchor"]
        else:
            seed_kernel_rng(setup_seed)
            directions, x0, centre = self._directions(moves, np.random.default_rng(setup_seed))
            pilot_n = max(100, 25 * chains)
            if centre is not None:
                directions, pilot = poly.rounded_directions(centre[0], centre[1], self._null(), g["w"],
                                                            g["project"], g["anchor"],
                                                            max(pilot_n, 20 * q))
                steps += len(pilot) * q
            else:
                pilot, _ = poly.chain(x0.copy(), directions, g["project"], g["anchor"], pilot_n, q)
                steps += pilot_n * q
            basis = g["project"], g["anchor"]
            for c in range(chains):                    # distinct pilot points start the chains
                x = pilot[len(pilot) - 1 - c * (len(pilot) // chains)].copy()
                seed_kernel_rng(chain_seeds[c])
                if burn:
                    stuck += poly.chain(x, directions, *basis, burn, thin, coordinate)[1]
                block, s = poly.chain(x, directions, *basis, per_chain, thin, coordinate)
                out[c * per_chain:(c + 1) * per_chain] = block
                stuck += s
            steps += (burn + per_chain) * thin * chains
        return out, steps, stuck

    def _sample_exact(self, n, seed):
        t0 = time.perf_counter()
        rng = ck.make_rng(seed)
        excess = np.empty((n, self.C))
        for idx, e in self._all_blocks():
            excess[:, idx] = e * flat_dirichlet(rng, n, len(idx))
        samples = CellSamples(excess, self.v_min, "exact", 1, 1, 0, time.perf_counter() - t0, seed)
        samples.ess = {"min_cell": float(n), "stuck_fraction": 0.0}
        return samples
