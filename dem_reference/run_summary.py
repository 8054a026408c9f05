"""The final block of a run's record (``final`` in run.json): the box, phi and stresses the deck
wrote (``final/walls.txt`` of the walled deck, ``final/box.txt`` of the periodic one), the full
contact stress and the quality gates from the final dumps, and the gated status.

Used by :mod:`dem_reference.runner` (which re-exports the public names).
"""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from .run_params import boundary_of, box_side, is_periodic


def finish(out: Path, record) -> None:
    """The final block of a run that ended by the deck's criterion or its t_max, with the quality
    gates; a deck-converged run that misses a gate gets the status naming it (``gated_status``),
    the deck's own result stays in ``deck_status``."""
    from .gates import gated_status
    record.pop("final", None)
    record.pop("deck_status", None)
    if record["status"] in ("converged", "max_time"):
        record["final"] = final_summary(out, record)
        record["deck_status"] = record["status"]
        record["status"] = gated_status(record["status"], record["final"].get("gates"),
                                        record["final"].get("gates_error"))


def final_summary(out: Path, record) -> dict:
    """The final block of the run in ``out`` (walls or periodic, by its record's boundary)."""
    if is_periodic(boundary_of(record)):
        return _summary_periodic(out, record)
    return _summary_walls(out, record)


def final_state_exists(folder: Path) -> bool:
    """True if the run folder holds a final state (walls.txt of the walled deck, box.txt of the
    periodic one; in final/ or in the folder itself)."""
    folder = Path(folder)
    return any((d / name).exists() for d in (folder / "final", folder)
               for name in ("walls.txt", "walls.txt.gz", "box.txt", "box.txt.gz"))


def read_box_file(path) -> dict:
    """The periodic deck's final/box.txt: box (3, 2), the deck's contact stress (xx yy zz xy xz
    yz, Pa), step, pressure, status; DumpFormatError if incomplete."""
    from .errors import DumpFormatError
    from .readers import read_lines
    lines = read_lines(Path(path))
    head = lines[0] if lines else ""
    m = re.search(r"step (\d+) P (\S+) status (\S+)", head)
    rows = {ln.split()[0]: ln.split()[1:] for ln in lines[1:] if ln.strip() and ln[0] != "#"}
    need = {"x": 2, "y": 2, "z": 2, "stress": 6}
    if not m or any(len(rows.get(k, ())) != n for k, n in need.items()):
        raise DumpFormatError(f"{path}: not a complete box file of compress_periodic.in (header "
                              "with step/P/status, rows x y z of lo hi and a stress row of 6 "
                              "values); truncated? Resume the run to write it again.")
    return {"box": np.array([[float(v) for v in rows[a]] for a in "xyz"]),
            "stress": np.array([float(v) for v in rows["stress"]]), "step": int(m.group(1)),
            "pressure": float(m.group(2)), "status": m.group(3)}


def _q(s1, s2, s3) -> float:
    """q = sqrt(((s1-s2)^2 + (s2-s3)^2 + (s1-s3)^2)/2) of three principal (or normal) stresses."""
    return math.sqrt(((s1 - s2) ** 2 + (s2 - s3) ** 2 + (s1 - s3) ** 2) / 2)


def _phi(params, box) -> float:
    """The packing fraction of the run's N grains of radius r in ``box`` (3, 2)."""
    vol = float((box[:, 1] - box[:, 0]).prod())
    return int(params["N"]) * 4.0 / 3.0 * math.pi * float(params["r"]) ** 3 / vol


def _deck_check(record) -> dict:
    """The deck's last check of the last invocation: kinetic energy, compression time, full q/p."""
    last = record["invocations"][-1].get("last_check", {})
    return {"kin_over_Pd3": last.get("kin"), "compression_time_s": last.get("tc"),
            "q_over_p_full_deck": last.get("qpf")}


def _summary_walls(out: Path, record) -> dict:
    """The final block of a walled run: box, phi, the walls' stresses and their q/p, and from the
    dumps the full stress and the quality gates."""
    from .readers import read_wall_file
    walls = read_wall_file(out / "final" / "walls.txt")
    box = walls["box"]
    s = walls["stress"]
    sig = [0.5 * (s[0] + s[1]), 0.5 * (s[2] + s[3]), 0.5 * (s[4] + s[5])]
    pw = sum(sig) / 3
    block = {"step": walls["step"], "status": walls["status"], "box": box.tolist(),
             "phi_walls": _phi(record["parameters"], box), "wall_stress_Pa": s.tolist(),
             "p_walls_Pa": pw, "q_over_p": _q(*sig) / pw, **_deck_check(record)}
    # the walls' q/p above sees normal stresses only; the full tensor (grain-grain and wall
    # contacts, shear included: the paper's q/p) comes from the final dumps
    return _from_dumps(out, record, block, contact_p=False)


def _summary_periodic(out: Path, record) -> dict:
    """The final block of a periodic run: box, phi, the deck's contact stress, and from the dumps
    the full stress and the quality gates."""
    bf = read_box_file(out / "final" / "box.txt")
    box = bf["box"]
    p = record["parameters"]
    xx, yy, zz, xy, xz, yz = bf["stress"]
    ev = np.linalg.eigvalsh(np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]))
    pc = float(ev.sum() / 3)
    q = _q(ev[0], ev[1], ev[2])
    block = {"step": bf["step"], "status": bf["status"], "box": box.tolist(),
             "box_strain": float(1.0 - (box[0, 1] - box[0, 0]) / box_side(p)),
             "phi": _phi(p, box), "contact_stress_deck_Pa": bf["stress"].tolist(),
             "p_contacts_deck_Pa": pc, "p_over_P_deck": pc / float(record["pressure"]),
             "q_over_p": q / pc if pc else None, **_deck_check(record)}
    return _from_dumps(out, record, block, contact_p=True)


def _from_dumps(out: Path, record, block: dict, contact_p: bool) -> dict:
    """Add to ``block`` what the final dumps give: the full contact stress's q/p and largest shear
    (``contact_p``: its p too) and the quality gates (dem_reference.gates: stress / P_target,
    quarters along each axis, q/p with shear); an error is recorded, never raised."""
    try:
        from .stress import stress
        from .readers import load
        packing = load(out)
        full = stress(packing)
        if contact_p:
            block["p_contacts_Pa"] = full["p"]
        block["q_over_p_full"] = full["q_over_p"]
        block["max_shear_over_p"] = full["max_shear_over_p"]
    except Exception as err:       # noqa: BLE001 - a summary must not lose the run record
        block["q_over_p_full"] = block["gates"] = None
        block["q_over_p_full_error"] = block["gates_error"] = f"{type(err).__name__}: {err}"
        return block
    try:
        from .gates import evaluate
        block["gates"] = evaluate(packing, target=float(record["pressure"]))
    except Exception as err:       # noqa: BLE001 - as above: the record is kept, the status says so
        block["gates"], block["gates_error"] = None, f"{type(err).__name__}: {err}"
    return block
