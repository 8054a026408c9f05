"""Analyse a DEM run (LIGGGHTS or LAMMPS, any deck): table, summary, OVITO dumps, Fig. 1-3.

    granular-ensembles analyse RUN [--atoms F --pairs F --walls F --deck F] --out DIR

Writes into DIR: the per-grain table (grains.csv) and its summary with the k-gamma fits
(summary.json); for OVITO the per-grain results (grains.dump) and the contact network with its
forces (contacts.dump); and Fig. 1-3 of that one run, the way ``reproduce`` draws them for the
shipped packings: fig1 (Voronoi volumes per face class, ``studies.volumes``), fig2 (pressure per
contact class, ``studies.forces``), fig3 (the s-z link, ``studies.link``), each .png and .pdf,
with the studies' numbers behind them in studies.json and their captions in figures.md. A figure
whose fits the run cannot support (too few interior grains per class for --min-count) is not
drawn; figures.md, studies.json and the terminal say which and why, and the rest is written.
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np
from dem_reference.analysis_summary import add_analysis_options, analysis_options, format_summary
from ensembles.errors import EnsembleError

from . import data, gof
from .args import at_least

#: the figures: (file name, study module, the grains' class columns its fits group by)
FIGURES = (("fig1", "volumes", (("faces", "s"),)),
           ("fig2", "forces", (("contacts", "z"),)),
           ("fig3", "link", (("contacts", "z"), ("faces", "s"))))


# --------------------------------------------------------------------------- terminal text
def _fmt_fit(f, key):
    mo = f.get("moments", {})
    if "error" in mo:
        return f"n={f['n']} ({mo['error']})"
    ml = f.get("mle", {})
    s = f"n={f['n']} moments k={mo['k']:.3g}±{mo['k_err']:.2g} {key}={mo[key]:.4g}"
    if "k" in ml:
        s += f"; MLE k={ml['k']:.3g} {key}={ml[key]:.4g}"
    return s


def format_fitted(s: dict) -> str:
    """The descriptive lines of ``dem_reference``, then the fits and the rattler-rule table."""
    lines = [format_summary(s, sensitivity=False),
             "volumes:  " + _fmt_fit(s["fits"]["volume"], "chi_over_d3"),
             "pressure: " + _fmt_fit(s["fits"]["pressure"], "alpha_inv"),
             "rattler rule sensitivity (pressure, moments):"]
    for row in s["rattler_sensitivity"]:
        mo = row["pressure"].get("moments", {})
        fit = (f"k={mo['k']:.3g} alpha^-1={mo['alpha_inv']:.4g}" if "k" in mo
               else mo.get("error", ""))
        lines.append(f"  {row['rule']:15s} n={row['n']:6d} z={row['mean_contacts'] or 0:.3f} {fit}")
    return "\n".join(lines)


# --------------------------------------------------------------------------- options
def build_parser():
    from .link import MIN_BOOT
    ap = argparse.ArgumentParser(prog="granular-ensembles analyse", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir", nargs="?", default=None,
                    help="run folder (or a run directory holding final/), e.g. a shipped packing; "
                         "its dumps are found by their headers (default: none; optional with "
                         "--atoms and --pairs)")
    ap.add_argument("--atoms", help="the atom dump (default: the one found in DIR)")
    ap.add_argument("--pairs", help="the grain-grain contact dump (default: found in DIR)")
    ap.add_argument("--walls", help="the wall/gran/local dump (default: found in DIR, if any)")
    ap.add_argument("--deck", action="append",
                    help="deck or log naming the local dumps' columns (repeatable; default: the "
                         "ones found in DIR)")
    ap.add_argument("--snapshot", type=int, default=-1,
                    help="snapshot of the atom dump, by index (default -1: the last)")
    ap.add_argument("--timestep", type=int, default=None,
                    help="snapshot by timestep instead of --snapshot (default: not used)")
    ap.add_argument("--out", required=True, help="output folder (created; required: no default)")
    ap.add_argument("--min-count", type=at_least(3, "a class fit needs 3 grains"), default=100,
                    help="fewest interior grains for a class (s or z) to enter the figures' fits "
                         "(default: %(default)s, as the studies)")
    ap.add_argument("--n-boot", default=200,
                    type=at_least(MIN_BOOT, "the sd of fewer replicates is uncertain by > 16%"),
                    help="bootstrap replicates of Fig. 3's errors (default: %(default)s)")
    ap.add_argument("--ks-boot", type=at_least(gof.MIN_KS_BOOT, "the KS p-value's resolution"),
                    default=gof.KS_BOOT,
                    help="refitted resamples of the KS p-values of Fig. 1-2 (default: %(default)s)")
    add_analysis_options(ap)
    return ap


# --------------------------------------------------------------------------- figures
def clean(res):
    """A study result without its private ``_`` entries (fits objects, per-grain arrays)."""
    if isinstance(res, dict):
        return {k: clean(v) for k, v in res.items() if not str(k).startswith("_")}
    return res


def study_result(study, loaded, min_count, n_boot, ks_boot):
    """The per-packing result of ``study`` ('volumes', 'forces', 'link') on a data.Loaded."""
    from . import forces, link, volumes
    if study == "volumes":
        return volumes.analyse_volumes(loaded, min_count, ks_boot=ks_boot)
    if study == "forces":
        return forces.analyse_forces(loaded, min_count, ks_boot=ks_boot)
    return link.analyse_link(loaded, min_count, n_boot)


def why_not(err, table, columns, min_count) -> str:
    """Why a figure was not drawn: the study's error, and the class sizes behind it."""
    grains = table.select(interior=True, rattler=False)
    sizes = []
    for column, symbol in columns:
        keys, counts = np.unique(getattr(grains, column), return_counts=True)
        sizes.append(f"grains per class {symbol}: " + (", ".join(
            f"{int(k)}: {int(n)}" for k, n in zip(keys, counts)) or "none"))
    return (f"{err} ({len(grains)} interior non-rattler grains; {'; '.join(sizes)}; a class "
            f"enters the fits with >= {min_count} grains: give a larger run, or a smaller "
            "--min-count, >= 3)")


