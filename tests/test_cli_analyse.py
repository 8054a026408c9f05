"""``granular-ensembles analyse`` (studies.analyse_run): the per-grain table, the summary, the OVITO
dumps and Fig. 1-3 of one run, a shipped packing or a foreign run given as files; the numbers
behind the figures are the studies' own."""
import json

import numpy as np
import pytest

import dem_reference
from dem_reference.synthetic import synthetic_packing
from ensembles.cli import main as cli
from ensembles.stats.packing import summary_with_fits
from studies import data, forces, link, volumes
from studies.analyse_run import build_parser, clean

from test_dem_foreign import _foreign

BOOT = ["--n-boot", "20", "--ks-boot", "20"]
OUTPUTS = ("grains.csv", "summary.json", "grains.dump", "contacts.dump", "studies.json",
           "figures.md")


def _read(out, name):
    with open(out / name) as fh:
        return json.load(fh)


def _same_numbers(got, want, path=""):
    """Every number (and string, list, None) of ``want`` in ``got``, floats to 1e-12."""
    if isinstance(want, dict):
        for k, v in want.items():
            _same_numbers(got[str(k)], v, f"{path}.{k}")
    elif isinstance(want, (list, tuple)):
        assert len(got) == len(want), path
        for k, (g, w) in enumerate(zip(got, want)):
            _same_numbers(g, w, f"{path}[{k}]")
    elif isinstance(want, (float, np.floating)) and not np.isfinite(want):
        assert got is None or not np.isfinite(got), path
    elif isinstance(want, (int, float, np.integer, np.floating)) and not isinstance(want, bool):
        assert got == pytest.approx(float(want), rel=1e-12, abs=1e-300), path
    else:
        assert got == want, path


def _check_figures(out, loaded, min_count):
    """Fig. 1-3 written, and studies.json holding what the studies compute on ``loaded``."""
    rec = _read(out, "studies.json")["figures"]
    want = {"fig1": volumes.analyse_volumes(loaded, min_count, ks_boot=20),
            "fig2": forces.analyse_forces(loaded, min_count, ks_boot=20),
            "fig3": link.analyse_link(loaded, min_count, 20)}
    for name, res in want.items():
        assert (out / f"{name}.png").stat().st_size > 0 and (out / f"{name}.pdf").stat().st_size > 0
        assert rec[name]["files"] == [f"{name}.png", f"{name}.pdf"]
        _same_numbers(rec[name]["result"], clean(res), name)
    assert "Figure fig3 (fig3.png, fig3.pdf): Fig. 3." in (out / "figures.md").read_text()
    return rec


def test_analyse_a_shipped_packing(tmp_path, capsys):
    folder = dem_reference.reference(55.5)
    out = tmp_path / "out"
    assert cli(["analyse", str(folder), "--out", str(out), *BOOT]) == 0
    for name in OUTPUTS:
        assert (out / name).exists(), name
    pk, table = data.analysed(folder)
    got = dem_reference.GrainTable.from_csv(out / "grains.csv")
    for c in ("id", "volume", "faces", "contacts", "pressure", "interior", "rattler"):
        assert np.array_equal(got[c], table[c]), c
    s = _read(out, "summary.json")
    _same_numbers(s["fits"], summary_with_fits(pk, table)["fits"], "fits")
    rec = _check_figures(out, folder, 100)
    assert rec["fig1"]["result"]["folder"] == "dem_reference/packings/P55.5"
    assert rec["fig2"]["result"]["P_wall"] == 55.5
    assert "fig3 (studies.link): drawn" in capsys.readouterr().out


@pytest.fixture(scope="module")
def small():
    pk = synthetic_packing(120, 0.5, seed=2)
    pk.meta["step"] = 500
    return pk


def test_analyse_a_foreign_run_given_as_files(small, tmp_path):
    run = _foreign(small, tmp_path / "run")
    files = {"atoms": run / "grains.txt", "pairs": run / "contacts.txt", "deck": run / "in.deck"}
    out = tmp_path / "out"
    assert cli(["analyse", "--out", str(out), "--min-count", "10", "--interior-diameters", "0",
                *BOOT, *[a for k, f in files.items() for a in (f"--{k}", str(f))]]) == 0
    for name in OUTPUTS:
        assert (out / name).exists(), name
    pk = dem_reference.load(**files)
    table = dem_reference.analyse(pk, interior_diameters=0.0)
    got = dem_reference.GrainTable.from_csv(out / "grains.csv")
    assert np.array_equal(got.pressure, table.pressure) and np.array_equal(got.faces, table.faces)
    name = _read(out, "studies.json")["run"]
    assert name.startswith("atoms=") and name.endswith("grains.txt")
    rec = _check_figures(out, data.Loaded(pk, table, name), 10)
    assert rec["fig2"]["result"]["P_wall"] is None and rec["fig2"]["result"]["n"] == len(
        table.select(interior=True, rattler=False))


def test_a_run_too_small_for_the_class_fits_writes_the_rest_and_says_why(small, tmp_path, capsys):
    out = tmp_path / "out"
    assert cli(["analyse", str(_foreign(small, tmp_path / "run")), "--out", str(out),
                "--min-count", "20", "--interior-diameters", "0", *BOOT]) == 0
    for name in OUTPUTS:
        assert (out / name).exists(), name
    rec = _read(out, "studies.json")["figures"]
    assert "files" in rec["fig2"] and (out / "fig2.png").exists()
    for name in ("fig1", "fig3"):             # a single face class with >= 20 of 120 grains
        assert not (out / f"{name}.png").exists()
        why = rec[name]["not_drawn"]
        assert "a line needs at least 2 distinct x values" in why and "--min-count" in why
        assert "grains per class s: " in why and ">= 20 grains" in why
    assert "grains per class z: " in rec["fig3"]["not_drawn"]
    text = capsys.readouterr().out
    assert "fig1 (studies.volumes): not drawn: a line needs" in text
    assert "Figure fig1 (studies.volumes) not drawn: " in (out / "figures.md").read_text()


def test_a_run_without_interior_grains(small, tmp_path):
    out = tmp_path / "out"
    assert cli(["analyse", str(_foreign(small, tmp_path / "run")), "--out", str(out)]) == 0
    rec = _read(out, "studies.json")["figures"]
    assert all("0 interior non-rattler grains" in rec[n]["not_drawn"] for n in rec)
    assert (out / "grains.dump").exists() and not list(out.glob("fig*.png"))


@pytest.mark.parametrize("bad, what", [(["--min-count", "2"], "give an integer >= 3"),
                                       (["--n-boot", "5"], "give an integer >= 20"),
                                       (["--ks-boot", "x"], "not an integer")])
def test_bad_options_are_refused_before_any_work(bad, what, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        cli(["analyse", str(dem_reference.reference(55.5)), "--out", str(tmp_path / "o"), *bad])
    assert exc.value.code == 2 and what in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_analyse_is_a_study_entry_point_and_every_option_says_its_default():
    from ensembles.cli import BUILTIN, plugin_commands
    assert "analyse" not in BUILTIN
    assert plugin_commands()["analyse"].value == "studies.analyse_run:main"
    opts = [a for a in build_parser()._actions if a.option_strings and a.dest != "help"]
    assert [a.dest for a in opts if "default" not in (a.help or "")] == []


def test_loaded_packings_are_handed_to_the_studies_as_given(small):
    table = dem_reference.analyse(small)
    loaded = data.Loaded(small, table, "my run")
    assert data.analysed(loaded) == (small, table) and data.label(loaded) == "my run"
