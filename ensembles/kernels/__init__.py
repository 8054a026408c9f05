"""Numba kernels: small pure functions on arrays, shared by the force and volume samplers.

- ``cone``: the Coulomb cone |tau| <= mu f of one contact (its quadratic along a line, the chord
  it cuts, the gradient of its section) — the one home of that geometry for compiled code;
- ``hit_and_run``: chords, exact steps along them, hit-and-run chains (dense and sparse
  directions), the exit time along a ray;
- ``billiard``: the billiard walk's straight flight and specular reflections;
- ``ldl``: sparse LDL^T solves and the selected inverse (Riemannian HMC's metric).

Nothing here imports the rest of the package.
"""
