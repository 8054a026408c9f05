"""Column layouts of the local computes of LIGGGHTS and LAMMPS, and what a deck or log says of a run.

A local dump names its columns ``c_ID[k]`` (k-th column of compute ID). What column k holds follows
from the compute's definition:

* LIGGGHTS ``compute ID group pair/gran/local KEYWORDS`` / ``wall/gran/local KEYWORDS``: the
  columns come in LIGGGHTS' own fixed order (``LIGGGHTS_ORDER``: pos vel id force force_normal
  ... whatever order the keywords were written in; no keyword = pos vel id force torque history
  contactArea). ``history`` adds as many columns as the contact model stores; they are counted
  from the dump (its highest column index) when the dump writes the last column.
* LAMMPS ``compute ID group pair/local VALUES`` and ``property/local VALUES``: one column per value,
  in the order written. For the granular pair styles ``fx fy fz`` are the normal force on the
  first atom and ``p1 p2 p3`` its tangential force (``pair_style granular``, ``gran/*``), so these
  are named ``fnx fny fnz`` and ``ftx fty ftz``; ``patom1 patom2`` are ``id1 id2``.

:func:`parse_deck` reads the compute definitions, the ``boundary`` flags and the planar
``fix wall/gran`` walls of a deck or log (``${var}`` of plain-valued variables substituted).
"""
from __future__ import annotations

import re

from .errors import DumpFormatError

#: LIGGGHTS 3.8 compute pair/gran/local and wall/gran/local: keyword -> (pair columns, wall
#: columns), in the order LIGGGHTS writes them (src/compute_pair_gran_local.cpp). ``history``
#: stands for a variable number of columns (h1, h2, ...).
LIGGGHTS_ORDER = {
    "pos": (("x1", "y1", "z1", "x2", "y2", "z2"), ("wcpx", "wcpy", "wcpz", "x", "y", "z")),
    "vel": (("vx1", "vy1", "vz1", "vx2", "vy2", "vz2"), ("vwx", "vwy", "vwz", "vx", "vy", "vz")),
    "id": (("id1", "id2", "periodic"), ("wall", "tri", "id")),
    "force": (("fx", "fy", "fz"),) * 2,
    "force_normal": (("fnx", "fny", "fnz"),) * 2,
    "force_tangential": (("ftx", "fty", "ftz"),) * 2,
    "torque": (("tx", "ty", "tz"),) * 2,
    "torque_normal": (("tnx", "tny", "tnz"),) * 2,
    "torque_tangential": (("ttx", "tty", "ttz"),) * 2,
    "history": ((), ()),
    "contactArea": (("area",),) * 2,
    "delta": (("delta",),) * 2,
    "contactPoint": (("cpx", "cpy", "cpz"),) * 2,
    "ms_id": (("ms1", "ms2"), ("ms0", "ms")),
    "heatFlux": (("heatflux",),) * 2,        # LIGGGHTS writes it into the last column
}
LIGGGHTS_DEFAULT = ("pos", "vel", "id", "force", "torque", "history", "contactArea")
#: LAMMPS compute pair/local and property/local values -> column names (granular pair styles)
LAMMPS_NAMES = {"fx": "fnx", "fy": "fny", "fz": "fnz", "p1": "ftx", "p2": "fty", "p3": "ftz",
                "p4": "ftmag", "force": "fnmag", "patom1": "id1", "patom2": "id2"}
#: compute styles whose columns this module can name
STYLES = {"pair/gran/local": "pair", "wall/gran/local": "wall", "pair/local": "lammps",
          "property/local": "lammps"}


def local_names(kind: str, keywords, n_history: int | None = None) -> list[str]:
    """Column names of a LIGGGHTS ``pair``/``wall`` gran/local compute defined with ``keywords``
    (any order; an empty list is LIGGGHTS' default set). ``history`` needs ``n_history``."""
    if kind not in ("pair", "wall"):
        raise DumpFormatError(f"unknown gran/local kind {kind!r}: 'pair' or 'wall'")
    keywords = list(keywords) or list(LIGGGHTS_DEFAULT)
    unknown = [k for k in keywords if k not in LIGGGHTS_ORDER]
    if unknown:
        raise DumpFormatError(f"unknown {kind}/gran/local keyword(s) {unknown}; known: "
                              f"{list(LIGGGHTS_ORDER)}")
    names = []
    for k, (pair, wall) in LIGGGHTS_ORDER.items():
        if k not in keywords:
            continue
        if k == "history":
            if n_history is None:
                raise DumpFormatError(f"{kind}/gran/local with 'history': the number of history "
                                      "columns is unknown; dump every column of the compute")
            names.extend(f"h{i + 1}" for i in range(n_history))
        else:
            names.extend(pair if kind == "pair" else wall)
    return names


def lammps_names(values) -> list[str]:
    """Column names of a LAMMPS ``pair/local`` or ``property/local`` compute (values in order)."""
    return [LAMMPS_NAMES.get(v, v) for v in values]


def column_names(layout, n_columns_used: int) -> list[str]:
    """Names of the columns of a compute ``layout`` = (style kind, keywords); ``n_columns_used``:
    the highest column index a dump asks for (fixes the number of history columns)."""
    kind, keywords = layout
    if kind == "lammps":
        return lammps_names(keywords)
    if "history" not in (list(keywords) or LIGGGHTS_DEFAULT):
        return local_names(kind, keywords)
    base = len(local_names(kind, keywords, n_history=0))
    return local_names(kind, keywords, n_history=max(n_columns_used - base, 0))


