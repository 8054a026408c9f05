"""Conditioned force ensembles: what a user knows about a force network, as cvxpy constraints.

``model.force_variables()`` gives the model's force variables as cvxpy expressions, in newtons
(``ForceVariables``: normal and tangential forces per contact, the total pressure, per-grain
pressures and the boundary force moment of a cluster). Constraints on them,

    v = cluster.force_variables()
    cluster.sample(alpha, n, constraints=[v.normal[3] == 0.012, v.pressure <= 2.0,
                                          cp.norm(v.tangential[5]) <= 0.3 * v.normal[5]])

are affine equalities, affine inequalities and second-order cones ||A f + b|| <= c . f + d
(a positive multiple of a 2-norm on the left). ``compile_constraints`` turns them into arrays
once: each side is affine in the single variable vector, so its coefficients are the
expression's gradient (``Expression.grad``) and its offset its value at zero. Anything else
(a non-convex or non-DCP constraint, an exponential or semidefinite cone, integer variables,
variables of another model) raises ``UnsupportedConstraintError`` naming the constraint.

The sampler (``samplers.conditioned``) adds the equalities to the balance rows and intersects
every chord with the inequalities and cones (a cone's chord is the Coulomb cone's quadratic:
``ensembles.kernels.cone.soc_interval``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from ..errors import InvalidInputError


class UnsupportedConstraintError(InvalidInputError):
    """A constraint the conditioned sampler cannot take (it names the constraint and why)."""


@dataclass(frozen=True)
class Conditions:
    """Compiled constraints on the force variables x (newtons): E x = e, G x <= h, and cones
    ||A_k x + b_k|| <= c_k . x + d_k (A, b stacked; rows ``soc_ptr[k]:soc_ptr[k+1]``)."""

    E: np.ndarray
    e: np.ndarray
    G: np.ndarray
    h: np.ndarray
    soc_ptr: np.ndarray
    soc_A: np.ndarray
    soc_b: np.ndarray
    soc_c: np.ndarray
    soc_d: np.ndarray

    @property
    def n_soc(self) -> int:
        return len(self.soc_d)

    def scaled(self, alpha: float) -> "Conditions":
        """The same constraints in the samplers' units (forces times alpha)."""
        return Conditions(self.E, alpha * self.e, self.G, alpha * self.h, self.soc_ptr,
                          self.soc_A, alpha * self.soc_b, self.soc_c, alpha * self.soc_d)


class ForceVariables:
    """cvxpy expressions of a model's force variables, in newtons.

    - ``x``: the variable vector itself (normal forces, then tangential coordinates);
    - ``normal``: (contacts,) normal force magnitudes f_c;
    - ``tangential``: (contacts, d) tangential force vectors t_c (None when mu = 0);
    - ``pressure``: the total sum of p over the grains (a single grain: its p);
    - clusters: ``grain_pressure`` (grains,) p_i, and with free or stress boundaries
      ``moment`` (6,): the symmetric part of the boundary contacts' total force moment, in
      ``contact_network.moment_rows``' order (xx, yy, zz, xy, xz, yz).
    Contacts are the model's force-carrying contacts in its own order (a cluster with fixed
    boundaries: its free contacts only)."""

    def __init__(self, model):
        import cvxpy as cp
        cone = model.cone
        z, d = cone.z, cone.d
        self.x = cp.Variable(cone.m, name="forces")
        self.normal = self.x[:z]
        self.tangential = None
        if cone.frictional:
            blocks = sparse.block_diag(list(cone.tangents), format="csr")     # (z d, z (d-1))
            self.tangential = cp.reshape(blocks @ self.x[z:], (z, d), order="C")
        self.pressure = cone.c @ self.x
        incidence = getattr(model, "_incidence", None)
        if incidence is not None:
            self.grain_pressure = incidence @ self.normal + model.fixed_pressure
        rows = getattr(model, "moment_rows", None)
        self.moment = rows() @ self.x if rows is not None and model.boundary != "fixed" else None


def _affine(expr, x, what):
    """(A, b) with expr = A x + b, flattened in cvxpy's (column-major) order."""
    if not expr.is_affine():
        raise UnsupportedConstraintError(f"{what}: {expr} is not affine in the forces")
    saved = x.value
    x.value = np.zeros(x.shape)
    try:
        b = np.asarray(expr.value, dtype=float).ravel(order="F")
        grad = expr.grad.get(x) if expr.variables() else None
    finally:
        x.value = saved
    a = np.zeros((b.size, x.size)) if grad is None else sparse.csc_matrix(grad).T.toarray()
    return a.reshape(b.size, x.size), b


