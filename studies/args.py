"""Argument types of the study commands: bad values are refused by argparse before any work,
with a message that says what is wrong and what to give instead (exit status 2, no traceback)."""
from __future__ import annotations

import argparse
import os

__all__ = ["at_least", "existing_file", "packing_folder"]

#: the final-state files a packing folder holds (each may be gzipped; see dem_reference.load):
#: the grains and contacts, and the walls' dump and forces or a periodic box's box.txt
PACKING_FILES = ("atoms.dump", "pairs.dump")
BOUNDARY_FILES = (("walls.dump", "walls.txt"), ("box.txt",))


def at_least(minimum: int, why: str = ""):
    """An argparse type: an integer >= ``minimum`` (``why`` says why in the message)."""
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{value} is too small: give an integer >= {minimum}"
                                             + (f" ({why})" if why else ""))
        return value
    parse.__name__ = f"integer >= {minimum}"
    return parse


def packing_folder(text):
    """An argparse type: a packing folder (a run directory holding final/, or a folder of final
    dumps such as dem_reference/packings/P55.5) with every final-state file."""
    if not os.path.isdir(text):
        raise argparse.ArgumentTypeError(
            f"{text}: no such directory; give a packing folder (a run directory holding final/, or a "
            "folder of final dumps such as dem_reference/packings/P55.5), or leave --packing out for "
            "every shipped packing")
    final = os.path.join(text, "final") if os.path.isdir(os.path.join(text, "final")) else text
    def lacks(names):
        return [n for n in names if not any(os.path.exists(os.path.join(final, n + e)) for e in ("", ".gz"))]
    missing = lacks(PACKING_FILES)
    boundary = [lacks(names) for names in BOUNDARY_FILES]
    if all(boundary):            # neither the walls' files nor a periodic box's: name the walls'
        missing += boundary[0] + [f"(or, periodic: {', '.join(BOUNDARY_FILES[1])})"]
    if missing:
        raise argparse.ArgumentTypeError(
            f"{final}: not a finished packing, it lacks {', '.join(missing)} (or .gz); did the run "
            "finish? (python -m dem_reference run ... --out DIR resumes it)")
    return text


def existing_file(text):
    """An argparse type: a file that exists."""
    if not os.path.isfile(text):
        raise argparse.ArgumentTypeError(f"{text}: no such file; give the JSON the study wrote "
                                         "(e.g. results/volumes/volumes.json of studies.volumes)")
    return text
