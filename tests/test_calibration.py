"""The calibration criterion: within 2 SE of the paper (SE = SD / sqrt(13)) or "off", SD
ratios in [0.5, 2], and the paper's facts as rows."""

from __future__ import annotations

import math

from lfdtui.analysis.calibration import calibration_markdown, calibration_rows


def person(
    condition, action=(2, 4), goal=(2, 4), demos=20, reached=True, stopped=False, best=100.0
):
    return {
        "condition": condition,
        "action_initial_accuracy": action[0],
        "action_final_accuracy": action[1],
        "goal_initial_accuracy": goal[0],
        "goal_final_accuracy": goal[1],
        "n_demonstrations": demos,
        "reached_100": reached,
        "stopped_at_max_sets": stopped,
        "max_performance": best,
        **{f"{k}_{p}_certainty": 4.0 for k in ("action", "goal") for p in ("initial", "final")},
    }


def study(ef_actions, nf_actions, nf_stopped=6, nf_p=0.001):
    ef = [person("ef", action=a) for a in ef_actions]
    nf = [
        person(
            "nf",
            action=a,
            demos=50 if k < nf_stopped else 30,
            reached=k >= 4,
            stopped=k < nf_stopped,
            best=70.0 if k == 0 else 90.0,
        )
        for k, a in enumerate(nf_actions)
    ]
    tests = [
        {"test": "wilcoxon", "metric": "action_accuracy", "condition": "nf", "p": nf_p},
        *(
            {
                "test": "mann_whitney",
                "metric": f"{k}_{p}_certainty",
                "condition": "ef_vs_nf",
                "p": 0.5,
            }
            for k in ("action", "goal")
            for p in ("initial", "final")
        ),
    ]
    return {"participants": ef + nf, "tests": tests}


def rows_by_quantity(results):
    return {r["quantity"]: r for r in calibration_rows(results)}


def test_a_mean_inside_2_se_is_yes_and_outside_is_off():
    # NF final action: paper 3.31 +- 1.07, 2 SE = 0.594; EF final: 4.00 +- 0.39, 2 SE = 0.216
    nf = [(1, 3), (2, 4), (1, 3), (2, 4)] * 3 + [(1, 3)]  # final mean 3.46: inside
    ef = [(2, 5), (3, 4), (2, 5), (3, 4)] * 3 + [(2, 5)]  # final mean 4.54: off
    rows = rows_by_quantity([study(ef, nf), study(ef, nf)])
    assert rows["NF action accuracy, final"]["within_2se"] == "yes"
    assert rows["EF action accuracy, final"]["within_2se"] == "off"
    assert rows["EF action accuracy, final"]["paper"] == "4.00 ± 0.39 (2 SE 0.22)"


def test_the_sd_ratio_is_a_column_and_a_verdict():
    nf = [(1, 1), (2, 5)] * 6 + [(1, 3)]  # final SD about 2.0: ratio 1.9
    ef = [(2, 4)] * 13  # final SD 0: ratio 0
    rows = rows_by_quantity([study(ef, nf), study(ef, nf)])
    nf_final = rows["NF action accuracy, final"]
    assert 0.5 <= float(nf_final["sd_ratio"]) <= 2 and nf_final["sd_ok"] == "yes"
    assert rows["EF action accuracy, final"]["sd_ratio"] == "0.00"
    assert rows["EF action accuracy, final"]["sd_ok"] == "off"


def test_the_papers_facts_are_rows():
    nf = [(1, 3)] * 13  # change +2.00 everywhere
    rows = rows_by_quantity([study([(2, 4)] * 13, nf), study([(2, 4)] * 13, nf, nf_p=0.2)])
    above = rows["above 80% performance eventually (of 26)"]
    assert above["simulated"] == "25.00 ± 0.00" and above["within_2se"] == "yes"
    change = rows["NF action accuracy, initial -> final (Wilcoxon)"]
    assert change["simulated"] == "+2.00; p < 0.05 in 50% of studies"
    assert change["within_2se"] == "yes"
    assert math.isclose(
        float(change["paper"].split("2 SE ")[1].rstrip(")")),
        round(2 * math.hypot(0.75, 1.07) / math.sqrt(13), 2),
    )
    assert rows["EF at the 20-demonstration floor"]["simulated"] == "26 of 26"
    assert rows["EF at the 20-demonstration floor"]["within_2se"] == "n/a"
    assert rows["NF stopping at 10 sets (of 13)"]["simulated"] == "6.00 ± 0.00"
    assert rows["NF stopping at 10 sets, never at 100% (of 13)"]["simulated"] == "4.00 ± 0.00"


def test_a_count_off_by_more_than_2_sd_is_off():
    nf = [(1, 3)] * 13
    rows = rows_by_quantity([study([(2, 4)] * 13, nf, nf_stopped=0)] * 3)
    assert rows["NF stopping at 10 sets (of 13)"]["within_2se"] == "off"


def test_the_markdown_has_the_verdict_columns():
    text = calibration_markdown(
        calibration_rows([study([(2, 4)] * 13, [(1, 3)] * 13)] * 2), 2, "default"
    )
    assert text.splitlines()[0].endswith("| within 2 SE | SD ratio | SD ratio in [0.5, 2] |")
    assert len(text.splitlines()) == 2 + 8 + 4 + 2 + 4
