"""Corrections of two LIGGGHTS 3.8 reporting quirks of the local contact computes.

``compute pair/gran/local`` and ``wall/gran/local`` evaluate every contact once more after the
force pass. The deck runs its output steps at a tiny time step, so that pass agrees with the applied
forces to ~1e-10 for sticking contacts, but not in two cases:

* frictionless walls: the reported wall force holds the tangential damping term, which LIGGGHTS
  does not apply (the Coulomb cap is 0). :func:`project_wall_forces` keeps the normal component.
* sliding grain-grain contacts (|Ft| = mu |Fn| in the force pass): the second pass may take the
  sticking branch and report the tangential spring force plus damping, up to tens of times the
  Coulomb limit. :func:`repair_sliding` recovers the applied forces of those contacts from the
  atoms' total forces (which LIGGGHTS applied): per grain, the atom force minus the other contacts,
  solved by least squares over the graph of sliding contacts (two grain equations per contact, so
  the system is overdetermined and its residual measures the repair).
"""
from __future__ import annotations

import numpy as np


def project_wall_forces(wall_index, wall_force):
    """Keep the component of each wall force along its wall's normal axis (index // 2)."""
    out = np.zeros_like(wall_force)
    rows = np.arange(len(wall_index))
    axis = np.asarray(wall_index) // 2
    out[rows, axis] = wall_force[rows, axis]
    return out


def sliding(force_normal, force_tangential, mu, rtol=1e-6):
    """Contacts whose reported tangential force is at or above the Coulomb limit."""
    fn = np.linalg.norm(force_normal, axis=1)
    ft = np.linalg.norm(force_tangential, axis=1)
    return ft >= (1 - rtol) * mu * fn


def repair_sliding(rows, force, force_normal, force_tangential, wall_rows, wall_force,
                   atom_force, mu):
    """Return (force, force_tangential, info) with the sliding contacts' forces recovered.

    ``rows`` (M, 2): grain rows of each contact (force on the first); ``wall_rows``: grain row of
    each wall contact; ``atom_force`` (N, 3): the grains' total forces.
    """
    slide = np.nonzero(sliding(force_normal, force_tangential, mu))[0]
    info = {"sliding_contacts": int(slide.size), "repair_residual": 0.0}
    if slide.size == 0:
        return force, force_tangential, info
    known = np.zeros_like(atom_force)
    keep = np.ones(len(rows), bool)
    keep[slide] = False
    np.add.at(known, rows[keep, 0], force[keep])
    np.add.at(known, rows[keep, 1], -force[keep])
    np.add.at(known, wall_rows, wall_force)
    grains, local = np.unique(rows[slide].ravel(), return_inverse=True)
    local = local.reshape(-1, 2)
    A = np.zeros((grains.size, slide.size))
    cols = np.arange(slide.size)
    A[local[:, 0], cols] += 1.0
    A[local[:, 1], cols] -= 1.0
    b = atom_force[grains] - known[grains]
    x, *_ = np.linalg.lstsq(A, b, rcond=None)
    scale = np.abs(b).sum(axis=1).max() + 1e-300
    info["repair_residual"] = float(np.abs(A @ x - b).max() / scale)
    force, force_tangential = force.copy(), force_tangential.copy()
    force[slide] = x
    force_tangential[slide] = x - force_normal[slide]
    info["sliding_index"] = slide
    return force, force_tangential, info