def _norm_of(expr):
    """(scale, argument) when expr is scale * ||argument||_2 with a constant scale > 0, else None."""
    from cvxpy.atoms.affine.binary_operators import MulExpression, multiply
    from cvxpy.atoms.pnorm import Pnorm
    if isinstance(expr, Pnorm) and expr.p == 2 and expr.axis is None:
        return 1.0, expr.args[0]
    if isinstance(expr, (MulExpression, multiply)):
        a, b = expr.args
        for const, other in ((a, b), (b, a)):
            if const.is_constant() and const.size == 1 and float(const.value) > 0:
                inner = _norm_of(other)
                if inner is not None:
                    return float(const.value) * inner[0], inner[1]
    return None


def compile_constraints(variables: ForceVariables, constraints) -> Conditions:
    """The arrays of ``constraints`` (cvxpy constraints on ``variables``); see the module."""
    import cvxpy as cp
    from cvxpy.constraints import SOC, Equality, Inequality, NonNeg, NonPos, Zero
    x = variables.x
    eq, ineq, socs = [], [], []
    for k, con in enumerate(constraints):
        what = f"constraint {k} ({con})"
        if not isinstance(con, cp.constraints.constraint.Constraint):
            raise UnsupportedConstraintError(f"{what}: not a cvxpy constraint (write e.g. "
                                             "v.normal[0] == 0.01 or v.pressure <= 2.0)")
        others = [v for v in con.variables() if v is not x]
        if others:
            raise UnsupportedConstraintError(
                f"{what}: refers to variables {[v.name() for v in others]} that are not this "
                "model's force variables (use model.force_variables() of the model you sample)")
        if isinstance(con, Equality):
            eq.append(_affine(con.args[0] - con.args[1], x, what))
        elif isinstance(con, Zero):
            eq.append(_affine(con.args[0], x, what))
        elif isinstance(con, (NonPos, NonNeg)):
            a, b = _affine(con.args[0], x, what)
            ineq.append((a, b) if isinstance(con, NonPos) else (-a, -b))
        elif isinstance(con, Inequality):
            lhs, rhs = con.args
            if (lhs - rhs).is_affine():
                ineq.append(_affine(lhs - rhs, x, what))
                continue
            norm = _norm_of(lhs)
            if norm is None or not rhs.is_affine():
                raise UnsupportedConstraintError(
                    f"{what}: only affine inequalities and second-order cones "
                    "c * cp.norm(affine) <= affine (c > 0) are supported")
            a, b = _affine(norm[1], x, what)
            c, d = _affine(rhs, x, what)
            if c.shape[0] != 1:
                raise UnsupportedConstraintError(f"{what}: the right side of a cone must be a scalar")
            socs.append((norm[0] * a, norm[0] * b, c[0], d[0]))
        elif isinstance(con, SOC) and con.args[0].size == 1 and con.axis == 0:
            a, b = _affine(con.args[1], x, what)
            c, d = _affine(con.args[0], x, what)
            socs.append((a, b, c[0], d[0]))
        else:
            raise UnsupportedConstraintError(
                f"{what}: a {type(con).__name__} constraint is not supported (affine equalities, "
                "affine inequalities and second-order cones are; no exponential, power or "
                "semidefinite cones, no integer variables)")
    return _stack(eq, ineq, socs, x.size)


def _stack(eq, ineq, socs, m) -> Conditions:
    def rows(pairs):
        if not pairs:
            return np.zeros((0, m)), np.zeros(0)
        return np.vstack([a for a, _ in pairs]), np.concatenate([b for _, b in pairs])
    E, e0 = rows(eq)
    G, h0 = rows(ineq)
    ptr = np.concatenate([[0], np.cumsum([len(b) for _, b, _, _ in socs])]).astype(np.int64)
    soc_a = np.vstack([a for a, _, _, _ in socs]) if socs else np.zeros((0, m))
    soc_b = np.concatenate([b for _, b, _, _ in socs]) if socs else np.zeros(0)
    soc_c = np.vstack([c for _, _, c, _ in socs]) if socs else np.zeros((0, m))
    soc_d = np.array([d for _, _, _, d in socs], dtype=float)
    # E x + e0 = 0 -> E x = -e0; G x + h0 <= 0 -> G x <= -h0
    return Conditions(E, -e0, G, -h0, ptr, soc_a, soc_b, soc_c, soc_d)
