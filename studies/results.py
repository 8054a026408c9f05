"""Typed results the studies pass to each other.

The studies write JSON records (``volumes.json``, ``forces.json``, ``link.json``,
``entropy.json``); the entropy study and ``reproduce`` read them back. These dataclasses are the
typed view of one record: built with ``from_record`` from a record (a dict as written or as
returned by ``analyse_*``), they name every number the other studies use, each a
:class:`Value` (value and 1-sigma error). A record that lacks a key raises
:class:`StudyRecordError` naming the key.
"""
from __future__ import annotations

from dataclasses import dataclass

from ensembles.errors import InvalidInputError


class StudyRecordError(InvalidInputError):
    """A study record (JSON of a study) lacks a key that another study needs."""


def _get(record, *path):
    """record[path[0]][path[1]]...; a missing key is a StudyRecordError naming the path."""
    node = record
    for i, key in enumerate(path):
        if not isinstance(node, dict) or key not in node:
            where = ".".join(str(k) for k in path[: i + 1])
            raise StudyRecordError(f"study record lacks {where!r} (P_wall "
                                   f"{record.get('P_wall') if isinstance(record, dict) else '?'}); "
                                   "rerun the study that writes it")
        node = node[key]
    return node


@dataclass(frozen=True)
class Fit:
    """Goodness of a weighted fit behind a value: chi^2 for dof degrees of freedom."""
    name: str
    chi2: float
    dof: int

    @classmethod
    def of(cls, name, d):
        """Fit(name, d['chi2'], d[dof]) of a record with 'chi2' and 'dof' (or 'ndof'); None
        where the record has no chi^2 (an unweighted fit, or a record of before chi^2)."""
        dof = d.get("dof", d.get("ndof")) if isinstance(d, dict) else None
        chi2 = d.get("chi2") if isinstance(d, dict) else None
        return None if chi2 is None or dof is None else cls(name, float(chi2), int(dof))

    def text(self, named=False):
        return (f"{self.name} " if named else "") + f"{self.chi2:.3g}/{self.dof}"


def fits_of(*pairs):
    """The Fits of (name, record) pairs that have chi^2, as a tuple."""
    return tuple(f for f in (Fit.of(n, d) for n, d in pairs) if f is not None)


@dataclass(frozen=True)
class Value:
    """A number and its 1-sigma error (None where none is known); ``fits``: the weighted fits it
    comes from, each with its chi^2/dof (the error already carries their Birge ratios)."""
    value: float
    err: float | None = None
    fits: tuple = ()

    @classmethod
    def of(cls, record, key, err_key=None, fits=()):
        """Value(record[key], record[err_key]); a missing error key gives err None."""
        return cls(_get(record, key), record.get(err_key) if err_key else None, tuple(fits))

    def as_tuple(self):
        return self.value, self.err

    def chi2_text(self):
        """'9.1/4', or 'k_v(s) 9.1/4; s(z) 2.0/3' for a value of several fits; '' for none."""
        return "; ".join(f.text(named=len(self.fits) > 1) for f in self.fits)


@dataclass(frozen=True)
class Line:
    """A fitted straight line y = slope x + intercept (its chi^2/dof on both values)."""
    slope: Value
    intercept: Value

    @classmethod
    def from_record(cls, d, name="line"):
        fit = fits_of((name, d))
        return cls(Value.of(d, "slope", "slope_err", fit), Value.of(d, "intercept", "intercept_err", fit))


@dataclass(frozen=True)
class ClassFit:
    """The moments fit of one class (face class s or contact number z): theta and grain count."""
    label: int
    count: int
    theta: Value


def class_fits(rows, scale=1.0):
    """{class: ClassFit} of the moments rows in a study's ``classes``, theta divided by ``scale``."""
    return {int(r["class"]): ClassFit(int(r["class"]), r["count"],
                                      Value(r["theta"] / scale, r["theta_err"] / scale))
            for r in rows if r.get("method") == "moments"}


def class_counts(rows):
    """{class: grains} of a study's ``classes`` rows (every method row has the class's count)."""
    return {int(r["class"]): r["count"] for r in rows}


