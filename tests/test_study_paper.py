"""The paper's targets (studies/paper_targets.json through studies.paper), the typed results, the
figures' labels and captions, and every study option's help text."""
import argparse

import pytest

from studies import paper
from studies.results import Value


def test_paper_targets_accessor_returns_the_papers_numbers():
    assert paper.target("volumes.k_v_of_s.slope") == Value(2.9, 0.1)
    assert paper.target("volumes.k_v_of_s.intercept") == Value(-19, 2)
    assert paper.target("forces.k_f_of_z.slope") == Value(0.63, 0.09)
    assert paper.target("link.s_of_z.slope") == Value(-0.30, 0.01)
    assert paper.target("volumes.global_k_v") == Value(14, None)
    assert paper.target("entropy.eos_slope").as_tuple() == (2.94, 1.21)
    assert paper.target("references_in_paper.Vmin_over_vgrain").value == 1.3250
    assert paper.line_label("volumes.k_v_of_s", "s") == "paper: 2.9 s - 19"


def test_unknown_or_non_numeric_target_is_a_clear_error():
    with pytest.raises(paper.PaperTargetError, match="no paper target 'volumes.k_v'.*global_k_v"):
        paper.target("volumes.k_v")
    with pytest.raises(paper.PaperTargetError, match="not a number"):
        paper.target("forces.note")
    with pytest.raises(paper.PaperTargetError, match="not a number"):
        paper.target("volumes.k_v_of_s")
    with pytest.raises(ValueError):                    # InvalidInputError: a ValueError too
        paper.target("nothing")


def test_the_studies_read_their_paper_numbers_from_the_file():
    from studies import cluster_fne, entropy, forces, link, reproduce_paper, volumes
    from dem_reference.analysis import VMIN_OVER_VGRAIN
    assert volumes.paper_record() == {"k_v": 14.0, "chi_over_d3": 0.0146, "per_s_chi_over_d3": 0.0085,
                                      "k_v_slope": 2.9, "k_v_intercept": -19.0, "A_over_d3": 0.04481}
    assert forces.paper_record() == {"k": 1.78, "alpha_inv_N": 4.78e-3, "per_z_alpha_inv_N": 0.0036,
                                     "k_f_slope": 0.63, "k_f_intercept": -0.5}
    assert link.paper_record() == {"s_of_z": (-0.30, 15.9), "M_v": 0.87, "B": 27, "M_f": 0.63, "D": 0.5,
                                   "M_v_over_M_f": 1.38}
    assert entropy.paper_record() == {"variation": 0.03, "slope": (2.94, 1.21), "M_v_over_M_f": 1.38}
    assert cluster_fne.paper_record() == {"k_f_slope": 0.63, "k_f_intercept": -0.5, "per_z_alpha_inv_N": 0.0036}
    rows = reproduce_paper.paper_values()
    assert len(rows) == 20 and rows["k_v(s) slope"] == Value(2.9, 0.1) and rows["B"] == Value(27, 7)
    assert rows["Eq. 5 A/d^3 (the paper's references)"] == Value(0.04481, None)
    assert volumes.VMIN_OVER_VGRAIN is VMIN_OVER_VGRAIN and link.VMIN_OVER_VGRAIN is VMIN_OVER_VGRAIN
    assert paper.target("references_in_paper.Vmin_over_vgrain").value == VMIN_OVER_VGRAIN


def test_value_of_reads_value_and_optional_error():
    from studies.results import Line, StudyRecordError
    assert Value.of({"k": 2.0, "k_err": 0.1}, "k", "k_err") == Value(2.0, 0.1)
    assert Value.of({"k": 2.0}, "k", "k_err") == Value(2.0, None)
    assert Line.from_record({"slope": 1.0, "intercept": 2.0, "slope_err": 0.5}).slope == Value(1.0, 0.5)
    with pytest.raises(StudyRecordError, match="lacks 'k'"):
        Value.of({"P_wall": 55.5}, "k", "k_err")


def _parser(main, monkeypatch):
    """The ArgumentParser a study's main builds (caught at parse_args)."""
    caught = {}

    def grab(self, args=None, namespace=None):
        caught["parser"] = self
        raise SystemExit(0)
    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", grab)
    with pytest.raises(SystemExit):
        main([])
    return caught["parser"]


@pytest.mark.parametrize("name", ["volumes", "forces", "link", "entropy", "cluster_fne", "reproduce_paper",
                                  "alpha_scan", "speed_vs_error"])
def test_every_study_option_has_help_with_its_default(name, monkeypatch):
    import importlib
    ap = _parser(importlib.import_module(f"studies.{name}").main, monkeypatch)
    options = [a for a in ap._actions if not isinstance(a, argparse._HelpAction)]
    assert options
    for a in options:
        assert a.help and ("default" in a.help or "required" in a.help), (name, a.option_strings)
