"""The paper's reported figures beside this study's (``analyze --compare-paper``).

The paper's numbers and where each comes from are data (``analysis/data/paper.toml``); this
module computes the same quantity from an analysis, by the entry's ``key``:

- ``participants``: participants analysed;
- ``ef_reached_100``: EF participants whose final performance is 100% (as "k of n");
- ``nf_never_100``: NF participants whose robot was below 100% after every set, the whole
  performance history (one at 100% after some set who then dropped did reach it);
- ``nf_ended_at_max_sets``: NF participants who taught ``max_sets`` sets (reaching 100% or not);
- ``wilcoxon.<condition>.<kind>``: the Wilcoxon row: p; initial and final mean + sd; W;
- ``demographic.<id>``: mean (sd) of a demographic answer;
- ``duration_minutes``: median session duration in minutes.
"""

from __future__ import annotations

import tomllib
from importlib import resources

from lfdtui.analysis.metrics import Selection, ever_reached_100
from lfdtui.analysis.stats import StudyStats, describe
from lfdtui.study.vocab import Condition


def paper_figures() -> list[dict]:
    """The shipped entries: key, label, paper (number or text), source."""
    text = (resources.files("lfdtui.analysis") / "data" / "paper.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)["figure"]


def _people(selection: Selection, condition: str | None = None) -> list[dict]:
    return [
        i.summary.metrics
        for i in selection.included
        if i.summary is not None and (condition is None or i.condition == condition)
    ]


def _count(selection: Selection, condition: str, test) -> str:
    people = _people(selection, condition)
    return f"{sum(1 for p in people if test(p))} of {len(people)}"


def _num(value: float, digits: int = 2) -> str:
    return "-" if value != value else f"{value:.{digits}f}"


def _wilcoxon(stats: StudyStats, condition: str, kind: str) -> str:
    row = next(
        (
            r
            for r in stats.wilcoxon
            if r["condition"] == condition and r["metric"] == f"{kind}_accuracy"
        ),
        None,
    )
    if row is None:
        return "-"
    return (
        f"p {_num(row['p'], 3)}; {_num(row['mean_initial'])} + {_num(row['sd_initial'])}; "
        f"{_num(row['mean_final'])} + {_num(row['sd_final'])}; W {_num(row['W'], 1)}"
    )


def ours(key: str, selection: Selection, stats: StudyStats) -> str:
    """This study's value of the quantity `key` (see the module docstring)."""
    if key == "participants":
        return str(len(_people(selection)))
    if key == "ef_reached_100":
        return _count(selection, Condition.EF, lambda p: p["reached_100"])
    if key == "nf_never_100":
        return _count(selection, Condition.NF, lambda p: not ever_reached_100(p))
    if key == "nf_ended_at_max_sets":
        return _count(selection, Condition.NF, lambda p: p["ended_at_max_sets"])
    if key.startswith("wilcoxon."):
        _, condition, kind = key.split(".")
        return _wilcoxon(stats, condition, kind)
    if key.startswith("demographic."):
        d = describe(
            [p.get(f"demographic_{key.split('.', 1)[1]}", float("nan")) for p in _people(selection)]
        )
        return f"{_num(d['mean'])} (sd {_num(d['sd'])})"
    if key == "duration_minutes":
        d = describe([p["duration_s"] / 60 for p in _people(selection)])
        return f"median {_num(d['median'], 1)}"
    raise KeyError(f"no computation for the paper figure {key!r}")


def comparison_rows(selection: Selection, stats: StudyStats) -> list[dict]:
    """One row per paper figure: key, label, paper, this_study, source."""
    return [
        {
            "key": f["key"],
            "label": f["label"],
            "paper": str(f["paper"]),
            "this_study": ours(f["key"], selection, stats),
            "source": f["source"],
        }
        for f in paper_figures()
    ]
