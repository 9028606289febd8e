"""A small fixed-seed pilot of a study, cheap enough to re-run for the documentation
(the pilot table of docs/guide/piloting.md).

`pilot_rows` simulates one study of n EF + n NF participants (`lfdtui.analysis.power`'s
study 0 of the seed) for each arm of `PILOT_ARMS`, the same participants in every arm
(common random numbers): the adaptive teacher shown the paper's explainer, the same teacher
shown the sham, and the null teacher. Per arm and condition it reports how many reach 100%,
the mean number of demonstrations, how many stop at the 10-set limit, the mean final
any-goal performance of those never at 100% (a robot that misses goals, or only unscored
goals), and the EF-vs-NF Mann-Whitney p of the number of demonstrations.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lfdtui.analysis.power import StudyTask, arm_name, run_study
from lfdtui.analysis.stats import mann_whitney
from lfdtui.study.vocab import CONDITIONS, condition_label

PILOT_ARMS = (("adaptive", "adaptive"), ("adaptive", "sham"), ("null", "adaptive"))
"""(teacher, explainer) of each row pair of the pilot table."""


def pilot_rows(config, population, n: int, seed: int) -> list[dict]:
    """Rows {arm, condition, reached_100, demonstrations, stopped_at_max, missed_any_goal,
    p_demonstrations} of the pilot (module docstring), in PILOT_ARMS then condition order."""
    rows = []
    for teacher, explainer in PILOT_ARMS:
        result = run_study(StudyTask(config, population, teacher, n, 0, seed, explainer=explainer))
        people = result["participants"]
        demos = {
            c: [p["n_demonstrations"] for p in people if p["condition"] == c] for c in CONDITIONS
        }
        first, second = demos.values()  # (a test of two groups: the conditions)
        p_value = mann_whitney(first, second)["p"]
        for condition in CONDITIONS:
            mine = [p for p in people if p["condition"] == condition]
            short = [p["final_performance_any_goal"] for p in mine if not p["reached_100"]]
            rows.append(
                {
                    "arm": arm_name(teacher, explainer),
                    "condition": condition,
                    "reached_100": sum(bool(p["reached_100"]) for p in mine),
                    "n": len(mine),
                    "demonstrations": float(np.mean(demos[condition])),
                    "stopped_at_max": sum(bool(p["stopped_at_max_sets"]) for p in mine),
                    "missed_any_goal": float(np.mean(short)) if short else None,
                    "p_demonstrations": p_value,
                }
            )
    return rows


def pilot_markdown(rows: Sequence[dict]) -> str:
    """The pilot table as Markdown (one line per arm and condition)."""
    lines = [
        "| teacher + explainer | condition | reach 100% | demonstrations (mean) | stop at "
        "10 sets | any-goal performance of those never at 100% | demonstrations EF vs NF p |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        missed = "-" if r["missed_any_goal"] is None else f"{r['missed_any_goal']:.0f}%"
        lines.append(
            f"| {r['arm']} | {condition_label(r['condition'])} | {r['reached_100']}/{r['n']} | "
            f"{r['demonstrations']:.1f} | {r['stopped_at_max']} | {missed} | "
            f"{r['p_demonstrations']:.3g} |"
        )
    return "\n".join(lines)
