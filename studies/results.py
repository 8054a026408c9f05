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
class Value:
    """A number and its 1-sigma error (None where none is known)."""
    value: float
    err: float | None = None

    @classmethod
    def of(cls, record, key, err_key=None):
        """Value(record[key], record[err_key]); a missing error key gives err None."""
        return cls(_get(record, key), record.get(err_key) if err_key else None)

    def as_tuple(self):
        return self.value, self.err


@dataclass(frozen=True)
class Line:
    """A fitted straight line y = slope x + intercept."""
    slope: Value
    intercept: Value

    @classmethod
    def from_record(cls, d):
        return cls(Value.of(d, "slope", "slope_err"), Value.of(d, "intercept", "intercept_err"))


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
                   Value.of(fixed, "chi_per_class_over_d3", "chi_per_class_err"),
                   Line.from_record(_get(fixed, "k_v_of_s")),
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
                   Value.of(rec, "alpha_inv_per_class", "alpha_inv_per_class_err"),
                   Line.from_record(_get(rec, "k_f_of_z")), class_fits(rows), class_counts(rows))


@dataclass(frozen=True)
class LinkResult:
    """One packing of the link study: s(z) and the laws of Eq. 12, errors from the bootstrap
    over grains (None where the record has no bootstrap)."""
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

    @classmethod
    def from_record(cls, rec):
        boot = rec.get("bootstrap", {})
        sd = boot.get("sd", {})
        law = {k: Value(_get(rec, k), sd.get(k)) for k in ("M_v", "B", "M_f", "D")}
        return cls(rec.get("P_wall"), Line.from_record(_get(rec, "s_of_z")), **law,
                   M_v_over_M_f=Value(_get(rec, "M_v_over_M_f"), boot.get("M_v_over_M_f_sd")),
                   S_over_N_err=boot.get("S_over_N_sd"), S_over_N_reps=boot.get("S_over_N_reps"),
                   dS_dz_err=boot.get("dS_dz_sd"))

    def laws(self):
        """{'M_v', 'B', 'M_f', 'D'}: the values of the four linear laws."""
        return {"M_v": self.M_v.value, "B": self.B.value, "M_f": self.M_f.value, "D": self.D.value}


@dataclass(frozen=True)
class EntropyResult:
    """The entropy study across pressures: the variation of S/N and the Fig. 4 slope (None where
    fewer than two packings were analysed)."""
    pressures: list
    variation: Value | None
    fig4_slope: Value | None

    @classmethod
    def from_record(cls, rec):
        var, f4 = _get(rec, "variation"), _get(rec, "fig4_slope")
        return cls(_get(rec, "pressures"),
                   None if var is None else Value(var, rec.get("variation_err")),
                   None if not f4 else Value.of(f4, "slope", "slope_err"))
