"""Holm-adjusted p-values, the Wilcoxon zero handling, and what the report says about them."""

from __future__ import annotations

import csv
import math
import shutil
from pathlib import Path

import pytest
from scipy import stats as sps
from typer.testing import CliRunner

from lfdtui.analysis.stats import holm, wilcoxon_signed_rank
from lfdtui.cli.main import app

runner = CliRunner()
SCHEMA1 = Path(__file__).parent / "data" / "schema1"


def test_holm_by_hand():
    # m = 4 tests: 0.005 x 4 = 0.02; 0.01 x 3 = 0.03; 0.03 x 2 = 0.06; 0.04 x 1 -> max 0.06
    adjusted = holm([0.01, 0.04, 0.03, math.nan, 0.005])
    assert adjusted[:3] == pytest.approx([0.03, 0.06, 0.06]) and adjusted[4] == pytest.approx(0.02)
    assert math.isnan(adjusted[3])
    assert holm([0.6, 0.9]) == [1.0, 1.0] and holm([]) == []


def test_wilcoxon_zero_methods_by_hand():
    initial = [3, 2, 1, 1, 4, 0, 0]
    final = [3, 2, 2, 3, 1, 4, 5]  # differences 0, 0, 1, 2, -3, 4, 5
    wilcox = wilcoxon_signed_rank(initial, final)
    pratt = wilcoxon_signed_rank(initial, final, zero_method="pratt")
    # wilcox ranks the five non-zero |d| 1..5; pratt ranks all seven (zeros 1.5, 1.5) first
    assert (wilcox["W_plus"], wilcox["W_minus"]) == (12.0, 3.0)
    assert (pratt["W_plus"], pratt["W_minus"]) == (20.0, 5.0)
    d = [f - i for i, f in zip(initial, final, strict=True)]
    assert pratt["p"] == pytest.approx(sps.wilcoxon(d, zero_method="pratt").pvalue, abs=1e-12)
    assert wilcox["p"] == pytest.approx(sps.wilcoxon(d).pvalue, abs=1e-12)
    assert pratt["p"] != wilcox["p"]


def test_report_names_zero_method_holm_and_the_table2_note(tmp_path):
    folder = tmp_path / "in"
    shutil.copytree(SCHEMA1, folder)
    for method in ("wilcox", "pratt"):
        out = tmp_path / method
        result = runner.invoke(
            app,
            ["analyze", str(folder), "--out", str(out), "--no-figures", "--zero-method", method],
        )
        assert result.exit_code == 0, result.output
        report = (out / "report.md").read_text(encoding="utf-8")
        assert f"Zero differences: `{method}`" in report
        assert "p (Holm)" in report and "no correction" in report
        assert "U_F values (148 and 152.5 with n = 13; 84 and 89 with n = 10)" in report
        header = (out / "tables" / "wilcoxon.csv").read_text(encoding="utf-8").splitlines()[0]
        assert "zero_method" in header and "p_holm" in header
    bad = runner.invoke(
        app, ["analyze", str(folder), "--out", str(tmp_path / "x"), "--zero-method", "zsplit"]
    )
    assert bad.exit_code == 2


def test_compare_paper_puts_every_shipped_figure_beside_ours(tmp_path):
    from lfdtui.analysis.paper import paper_figures

    figures = paper_figures()
    assert {f["key"] for f in figures} >= {
        "participants",
        "ef_reached_100",
        "nf_ended_at_max_sets",
        "nf_never_100",
        "wilcoxon.ef.action",
    }
    assert all(f["source"] for f in figures)
    folder = tmp_path / "in"
    shutil.copytree(SCHEMA1, folder)
    out = tmp_path / "out"
    result = runner.invoke(
        app, ["analyze", str(folder), "--out", str(out), "--no-figures", "--compare-paper"]
    )
    assert result.exit_code == 0, result.output
    with open(out / "tables" / "compare_paper.csv", newline="", encoding="utf-8") as handle:
        rows = {r[0]: r for r in list(csv.reader(handle))[1:]}
    assert len(rows) == len(figures)
    # the two schema-1 fixture sessions: one EF, one NF, both 100% in the end, < 10 sets
    assert rows["participants"][2:4] == ["26", "2"]
    assert rows["ef_reached_100"][3] == "1 of 1" and rows["nf_never_100"][3] == "0 of 1"
    assert rows["nf_ended_at_max_sets"][2:4] == ["6", "0 of 1"]
    report = (out / "report.md").read_text(encoding="utf-8")
    assert (
        "## Side by side with the paper" in report and "Table II (tab:init_vs_fin_preds)" in report
    )