@dataclass(frozen=True)
class VolumesResult:
    """One packing of the volume study at the fixed V_min = 1.325 v_grain (chi in d^3)."""
    P_wall: float
    d3: float
    k_v: Value
    chi: Value
    chi_per_class: Value
    k_v_of_s: Line
    classes: dict

    @classmethod
    def from_record(cls, rec):
        fixed = _get(rec, "by_vmin", "fixed")
        glob = _get(rec, "by_vmin", "fixed", "global")
        return cls(rec.get("P_wall"), _get(rec, "d3"), Value.of(glob, "k_v", "k_err"),
                   Value.of(glob, "chi_over_d3", "chi_err"),
                   Value.of(fixed, "chi_per_class_over_d3", "chi_per_class_err",
                            fits_of(("chi per s", fixed.get("chi_per_class_fit")))),
                   Line.from_record(_get(fixed, "k_v_of_s"), "k_v(s)"),
                   class_fits(_get(fixed, "classes"), _get(rec, "d3")))


@dataclass(frozen=True)
class ForcesResult:
    """One packing of the pressure study (alpha^-1 in newtons)."""
    P_wall: float
    k: Value
    alpha_inv: Value
    alpha_inv_per_class: Value
    k_f_of_z: Line
    classes: dict
    counts: dict

    @classmethod
    def from_record(cls, rec):
        glob, rows = _get(rec, "global"), _get(rec, "classes")
        return cls(rec.get("P_wall"), Value.of(glob, "k", "k_err"),
                   Value.of(glob, "alpha_inv", "alpha_inv_err"),
                   Value.of(rec, "alpha_inv_per_class", "alpha_inv_per_class_err",
                            fits_of(("alpha^-1 per z", rec.get("alpha_inv_per_class_fit")))),
                   Line.from_record(_get(rec, "k_f_of_z"), "k_f(z)"), class_fits(rows), class_counts(rows))


@dataclass(frozen=True)
class LinkResult:
    """One packing of the link study: s(z) and the laws of Eq. 12. Errors of the laws: the
    record's ``errors`` (the larger of the Birge-scaled first-order propagation and the bootstrap
    over grains), else the bootstrap sd of an older record, else None."""
    P_wall: float
    s_of_z: Line
    M_v: Value
    B: Value
    M_f: Value
    D: Value
    M_v_over_M_f: Value
    S_over_N_err: float | None = None
    S_over_N_reps: list | None = None
    dS_dz_err: float | None = None
    dS_dz_choices_err: list | None = None

    @classmethod
    def from_record(cls, rec):
        boot = rec.get("bootstrap", {})
        err = rec.get("errors") or {**boot.get("sd", {}), "M_v_over_M_f": boot.get("M_v_over_M_f_sd")}
        kv, sz, kf = rec.get("k_v_of_s"), _get(rec, "s_of_z"), rec.get("k_f_of_z")
        volume, force = fits_of(("k_v(s)", kv), ("s(z)", sz)), fits_of(("k_f(z)", kf))
        fits = {"M_v": volume, "B": volume, "M_f": force, "D": force}
        law = {k: Value(_get(rec, k), err.get(k), fits[k]) for k in ("M_v", "B", "M_f", "D")}
        return cls(rec.get("P_wall"), Line.from_record(sz, "s(z)"), **law,
                   M_v_over_M_f=Value(_get(rec, "M_v_over_M_f"), err.get("M_v_over_M_f"), volume + force),
                   S_over_N_err=boot.get("S_over_N_sd"), S_over_N_reps=boot.get("S_over_N_reps"),
                   dS_dz_err=boot.get("dS_dz_sd"), dS_dz_choices_err=boot.get("dS_dz_choices_sd"))

    def laws(self):
        """{'M_v', 'B', 'M_f', 'D'}: the values of the four linear laws."""
        return {"M_v": self.M_v.value, "B": self.B.value, "M_f": self.M_f.value, "D": self.D.value}


@dataclass(frozen=True)
class EntropyResult:
    """The entropy study across pressures (None where fewer than two packings were analysed):
    ``variation`` the paper's relative variation of S/N where it is defined (else None, with
    ``why_undefined``), ``constancy`` the record's test of a constant S/N (dict), and the pooled
    Fig. 4 slope with its chi^2/dof."""
    pressures: list
    variation: Value | None
    fig4_slope: Value | None
    constancy: dict | None = None
    why_undefined: str | None = None

    @classmethod
    def from_record(cls, rec):
        c, f4 = _get(rec, "constancy"), _get(rec, "fig4_slope")
        var = None if not c or c.get("relative_variation") is None else \
            Value(c["relative_variation"], c.get("relative_variation_err"), fits_of(("S/N const", c)))
        return cls(_get(rec, "pressures"), var,
                   None if not f4 else Value.of(f4, "slope", "slope_err", fits_of(("Fig. 4", f4))),
                   c, None if not c else c.get("why_undefined"))
