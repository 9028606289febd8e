"""How closely a population reproduces the paper's 26-person study (13 EF, 13 NF).

`calibration_rows` takes simulated studies (results of `lfdtui.analysis.power.run_study`
at n = 13) and compares, per quantity, the paper's value with the simulated mean ± SD:

* Table II: initial and final action / goal prediction accuracy (0-5) per condition; the
  simulated entry is the mean over all simulated participants ± the mean within-study SD,
  and "ok" means the simulated mean lies within the paper's mean ± SD.
* Outcomes (counts per study, mean ± SD over studies): EF participants reaching 100%
  (paper 13 of 13), NF participants stopping at the 10-set limit (paper 6) and those of them
  below 100% (paper 4); "ok" means the paper's count is within the simulated mean ± SD.
* Certainty (H4 unsupported in the paper): the share of studies where Mann-Whitney finds an
  EF-NF certainty difference at p < 0.05; "ok" below 20%.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from lfdtui.safetext import markdown_text
from lfdtui.study.vocab import Condition

EF, NF = Condition.EF.value, Condition.NF.value
PAPER_N = 13
TABLE_II = {  # (condition, kind): (initial mean, sd, final mean, sd)
    (NF, "action"): (1.54, 0.75, 3.31, 1.07),
    (EF, "action"): (2.31, 1.32, 4.00, 0.39),
    (NF, "goal"): (1.90, 1.14, 3.90, 1.45),
    (EF, "goal"): (3.30, 1.55, 4.80, 0.40),
}
OUTCOMES = (("EF reaching 100%", EF, "reached_100", 13),
            ("NF stopping at 10 sets", NF, "stopped_at_max_sets", 6),
            ("NF stopping at 10 sets below 100%", NF, "stopped_below_100", 4))
CERTAINTY_METRICS = ("action_initial_certainty", "action_final_certainty",
                     "goal_initial_certainty", "goal_final_certainty")
CERTAINTY_OK = 0.2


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
        if (not isinstance(test, dict) or not {"test", "metric"} <= test.keys()
                or isinstance(test.get("p"), bool) or not isinstance(test.get("p"), (int, float))):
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
    return bool(participant.get(column))


def calibration_rows(results: Sequence[dict]) -> list[dict]:
    """Rows {quantity, paper, simulated, ok} for the README's calibration table."""
    rows = []
    for (condition, kind), (mi, si, mf, sf) in TABLE_II.items():
        for phase, mean, sd in (("initial", mi, si), ("final", mf, sf)):
            per_study = _values(results, condition, f"{kind}_{phase}_accuracy")
            pooled = [v for study in per_study for v in study]
            sim_mean = float(np.mean(pooled)) if pooled else math.nan
            sim_sd = float(np.mean([np.std(s, ddof=1) for s in per_study if len(s) > 1]))
            rows.append({"quantity": f"{condition.upper()} {kind} accuracy, {phase}",
                         "paper": f"{mean:.2f} ± {sd:.2f}", "simulated": f"{sim_mean:.2f} ± {sim_sd:.2f}",
                         "ok": abs(sim_mean - mean) <= sd})
    for label, condition, column, paper in OUTCOMES:
        counts = [sum(_count(p, column) for p in r["participants"] if p["condition"] == condition)
                  for r in results]
        mean, sd = float(np.mean(counts)), float(np.std(counts, ddof=1)) if len(counts) > 1 else 0.0
        rows.append({"quantity": f"{label} (of {PAPER_N})", "paper": str(paper),
                     "simulated": f"{mean:.2f} ± {sd:.2f}", "ok": abs(mean - paper) <= max(sd, 0.5)})
    for metric in CERTAINTY_METRICS:
        ps = [t["p"] for r in results for t in r["tests"]
              if t["test"] == "mann_whitney" and t["metric"] == metric]
        share = float(np.mean([p < 0.05 for p in ps if p == p])) if ps else math.nan
        ef = [v for s in _values(results, EF, metric) for v in s]
        nf = [v for s in _values(results, NF, metric) for v in s]
        rows.append({"quantity": f"{metric}: EF vs NF (mean), studies with p < 0.05",
                     "paper": "no difference (n.s.)",
                     "simulated": f"{np.mean(ef):.2f} vs {np.mean(nf):.2f}; {share:.0%}",
                     "ok": share < CERTAINTY_OK})
    return rows


def calibration_markdown(rows: Sequence[dict], studies: int, population: str) -> str:
    lines = [f"| quantity | paper | simulated ({studies} studies of 13 + 13, population "
             f"{markdown_text(population)}) | within |", "|---|---|---|---|"]
    lines += [f"| {r['quantity']} | {r['paper']} | {r['simulated']} | {'yes' if r['ok'] else 'no'} |"
              for r in rows]
    return "\n".join(lines)
