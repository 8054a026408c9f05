"""The studies' figures: every axis labelled with its units, a legend entry for every line, Fig. 2's
log density axis, Fig. 3's colour bar, Fig. 4's natural-log axes with z labels, and the captions."""
import pytest

import dem_reference
from studies import plots


@pytest.fixture
def figures(monkeypatch):
    """The figures the studies draw, kept open instead of written."""
    kept = []
    monkeypatch.setattr(plots, "save", lambda fig, path: kept.append(fig))
    yield kept
    import matplotlib.pyplot as plt
    for f in kept:
        plt.close(f)


def _panels(fig):
    return [a for a in fig.axes if a.get_label() != "<colorbar>"]


def _check_labels_and_legends(fig):
    for ax in _panels(fig):
        assert ax.get_xlabel() and ax.get_ylabel()
        leg = ax.get_legend()
        assert leg is not None
        labelled = [t.get_text() for t in leg.get_texts()]
        assert all(not lab.startswith("_") for lab in labelled)
        drawn = [ln for ln in ax.get_lines() if ln.get_label() and not ln.get_label().startswith("_")]
        assert {ln.get_label() for ln in drawn} <= set(labelled)


def test_fig1_and_fig2_labels_legends_and_log_density(figures, capsys):
    from studies import forces, volumes
    folder = dem_reference.reference(55.5)
    volumes.figure(volumes.analyse_volumes(folder), "unused")
    forces.figure(forces.analyse_forces(folder), "unused")
    fig1, fig2 = figures
    for fig in (fig1, fig2):
        _check_labels_and_legends(fig)
    left, right = _panels(fig2)
    assert left.get_yscale() == "log" and "(1/N)" in left.get_ylabel() and "(N)" in left.get_xlabel()
    assert "dimensionless" in right.get_ylabel()
    texts = [t.get_text() for t in right.get_legend().get_texts()]
    assert any(t.startswith("ours: k_f =") for t in texts) and "paper: 0.63 z - 0.5" in texts
    hist = [t.get_text() for t in left.get_legend().get_texts()]
    assert "moments fit" in hist and "least-squares fit" in hist and "z = 2" in hist
    assert "dotted: the least-squares fit" in forces.CAPTION and "logarithmic density axis" in forces.CAPTION


def test_fig3_has_a_colour_bar(figures):
    from studies import link
    link.figure(link.analyse_link(dem_reference.reference(55.5), n_boot=20), "unused")
    (fig,) = figures
    bars = [a for a in fig.axes if a.get_label() == "<colorbar>"]
    assert len(bars) == 1 and bars[0].get_ylabel() == "grains per (z, s) cell"
    assert _panels(fig)[1].get_legend() is not None and _panels(fig)[0].get_xlabel()


def test_fig4_natural_log_axes_and_z_labels(figures):
    from studies import entropy
    from test_study_entropy import records
    recs = [records(P, chi, ainv) for P, chi, ainv in
            [(13.9, 0.012, 3e-3), (55.5, 0.0103, 2.3e-3), (222.2, 0.009, 1.9e-3)]]
    res = entropy.analyse(*[[r[i] for r in recs] for i in range(3)])
    entropy.figure(res, "unused")
    (fig,) = figures
    _check_labels_and_legends(fig)
    right = fig.axes[1]
    assert r"\ln" in right.get_xlabel() and r"\ln" in right.get_ylabel() and "1 N" in right.get_ylabel()
    zs = {t.get_text() for t in right.texts}
    assert {"z=3", "z=4", "z=5", "z=6"} <= zs
    assert any(t.get_text().startswith("ours, all pressures: slope") for t in right.get_legend().get_texts())