def draw_figures(loaded, out, min_count, n_boot, ks_boot):
    """Fig. 1-3 of one run into ``out``: {name: {"study", "files" | "not_drawn", "result"}}."""
    from importlib import import_module
    done = {}
    for name, study, columns in FIGURES:
        module = import_module(f"studies.{study}")
        try:
            res = study_result(study, loaded, min_count, n_boot, ks_boot)
            shown = dict(res, P_wall=res["P_wall"] if res["P_wall"] is not None else "unknown")
            module.figure(shown, os.path.join(out, name))
        except (EnsembleError, np.linalg.LinAlgError) as err:
            # LinAlgError: a weighted line made singular by a class of a few equal values
            text = str(err) if isinstance(err, EnsembleError) else f"a fit is singular ({err})"
            why = why_not(text, loaded.table, columns, min_count)
            done[name] = {"study": study, "not_drawn": why}
            continue
        done[name] = {"study": study, "files": [f"{name}.png", f"{name}.pdf"], "result": clean(res),
                      "caption": module.CAPTION}
    return done


def figures_md(done) -> list[str]:
    lines = []
    for name, d in done.items():
        if "files" in d:
            lines.append(f"Figure {name} ({', '.join(d['files'])}): {d['caption']}")
        else:
            lines.append(f"Figure {name} (studies.{d['study']}) not drawn: {d['not_drawn']}")
    return lines


# --------------------------------------------------------------------------- main
def _name(args) -> str:
    """How results name the run: its folder, else its atom dump (no machine paths)."""
    return data.label(args.dir) if args.dir else "atoms=" + data.label(args.atoms)


def run(args) -> tuple[dict, dict, dict]:
    """(summary, OVITO dump paths, figures) of the run ``args`` names, written into args.out."""
    from dem_reference.analysis import analyse
    from dem_reference.export import export_ovito
    from dem_reference.readers import load
    from ensembles.provenance import provenance, write_json_atomic
    from ensembles.stats.packing import summary_with_fits
    packing = load(args.dir, atoms=args.atoms, pairs=args.pairs, walls=args.walls,
                   deck=args.deck, snapshot=args.snapshot, timestep=args.timestep)
    options = analysis_options(args)
    table = analyse(packing, **options)
    s = summary_with_fits(packing, table)
    prov = provenance(dir=args.dir and data.label(args.dir), atoms=args.atoms, pairs=args.pairs,
                      walls=args.walls, deck=args.deck, step=packing.meta.get("step"),
                      min_count=args.min_count, n_boot=args.n_boot, ks_boot=args.ks_boot, **options)
    s["provenance"] = prov
    os.makedirs(args.out, exist_ok=True)
    table.to_csv(os.path.join(args.out, "grains.csv"))
    write_json_atomic(os.path.join(args.out, "summary.json"), s)
    dumps = export_ovito(args.out, packing, table)
    loaded = data.Loaded(packing, table, _name(args))
    figs = draw_figures(loaded, args.out, args.min_count, args.n_boot, args.ks_boot)
    write_json_atomic(os.path.join(args.out, "studies.json"),
                      {"run": loaded.name, "figures": figs, "provenance": prov})
    with open(os.path.join(args.out, "figures.md"), "w") as fh:
        fh.write("\n\n".join(figures_md(figs)) + "\n")
    return s, dumps, figs


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        s, dumps, figs = run(args)
    except EnsembleError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(format_fitted(s))
    for name, d in figs.items():
        print(f"{name} (studies.{d['study']}): " + ("drawn" if "files" in d
                                                     else "not drawn: " + d["not_drawn"]))
    drawn = [f"{n}.png/pdf" for n, d in figs.items() if "files" in d]
    print(f"wrote {os.path.join(args.out, 'grains.csv')}, summary.json, {dumps['grains']} and "
          f"{dumps['contacts']} (open grains.dump in OVITO, colour by pressure), "
          f"{', '.join(drawn) or 'no figure'}, studies.json and figures.md in {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
