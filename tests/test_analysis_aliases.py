"""Holm over distinct tests only (an alias is the same test, reported once), and "never
reached 100%" from the whole performance history; exact values from hand-made participants."""

from __future__ import annotations

import csv
import math
import shutil
from pathlib import Path
from types import SimpleNamespace

import pytest
from typer.testing import CliRunner

from lfdtui.analysis.metrics import MetricSpec, ever_reached_100, metric_specs
from lfdtui.analysis.paper import ours
from lfdtui.analysis.report import _mann_whitney_section, outcome_summary
from lfdtui.analysis.stats import alias_target, analyse, mann_whitney
from lfdtui.cli.main import app

SCHEMA1 = Path(__file__).parent / "data" / "schema1"
SPECS = [
    s
    for s in metric_specs()
    if s.column in ("final_performance", "final_performance_t_u", "n_demonstrations", "sets")
]


def person(condition: str, performance: float, demonstrations: int, **extra) -> dict:
    return {
        "condition": condition,
        "performance_definition": "t_u",
        "final_performance": performance,
        "final_performance_t_u": performance,
        "n_demonstrations": demonstrations,
        "sets": demonstrations // 5,
        **extra,
    }


# EF performance 97, 98, 99 > NF 50, 60, 70: U_EF = 9, exact p = 2/20 = 0.1. Demonstrations EF
# 20, 35, 25 vs NF 30, 40, 50: one (EF, NF) pair with EF larger (35 > 30), U_EF = 1, p = 0.2.
PEOPLE = [
    person("ef", 97.0, 20),
    person("ef", 98.0, 35),
    person("ef", 99.0, 25),
    person("nf", 50.0, 30),
    person("nf", 60.0, 40),
    person("nf", 70.0, 50),
]


def test_aliases_are_named_and_not_counted_in_holm():
    rows = {r["metric"]: r for r in analyse(PEOPLE, SPECS).mann_whitney}
    assert rows["final_performance"]["alias_of"] == "final_performance_t_u"
    assert rows["sets"]["alias_of"] == "n_demonstrations"
    assert rows["final_performance_t_u"]["alias_of"] == rows["n_demonstrations"]["alias_of"] == ""
    assert rows["final_performance_t_u"]["p"] == pytest.approx(0.1)
    assert rows["n_demonstrations"]["p"] == pytest.approx(0.2)
    # Holm over the two distinct tests: 2 x 0.1 = 0.2, then max(0.2, 1 x 0.2) = 0.2. Counting
    # the aliases as four tests gave 4 x 0.1 = 0.4 for every row.
    assert [
        rows[m]["p_holm"]
        for m in ("final_performance", "final_performance_t_u", "n_demonstrations", "sets")
    ] == pytest.approx([0.2] * 4)
    # the alias's own test is the same test
    assert rows["sets"]["p"] == rows["n_demonstrations"]["p"]


def test_final_performance_aliases_the_definition_in_force():
    people = [
        dict(
            p, performance_definition="any_goal", final_performance_any_goal=p["final_performance"]
        )
        for p in PEOPLE
    ]
    spec = SPECS[0]
    assert alias_target(spec, people) == "final_performance_any_goal"
    assert alias_target(spec, PEOPLE) == "final_performance_t_u"
    mixed = [
        dict(p, performance_definition="any_goal") if i == 0 else p for i, p in enumerate(PEOPLE)
    ]
    assert alias_target(spec, mixed) == ""  # definitions differ: no single column to repeat


def test_a_column_that_ranks_differently_is_a_distinct_test():
    # the first EF participant taught 4 sets but has 60 demonstrations: sets no longer rank
    # the participants as n_demonstrations does, so it is tested and counted on its own
    people = [dict(PEOPLE[0], n_demonstrations=60)] + PEOPLE[1:]
    rows = {r["metric"]: r for r in analyse(people, SPECS).mann_whitney}
    assert rows["sets"]["alias_of"] == ""
    p_sets = mann_whitney([4, 7, 5], [6, 8, 10])["p"]
    assert rows["sets"]["p"] == pytest.approx(p_sets)
    tested = sorted(rows[m]["p"] for m in ("final_performance_t_u", "n_demonstrations", "sets"))
    assert min(rows[m]["p_holm"] for m in rows) == pytest.approx(3 * tested[0])
    assert alias_target(MetricSpec("x", "x", "extra"), people) == ""


def test_the_report_lists_each_alias_once(tmp_path):
    stats = analyse(PEOPLE, SPECS)
    tables = {
        name: (tmp_path / "tables" / f"{name}.csv", 0) for name in ("mann_whitney", "descriptives")
    }
    section = "\n".join(_mann_whitney_section(stats, tables, tmp_path))
    table = [line for line in section.splitlines() if line.startswith("| ")]
    assert [line.split(" | ")[0] for line in table[2:]] == [
        "| Robot performance (t_u) (%)",
        "| Number of demonstrations (demos)",
    ]
    assert "Holm's step-down adjustment for multiple comparisons within the 2 distinct" in section
    assert (
        "`final_performance` (Robot performance) = `final_performance_t_u` "
        "(Robot performance (t_u))"
    ) in section
    assert "`sets` (Demonstration sets) = `n_demonstrations` (Number of demonstrations)" in section


def test_the_csv_names_the_alias(tmp_path):
    folder = tmp_path / "in"
    shutil.copytree(SCHEMA1, folder)
    result = CliRunner().invoke(
        app, ["analyze", str(folder), "--out", str(tmp_path / "out"), "--no-figures"]
    )
    assert result.exit_code == 0, result.output
    with open(tmp_path / "out" / "tables" / "mann_whitney.csv", newline="", encoding="utf-8") as f:
        rows = {r["metric"]: r for r in csv.DictReader(f)}
    assert rows["final_performance"]["alias_of"] == "final_performance_t_u"
    assert rows["sets"]["alias_of"] == "n_demonstrations"
    assert rows["n_demonstrations"]["alias_of"] == ""


# --------------------------------------------------------------------- never reached 100%
def included(condition: str, final: float, best: float) -> SimpleNamespace:
    metrics = {
        "condition": condition,
        "final_performance": final,
        "max_performance": best,
        "reached_100": final >= 100.0,
    }
    return SimpleNamespace(
        condition=condition,
        arms={},  # a session of an EF/NF study
        summary=SimpleNamespace(metrics=metrics),
    )


def test_never_reaching_100_is_read_from_the_whole_history():
    # NF: one at 100% after some set who then dropped to 90%, one never above 95%, one at 100%
    selection = SimpleNamespace(
        included=[
            included("nf", 90.0, 100.0),
            included("nf", 90.0, 95.0),
            included("nf", 100.0, 100.0),
            included("ef", 100.0, 100.0),
        ]
    )
    assert ours("nf_never_100", selection, None) == "1 of 3"
    assert ours("ef_reached_100", selection, None) == "1 of 1"
    assert [ever_reached_100(i.summary.metrics) for i in selection.included] == [
        True,
        False,
        True,
        True,
    ]
    assert not ever_reached_100({"max_performance": math.nan})


def test_the_outcome_table_counts_the_end_and_the_history_apart():
    people = [included("nf", 90.0, 100.0), included("nf", 90.0, 95.0), included("nf", 100.0, 100.0)]
    for item in people:
        item.summary.metrics.update(
            reached_threshold=False,
            stopped_at_max_sets=False,
            voluntary_continuation=False,
            demos_to_threshold="",
            n_demonstrations=20,
        )
    [row] = outcome_summary(SimpleNamespace(included=people))
    assert (row["condition"], row["reached_100"], row["ever_reached_100"]) == ("NF", 1, 2)
