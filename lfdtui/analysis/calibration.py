"""How closely a population reproduces the paper's 26-person study (13 EF, 13 NF).

`calibration_rows` takes simulated studies (results of `lfdtui.analysis.power.run_study`
at n = 13) and compares each of the paper's numbers with the simulation, by a criterion a
reviewer can check: the simulated value must lie within two standard errors of the paper's,
else the row says "off".

* Table II (prediction accuracy 0-5, initial and final, per condition): the simulated mean
  over all simulated participants must lie within 2 SE of the paper's mean, SE = paper SD /
  sqrt(13) (the paper's own uncertainty about its mean); the SD ratio (mean within-study SD /
  paper SD) must lie in [0.5, 2].
* Counts out of 13 (EF reaching 100%, NF stopping at 10 sets, those of them never reaching
  100%, participants above 80% performance eventually (of 26)): the paper's count must lie
  within 2 SE of the simulated mean count, SE = the SD of the count over simulated studies
  (how much a 13- or 26-person study varies under the model).
* NF initial -> final action accuracy (paper: +1.77, Wilcoxon p = 0.001): the simulated mean
  change within 2 SE of +1.77, SE = sqrt(0.75^2 + 1.07^2) / sqrt(13) (the paper gives no SD
  of the change; this takes the two SDs as uncorrelated), and the share of studies where the
  Wilcoxon test is significant.
* EF participants at the 20-demonstration floor (min_sets x per_set): the paper gives no
  count (its figure only), so the simulated share is reported without a verdict.
* Certainty (H4 unsupported in the paper): the share of studies where Mann-Whitney finds an
  EF-NF certainty difference at p < 0.05; within below 20%.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from lfdtui.safetext import markdown_text
from lfdtui.study.vocab import Condition, PredictionPhase, condition_label

EF, NF = Condition.EF.value, Condition.NF.value
PAPER_N = 13
TABLE_II = {  # (condition, kind): (initial mean, sd, final mean, sd)
    (NF, "action"): (1.54, 0.75, 3.31, 1.07),
    (EF, "action"): (2.31, 1.32, 4.00, 0.39),
    (NF, "goal"): (1.90, 1.14, 3.90, 1.45),
    (EF, "goal"): (3.30, 1.55, 4.80, 0.40),
}
COUNTS = (
    ("EF reaching 100% (of 13)", (EF,), "reached_100", 13),
    ("NF stopping at 10 sets (of 13)", (NF,), "stopped_at_max_sets", 6),
    ("NF stopping at 10 sets, never at 100% (of 13)", (NF,), "stopped_below_100", 4),
    ("above 80% performance eventually (of 26)", (EF, NF), "above_80", 25),
)
NF_ACTION_CHANGE = 3.31 - 1.54
NF_ACTION_CHANGE_SE = math.hypot(0.75, 1.07) / math.sqrt(PAPER_N)
FLOOR_DEMONSTRATIONS = 20
CERTAINTY_METRICS = (
    "action_initial_certainty",
    "action_final_certainty",
    "goal_initial_certainty",
    "goal_final_certainty",
)
CERTAINTY_OK = 0.2
SD_RATIO = (0.5, 2.0)


def result_problem(result: dict) -> str | None:
    """What keeps a power study's result from being calibrated, or None: it needs a list
    `participants` of records with a `condition`, and a list `tests` of records with `test`,
    `metric` and a number `p`."""
    participants, tests = result.get("participants"), result.get("tests")
    if not isinstance(participants, list):
        return "no 'participants' list"
    for k, person in enumerate(participants):
        if not isinstance(person, dict) or "condition" not in person:
            return f"participants[{k}]: not a record with a 'condition'"
    if not isinstance(tests, list):
        return "no 'tests' list"
    for k, test in enumerate(tests):
        if (
            not isinstance(test, dict)
            or not {"test", "metric"} <= test.keys()
            or isinstance(test.get("p"), bool)
            or not isinstance(test.get("p"), (int, float))
        ):
            return f"tests[{k}]: not a record with 'test', 'metric' and a number 'p'"
    return None


def _values(results: Sequence[dict], condition: str, column: str) -> list[list[float]]:
    """Per study, the column's values of that condition's participants (NaN dropped)."""
    out = []
    for result in results:
        values = [p.get(column) for p in result["participants"] if p["condition"] == condition]
        out.append([float(v) for v in values if isinstance(v, (int, float)) and not math.isnan(v)])
    return out


def _count(participant: dict, column: str) -> bool:
    if column == "stopped_below_100":
        return bool(participant.get("stopped_at_max_sets")) and not participant.get("reached_100")
    if column == "above_80":
        best = participant.get("max_performance")
        return isinstance(best, (int, float)) and best > 80
    return bool(participant.get(column))


def _verdict(ok: bool | None) -> str:
    return "n/a" if ok is None else ("yes" if ok else "off")


def _row(
    quantity: str, paper: str, simulated: str, within: bool | None, sd_ratio: float | None = None
) -> dict:
    ratio_ok = None if sd_ratio is None else SD_RATIO[0] <= sd_ratio <= SD_RATIO[1]
    return {
        "quantity": quantity,
        "paper": paper,
        "simulated": simulated,
        "within_2se": _verdict(within),
        "sd_ratio": "-" if sd_ratio is None else f"{sd_ratio:.2f}",
        "sd_ok": _verdict(ratio_ok),
        "ok": within is not False and ratio_ok is not False,
    }


def calibration_rows(results: Sequence[dict]) -> list[dict]:
    """Rows {quantity, paper, simulated, within_2se, sd_ratio, sd_ok, ok} (module docstring)."""
    rows = []
    for (condition, kind), (mi, si, mf, sf) in TABLE_II.items():
        for phase, mean, sd in ((PredictionPhase.INITIAL, mi, si), (PredictionPhase.FINAL, mf, sf)):
            per_study = _values(results, condition, f"{kind}_{phase}_accuracy")
            pooled = [v for study in per_study for v in study]
            sim_mean = float(np.mean(pooled)) if pooled else math.nan
            sim_sd = float(np.mean([np.std(s, ddof=1) for s in per_study if len(s) > 1]))
            se = sd / math.sqrt(PAPER_N)
            rows.append(
                _row(
                    f"{condition_label(condition)} {kind} accuracy, {phase}",
                    f"{mean:.2f} ± {sd:.2f} (2 SE {2 * se:.2f})",
                    f"{sim_mean:.2f} ± {sim_sd:.2f}",
                    abs(sim_mean - mean) <= 2 * se,
                    sim_sd / sd,
                )
            )
    for label, conditions, column, paper in COUNTS:
        counts = [
            sum(_count(p, column) for p in r["participants"] if p["condition"] in conditions)
            for r in results
        ]
        mean = float(np.mean(counts))
        sd = float(np.std(counts, ddof=1)) if len(counts) > 1 else 0.0
        rows.append(
            _row(label, str(paper), f"{mean:.2f} ± {sd:.2f}", abs(mean - paper) <= max(2 * sd, 0.5))
        )
    rows.append(_nf_action_change(results))
    rows.append(_floor_row(results))
    for metric in CERTAINTY_METRICS:
        ps = [
            t["p"]
            for r in results
            for t in r["tests"]
            if t["test"] == "mann_whitney" and t["metric"] == metric
        ]
        share = float(np.mean([p < 0.05 for p in ps if p == p])) if ps else math.nan
        ef = [v for s in _values(results, EF, metric) for v in s]
        nf = [v for s in _values(results, NF, metric) for v in s]
        rows.append(
            _row(
                f"{metric}: EF vs NF (mean), studies with p < 0.05",
                "no difference (n.s.)",
                f"{np.mean(ef):.2f} vs {np.mean(nf):.2f}; {share:.0%}",
                share < CERTAINTY_OK,
            )
        )
    return rows


def _nf_action_change(results: Sequence[dict]) -> dict:
    """NF final - initial action accuracy, and how often its Wilcoxon test is significant."""
    changes = [
        p["action_final_accuracy"] - p["action_initial_accuracy"]
        for r in results
        for p in r["participants"]
        if p["condition"] == NF
        and isinstance(p.get("action_final_accuracy"), (int, float))
        and isinstance(p.get("action_initial_accuracy"), (int, float))
    ]
    ps = [
        t["p"]
        for r in results
        for t in r["tests"]
        if t["test"] == "wilcoxon" and t["metric"] == "action_accuracy" and t.get("condition") == NF
    ]
    share = float(np.mean([p < 0.05 for p in ps if p == p])) if ps else math.nan
    mean = float(np.mean(changes)) if changes else math.nan
    return _row(
        "NF action accuracy, initial -> final (Wilcoxon)",
        f"+{NF_ACTION_CHANGE:.2f}, p = 0.001 (2 SE {2 * NF_ACTION_CHANGE_SE:.2f})",
        f"{mean:+.2f}; p < 0.05 in {share:.0%} of studies",
        abs(mean - NF_ACTION_CHANGE) <= 2 * NF_ACTION_CHANGE_SE,
    )


def _floor_row(results: Sequence[dict]) -> dict:
    demos = [
        p.get("n_demonstrations")
        for r in results
        for p in r["participants"]
        if p["condition"] == EF
    ]
    at_floor = sum(d == FLOOR_DEMONSTRATIONS for d in demos)
    return _row(
        f"EF at the {FLOOR_DEMONSTRATIONS}-demonstration floor",
        "not reported (all EF reached 100%)",
        f"{at_floor} of {len(demos)}",
        None,
    )


def calibration_markdown(rows: Sequence[dict], studies: int, population: str) -> str:
    lines = [
        f"| quantity | paper | simulated ({studies} studies of 13 + 13, population "
        f"{markdown_text(population)}) | within 2 SE | SD ratio | SD ratio in [0.5, 2] |",
        "|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['quantity']} | {r['paper']} | {r['simulated']} | {r['within_2se']} | "
        f"{r['sd_ratio']} | {r['sd_ok']} |"
        for r in rows
    ]
    return "\n".join(lines)
