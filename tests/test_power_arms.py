"""`lfdtui power` for a study file's own arms (the example study adaptive-vs-random): n
participants per arm, a power table per contrast (all arms by Kruskal-Wallis, every pair by
Mann-Whitney U), each study's p-values equal to scipy's, and the n for the target power."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest
from scipy import stats as sps
from typer.testing import CliRunner

from lfdtui.analysis.power import StudyTask, participant_seeds, study_plan
from lfdtui.cli.main import app
from lfdtui.sim.population import load_population
from lfdtui.study.config import default_study, load_study

runner = CliRunner()
ARMS = ("adaptive", "random", "none")
PAIRS = ("adaptive_vs_random", "adaptive_vs_none", "random_vs_none")
RUN = (
    "power",
    "--study",
    "adaptive-vs-random",
    "--n",
    "3",
    "--studies",
    "2",
    "--teacher",
    "adaptive",
    "--seed",
    "5",
    "--jobs",
    "1",
)
EXACT = {"rel": 1e-12, "abs": 0}


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("power") / "run"
    result = runner.invoke(app, [*RUN, "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out, result.output


def studies(out: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted((out / "studies").rglob("*.json"))]


def test_a_study_has_n_participants_in_each_arm_and_two_arms_keep_their_seeds():
    config = load_study("adaptive-vs-random")
    task = StudyTask(config, load_population(None), "adaptive", 3, 0, 5, explainer=None)
    plan = study_plan(task)
    assert [c for _, c, _ in plan] == ["adaptive"] * 3 + ["random"] * 3 + ["none"] * 3
    assert [s for *_, s in plan] == participant_seeds(5, 3, 0, 3)
    assert participant_seeds(5, 3, 0, 3)[:6] == participant_seeds(5, 3, 0)  # 2n: as before
    paper = study_plan(StudyTask(default_study(), None, "adaptive", 3, 0, 5))
    assert [c for _, c, _ in paper] == ["ef"] * 3 + ["nf"] * 3


def test_each_study_tests_the_omnibus_and_every_pair_like_scipy(run):
    out, _ = run
    found = studies(out)
    assert len(found) == 2
    for result in found:
        people = result["participants"]
        assert [p["condition"] for p in people] == [a for a in ARMS for _ in range(3)]
        assert [p["explainer"] for p in people] == [a for a in ARMS for _ in range(3)]
        tests = {(t["test"], t["condition"], t["metric"]): t["p"] for t in result["tests"]}
        column = "goal_final_accuracy"
        groups = {a: [p[column] for p in people if p["condition"] == a] for a in ARMS}
        p = tests[("kruskal_wallis", "omnibus", column)]
        if len({v for g in groups.values() for v in g}) > 1:
            assert p == pytest.approx(sps.kruskal(*groups.values()).pvalue, **EXACT)
        for pair in PAIRS:
            a, b = pair.split("_vs_")
            mw = tests[("mann_whitney", pair, column)]
            if len(set(groups[a] + groups[b])) > 1:
                assert mw == pytest.approx(sps.mannwhitneyu(groups[a], groups[b]).pvalue, **EXACT)
        assert not any(t["condition"] == "ef_vs_nf" for t in result["tests"])


def test_the_power_table_has_each_contrast_and_the_n_for_the_target(run):
    out, printed = run
    with open(out / "power.csv", newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    demos = {(r["test"], r["condition"]): r for r in rows if r["metric"] == "n_demonstrations"}
    assert set(demos) == {("kruskal_wallis", "omnibus"), *(("mann_whitney", p) for p in PAIRS)}
    for (test, contrast), row in demos.items():
        ps = [
            t["p"]
            for s in studies(out)
            for t in s["tests"]
            if (t["test"], t["condition"], t["metric"]) == (test, contrast, "n_demonstrations")
        ]
        hits = sum(1 for p in ps if p is not None and not math.isnan(p) and p < 0.05)
        assert (row["studies"], row["significant"]) == ("2", str(hits))
        assert float(row["power"]) == hits / 2
    report = (out / "power.md").read_text(encoding="utf-8")
    assert "Power by n, all arms (Kruskal-Wallis, headline metrics" in report
    for pair in ("adaptive vs random", "adaptive vs none", "random vs none"):
        assert f"Power by n, {pair} (Mann-Whitney, headline metrics" in report
    assert "| kruskal_wallis | n_demonstrations | all arms |" in report
    assert "adaptive (all arms): number of demonstrations reaches power 0.8 at n =" in printed
    run_file = json.loads((out / "power-run.json").read_text())
    assert run_file["conditions"] == list(ARMS)


def test_a_study_of_its_own_arms_refuses_an_explainer(tmp_path):
    result = runner.invoke(app, [*RUN, "--explainer", "sham", "--out", str(tmp_path / "x")])
    assert result.exit_code != 0
    assert "--explainer" in result.output and "own explainers" in result.output
    assert not (tmp_path / "x").exists()
