"""The paper's section-4 numbers, read from ``studies/paper_targets.json`` (their one home).

    >>> from studies import paper
    >>> paper.target("volumes.k_v_of_s.slope")
    Value(value=2.9, err=0.1)

A target is addressed by its dotted path in the file; a number there is a value without an
error, a two-element list [value, 1-sigma]. Values at P_wall = 55.5 Pa unless the file says
otherwise.
"""
from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources

from ensembles.errors import InvalidInputError

from .results import Value

FILE = "paper_targets.json"


class PaperTargetError(InvalidInputError, KeyError):
    """No numeric paper target at the dotted path asked for."""

    def __str__(self):                       # KeyError would quote the message
        return str(self.args[0])


@lru_cache(maxsize=1)
def targets() -> dict:
    """The whole file as a dict (read once)."""
    return json.loads(resources.files(__package__).joinpath(FILE).read_text())


def target(path: str) -> Value:
    """The paper's number at ``path`` (e.g. ``"forces.k_f_of_z.slope"``) as a Value."""
    node = targets()
    for i, key in enumerate(path.split(".")):
        if not isinstance(node, dict) or key not in node:
            here = ".".join(path.split(".")[:i]) or "the top level"
            options = ", ".join(node) if isinstance(node, dict) else "none (a number)"
            raise PaperTargetError(f"no paper target {path!r} in {FILE}: under {here} are {options}")
        node = node[key]
    if isinstance(node, bool) or not _numeric(node):
        raise PaperTargetError(f"paper target {path!r} is not a number or [value, error] pair: {node!r}")
    return Value(*node) if isinstance(node, list) else Value(node)


def _numeric(node) -> bool:
    if isinstance(node, list):
        return len(node) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in node)
    return isinstance(node, (int, float))


def line_label(path: str, var: str) -> str:
    """'paper: 2.9 s - 19' for the line at ``path`` (slope and intercept) in the variable ``var``."""
    a, b = target(f"{path}.slope").value, target(f"{path}.intercept").value
    return f"paper: {a:g} {var} {'-' if b < 0 else '+'} {abs(b):g}"