# --------------------------------------------------------------------------- decks and logs
_VAR = re.compile(r"\$\{(\w+)\}|\$(\w)")
_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def _substitute(line: str, variables: dict) -> str | None:
    """The line with ``${v}`` / ``$v`` replaced, or None if a variable is unknown."""
    missing = []

    def repl(m):
        name = m.group(1) or m.group(2)
        if name not in variables:
            missing.append(name)
            return m.group(0)
        return variables[name]
    out = _VAR.sub(repl, line)
    return None if missing else out


def _logical_lines(text: str):
    """Command lines of a deck or log: comments dropped, ``&`` continuations joined."""
    buf = ""
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].rstrip()
        if line.endswith("&"):
            buf += line[:-1] + " "
            continue
        line, buf = (buf + line).strip(), ""
        if line:
            yield line


def _plane(args):
    """[(axis, 'lo'|'hi'|None, value)] of the plane walls in a ``fix wall/gran`` argument list:
    LIGGGHTS ``primitive type T xplane X`` (side found later from the grains), LAMMPS
    ``xplane LO HI`` (either may be NULL)."""
    planes = []
    for k, tok in enumerate(args):
        if tok not in ("xplane", "yplane", "zplane"):
            continue
        axis = "xyz".index(tok[0])
        rest = args[k + 1:k + 3]
        if "primitive" in args:                                      # LIGGGHTS: one value
            if rest and _NUMBER.match(rest[0]):
                planes.append((axis, None, float(rest[0])))
        else:                                                        # LAMMPS: lo hi (or NULL)
            for side, tok2 in zip(("lo", "hi"), rest):
                if _NUMBER.match(tok2):
                    planes.append((axis, side, float(tok2)))
    return planes


def parse_deck(text: str) -> dict:
    """What a deck or log says: ``computes`` {id: (kind, keywords)}, ``boundary`` (3 strings or
    None), ``planes`` [(axis, 'lo'|'hi'|None, position)] of planar ``fix wall/gran`` walls,
    ``mesh_walls`` (True if a wall/gran fix uses meshes), ``engine`` ('liggghts', 'lammps', None)."""
    variables, computes, planes = {}, {}, []
    boundary, mesh_walls = None, False
    engine = "liggghts" if ("LIGGGHTS" in text or "pair/gran/local" in text
                            or "model hertz" in text) else None
    for line in _logical_lines(text):
        tok = line.split()
        if tok[0] == "variable" and len(tok) >= 4 and tok[2] in ("index", "string", "equal"):
            if _NUMBER.match(tok[3]) or tok[2] != "equal":
                variables.setdefault(tok[1], tok[3])     # index: the first definition wins
            continue
        line = _substitute(line, variables)
        if line is None:
            continue
        tok = line.split()
        if tok[0] == "boundary" and len(tok) >= 4:
            boundary = tok[1:4]
        elif tok[0] == "compute" and len(tok) >= 4 and tok[3] in STYLES:
            kind = STYLES[tok[3]]
            keywords = tok[4:]
            if kind == "lammps":
                keywords = keywords[:keywords.index("cutoff")] if "cutoff" in keywords else keywords
            computes[tok[1]] = (kind, tuple(keywords))
        elif tok[0] == "fix" and len(tok) >= 4 and tok[3] == "wall/gran":
            if "mesh" in tok[4:]:
                mesh_walls = True
            planes.extend(_plane(tok[4:]))
        elif tok[0] == "pair_style" and len(tok) > 1:
            if tok[1] == "granular" or tok[1].startswith("gran/"):
                engine = engine or "lammps"
    return {"computes": computes, "boundary": boundary, "planes": planes,
            "mesh_walls": mesh_walls, "engine": engine}


# --------------------------------------------------------------------------- our deck's computes
#: the local computes of decks/compress.in (the keyword lists the shipped dumps were written with)
PAIR_KEYWORDS = ("pos", "id", "force", "force_normal", "force_tangential", "contactPoint")
WALL_KEYWORDS = ("id", "force", "contactPoint")
COMPUTE_KEYWORDS = {"pgl": ("pair", PAIR_KEYWORDS), "wgl": ("wall", WALL_KEYWORDS)}


class Layouts(dict):
    """{compute ID: (kind, keywords)}; ``builtin``: the IDs known only from our deck's defaults
    (a dump of theirs must write every column, else its layout is not ours)."""

    def __init__(self, *args, builtin=(), **kw):
        super().__init__(*args, **kw)
        self.builtin = set(builtin)

    def override(self, other: dict, source: str = "") -> "Layouts":
        """A copy with ``other``'s definitions replacing ours (they are no longer built-in)."""
        out = Layouts(self, builtin=self.builtin - set(other))
        for cid, (kind, kws) in other.items():
            out[cid] = (kind, tuple(kws))
        return out


def builtin_layouts() -> Layouts:
    """Our deck's computes ``pgl`` and ``wgl`` (used where no deck or log defines them)."""
    return Layouts(COMPUTE_KEYWORDS, builtin=COMPUTE_KEYWORDS)
