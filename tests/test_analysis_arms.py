"""simulate -> analyze for a study of three arms (the example study adaptive-vs-random):
Kruskal-Wallis and pairwise Mann-Whitney U per metric equal to scipy.stats on participants.csv,
the design tables in the data dictionary and the report, one figure colour per arm."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest
from scipy import stats as sps
from typer.testing import CliRunner

from lfdtui.analysis.design_figures import arm_colours
from lfdtui.cli.main import app

runner = CliRunner()
ARMS = ("adaptive", "random", "none")
CSV = {"rel": 1e-9, "abs": 0}
"""The CSV tables write 10 significant digits."""


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def number(text: str) -> float:
    return float(text) if text not in ("", None) else math.nan


@pytest.fixture(scope="module")
def analysed(tmp_path_factory) -> tuple[Path, str]:
    folder = tmp_path_factory.mktemp("sessions")
    for seed, arm in enumerate(ARMS, start=1):  # three sessions forced into each arm
        result = runner.invoke(
            app,
            [
                "simulate",
                "-n",
                "3",
                "--seed",
                str(seed),
                "--condition",
                arm,
                "--study",
                "adaptive-vs-random",
                "--out",
                str(folder),
            ],
        )
        assert result.exit_code == 0, result.output
    out = tmp_path_factory.mktemp("analysis")
    result = runner.invoke(app, ["analyze", str(folder), "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out, result.output


def values(participants: list[dict], column: str, arm: str) -> list[float]:
    found = [number(p[column]) for p in participants if p["condition"] == arm]
    return [v for v in found if not math.isnan(v)]


def test_kruskal_wallis_per_metric_equals_scipys(analysed):
    out, printed = analysed
    participants = read_csv(out / "tables" / "participants.csv")
    assert sorted(p["condition"] for p in participants) == sorted(ARMS * 3)
    omnibus = read_csv(out / "tables" / "design_omnibus.csv")
    tested = [row for row in omnibus if row["p"]]
    assert len(tested) >= 5  # the accuracies and certainties vary
    for row in tested:
        groups = [values(participants, row["metric"], arm) for arm in ARMS]
        scipy = sps.kruskal(*groups)
        assert (row["test"], row["df"]) == ("kruskal_wallis", "2")
        assert number(row["statistic"]) == pytest.approx(scipy.statistic, **CSV)
        assert number(row["p"]) == pytest.approx(scipy.pvalue, **CSV)
        n = sum(len(g) for g in groups)
        assert number(row["effect_size"]) == pytest.approx(scipy.statistic / (n - 1), **CSV)
        assert [row[f"n_{arm}"] for arm in ARMS] == [str(len(g)) for g in groups]
    assert "3 arms (Adaptive, Random, None): Kruskal-Wallis" in printed
    assert "analysed (Adaptive 3, Random 3, None 3)" in printed


def test_pairwise_mann_whitney_equals_scipys_with_holm_per_metric(analysed):
    out, _ = analysed
    participants = read_csv(out / "tables" / "participants.csv")
    pairwise = read_csv(out / "tables" / "design_pairwise.csv")
    pairs = {(row["arm_a"], row["arm_b"]) for row in pairwise}
    assert pairs == {("adaptive", "random"), ("adaptive", "none"), ("random", "none")}
    tested = [row for row in pairwise if row["p"]]
    assert tested
    for row in tested:
        a, b = (values(participants, row["metric"], row[k]) for k in ("arm_a", "arm_b"))
        scipy = sps.mannwhitneyu(a, b)
        assert number(row["U_a"]) == scipy.statistic
        assert number(row["p"]) == pytest.approx(scipy.pvalue, **CSV)
        assert number(row["r_rb"]) == pytest.approx(
            2 * scipy.statistic / (len(a) * len(b)) - 1, **CSV
        )
    for metric in {row["metric"] for row in tested if not row["alias_of"]}:
        family = [row for row in pairwise if row["metric"] == metric]
        ps = sorted(number(row["p"]) for row in family)
        smallest = min(family, key=lambda row: number(row["p"]))
        assert number(smallest["p_holm"]) == pytest.approx(min(1.0, 3 * ps[0]), **CSV)


def test_the_design_tables_are_documented_reported_and_drawn_per_arm(analysed):
    out, _ = analysed
    dictionary = read_csv(out / "tables" / "data_dictionary.csv")
    files = {row["file"] for row in dictionary}
    assert {"design_omnibus.csv", "design_pairwise.csv"} <= files
    assert {"median_random", "iqr_none"} <= {
        row["column"] for row in dictionary if row["file"] == "design_omnibus.csv"
    }
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "## 3 arms: Kruskal-Wallis and pairwise Mann-Whitney U" in report
    assert "## EF vs NF" not in report
    assert "analysed: **9** participants (Adaptive 3, Random 3, None 3)" in report
    assert "| Random | 3 |" in report  # the teaching outcome, by arm
    assert "tested between the Adaptive, Random, None arms below" in report
    assert "(tables/design_pairwise.csv)" in report
    svg = (out / "figures" / "arms_prediction_accuracy.svg").read_text(encoding="utf-8")
    for colour in arm_colours(ARMS).values():
        assert colour.lower() in svg.lower()
    assert not (out / "figures" / "fig6_performance_metrics.svg").exists()
