"""Simulation-based power: fresh simulated studies per group size, the tests `analyze` runs.

A *study* is `n` EF and `n` NF simulated participants (a study file with its own conditions:
`n` in each of its k arms), each with its own seed and its own population draw. Study `i`
at group size `n` is seeded ``SeedSequence([seed, n, i])``, and
participant `j` of it by the `j`-th child of that sequence, so every study is the same bits
whichever worker runs it, in whatever order (and under every teacher: common random numbers).

Per study the participants' metrics are summarised exactly as `analyze` does
(`summarise_log`), and `lfdtui.analysis.stats.analyse` runs every Mann-Whitney U (EF vs NF,
each metric) and Wilcoxon signed-rank test (initial vs final accuracy, each condition); with
the study's own arms, the Kruskal-Wallis test over the arms (``kruskal_wallis``, contrast
`OMNIBUS`) and the Mann-Whitney U of every pair of arms (contrast ``a_vs_b``) instead of EF vs
NF, each a contrast with its own power table. A
study's result (its per-participant summaries and p-values) is one JSON file, written when the
study finishes: an interrupted run resumes from the files it has.

Power of a test at `n` = the share of studies with p < alpha; its 95% interval is Wilson's.
A test that could not be computed in a study (e.g. all values equal) counts as not significant
and is counted in ``untestable``. Under the `null` teacher (EF = NF by construction) the
same share is the false-positive rate, which should be near alpha for every test.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from lfdtui.analysis.arms import analyse_study
from lfdtui.analysis.metrics import metric_specs, summarise_log, survey_items_of
from lfdtui.explain.registry import DEFAULT_EXPLAINER
from lfdtui.safetext import markdown_text
from lfdtui.study.vocab import CONDITIONS, condition_label

if TYPE_CHECKING:
    from lfdtui.sim.population import Population
    from lfdtui.study.config import StudyConfig

MANN_WHITNEY, PAIRED = "mann_whitney", "wilcoxon_paired"
"""The EF-vs-NF test of a between study (Mann-Whitney U) and of a within study (Wilcoxon
signed-rank of each participant's EF - NF difference)."""
EF_VS_NF = (MANN_WHITNEY, PAIRED)
Z95 = 1.959963984540054
RESULT_VERSION = 1
KEPT_COLUMNS_EXCLUDED = (
    "file",
    "feedback",
    "started_utc",
    "study_sha256",
    "lfdtui_version",
    "study_name",
    "status",
    "end_how",
)
"""Per-participant metrics not kept in a study's result (constant or free text)."""


@dataclass(frozen=True)
class StudyTask:
    """One simulated study to run in a worker (picklable)."""

    config: StudyConfig
    population: Population
    teacher: str
    n: int
    index: int
    seed: int
    logs_dir: str | None = None  # --keep-logs: write real session logs here
    explainer: str | None = DEFAULT_EXPLAINER  # lfdtui.explain.registry; None: each arm's own

    @property
    def arm(self) -> str:
        """The run's name for this teacher and explainer (`arm_name`)."""
        return arm_name(self.teacher, self.explainer)

    @property
    def conditions(self) -> tuple[str, ...]:
        """The study's conditions, each given `n` participants."""
        return tuple(self.config.condition_names)

    @property
    def sessions(self) -> int:
        """How many sessions the study simulates: `n` per condition, or of a within design
        n participants doing every block."""
        design = getattr(self.config, "design", None)
        return self.n * (design.count if design is not None else len(self.conditions))


def arm_name(teacher: str, explainer: str | None) -> str:
    """``adaptive`` for a teacher shown the paper's explainer (or each arm's own, None),
    ``adaptive+sham`` for another explainer: the teacher column of the outputs and the folder
    of the results."""
    return teacher if explainer in (DEFAULT_EXPLAINER, None) else f"{teacher}+{explainer}"


def participant_seeds(seed: int, n: int, index: int, arms: int = 2) -> list[int]:
    """The `arms` * n session seeds of study `index` at group size `n` (63-bit, loggable);
    with 2 arms the 2n of every run before studies had more."""
    from lfdtui.sim.batch import session_seeds

    return session_seeds([seed, n, index], arms * n)


def within_plan(task: StudyTask) -> list[tuple[str, int, int]]:
    """A within study's (participant id, order number, seed): `n` participants, each doing
    every block, the orders taken in turn (participant j: order j mod the number of orders, so
    every order is equally often used when n is a multiple of it)."""
    seeds = participant_seeds(task.seed, task.n, task.index)[: task.n]
    from lfdtui.study.design import design_of

    orders = len(design_of(task.config).orders)
    return [
        (f"sim-n{task.n}-s{task.index:04d}-{j:03d}", j % orders, s) for j, s in enumerate(seeds)
    ]


def _within_logs(task: StudyTask, participant: str, order: int, seed: int) -> list:
    """The block logs of one simulated within participant, block by block."""
    if task.logs_dir is None:
        from lfdtui.sim.memory import simulate_blocks_in_memory

        return simulate_blocks_in_memory(
            task.config, participant, order, seed, task.teacher, task.population, task.explainer
        )
    from lfdtui.sim.teachers import run_simulated_participant
    from lfdtui.store.log_reader import read_log

    folder = Path(task.logs_dir) / task.arm / f"n{task.n:03d}" / f"study-{task.index:04d}"
    return [
        read_log(path)
        for path in run_simulated_participant(
            task.config,
            folder,
            participant,
            seed,
            task.teacher,
            population=task.population,
            explainer=task.explainer,
        )
    ]


def study_plan(task: StudyTask) -> list[tuple[str, str, int]]:
    """(participant id, condition, seed) of every participant: the first n in the study's
    first condition (EF), the next n in its second (NF), and so on."""
    conditions = task.conditions
    seeds = participant_seeds(task.seed, task.n, task.index, len(conditions))
    return [
        (f"sim-n{task.n}-s{task.index:04d}-{j:03d}", conditions[j // task.n], s)
        for j, s in enumerate(seeds)
    ]


def _session_log(task: StudyTask, participant: str, condition: str, seed: int):
    if task.logs_dir is None:
        from lfdtui.sim.memory import simulate_in_memory

        return simulate_in_memory(
            task.config, participant, condition, seed, task.teacher, task.population, task.explainer
        )
    from lfdtui.sim.teachers import run_simulated_session
    from lfdtui.store.log_reader import read_log

    folder = Path(task.logs_dir) / task.arm / f"n{task.n:03d}" / f"study-{task.index:04d}"
    path = run_simulated_session(
        task.config,
        folder,
        participant,
        condition,
        seed,
        task.teacher,
        population=task.population,
        explainer=task.explainer,
    )
    return read_log(path)


def run_study(task: StudyTask) -> dict:
    """Simulate one study and test it: {teacher (the arm), teacher_model, explainer, n,
    study, participants (each naming its explainer), tests}."""
    from lfdtui.sim.executor import pin_blas_threads

    pin_blas_threads()
    participants, items = [], None
    within = getattr(task.config, "design", None) is not None
    logs = (
        [
            log
            for pid, order, seed in within_plan(task)
            for log in _within_logs(task, pid, order, seed)
        ]
        if within
        else (_session_log(task, pid, condition, seed) for pid, condition, seed in study_plan(task))
    )
    for log in logs:
        items = items or survey_items_of(log.header)
        metrics = summarise_log(log, with_events=False).metrics
        kept = {k: v for k, v in metrics.items() if k not in KEPT_COLUMNS_EXCLUDED}
        condition = str(log.header["condition"])
        shown = task.explainer or task.config.condition_spec(condition).explainer
        participants.append({**kept, "explainer": shown})
    tests = (
        within_tests(participants, items)
        if within
        else study_tests(participants, items, task.conditions)
    )
    return {
        "version": RESULT_VERSION,
        "teacher": task.arm,
        "teacher_model": task.teacher,
        "explainer": task.explainer,
        "n": task.n,
        "study": task.index,
        "seed": task.seed,
        "participants": participants,
        "tests": tests,
    }


OMNIBUS = "omnibus"
"""The contrast of a test over all of a study's arms (Kruskal-Wallis)."""


def contrast_name(a: str, b: str) -> str:
    """The contrast of a pair of arms: ``adaptive_vs_random`` (``ef_vs_nf``)."""
    return f"{a}_vs_{b}"


def study_tests(
    participants: Sequence[dict], survey_items, conditions: Sequence[str] = CONDITIONS
) -> list[dict]:
    """Every test `analyze` runs on these participants: {test, metric, condition (the
    contrast), p, direction}; the study's own `conditions` give the Kruskal-Wallis test over
    them and the Mann-Whitney test of every pair (`lfdtui.analysis.designs.between_arms`)."""
    result = analyse_study(
        participants,
        metric_specs(survey_items) if survey_items else metric_specs(),
        conditions=conditions,
    )
    tests = [
        {
            "test": "mann_whitney",
            "metric": row["metric"],
            "condition": "ef_vs_nf",
            "p": row["p"],
            "direction": _sign(row.get("z")),
        }
        for row in result.mann_whitney
    ]
    if result.design is not None:
        tests += [
            {
                "test": "kruskal_wallis",
                "metric": row["metric"],
                "condition": OMNIBUS,
                "p": row["p"],
                "direction": 0,
            }
            for row in result.design.omnibus
        ]
        tests += [
            {
                "test": "mann_whitney",
                "metric": row["metric"],
                "condition": contrast_name(row["arm_a"], row["arm_b"]),
                "p": row["p"],
                "direction": _sign(row.get("z")),
            }
            for row in result.design.pairwise
        ]
    tests += [
        {
            "test": "wilcoxon",
            "metric": row["metric"],
            "condition": row["condition"],
            "p": row["p"],
            "direction": _sign(row.get("z")),
        }
        for row in result.wilcoxon
    ]
    return tests


def within_tests(participants: Sequence[dict], survey_items) -> list[dict]:
    """The paired EF-vs-NF tests `analyze` runs on a within study's blocks
    (`lfdtui.analysis.within`): {test, metric, condition, p, direction (+: EF higher)}."""
    from lfdtui.analysis.within import within_study

    specs = metric_specs(survey_items) if survey_items else metric_specs()
    paired = within_study(participants, specs)
    return [
        {
            "test": PAIRED,
            "metric": row["metric"],
            "condition": "ef_vs_nf",
            "p": row["p"],
            "direction": _sign(row.get("r_rb")),
        }
        for row in paired.stats.pairwise
    ]


def _sign(value) -> int:
    if value is None or not isinstance(value, (int, float)) or math.isnan(value):
        return 0
    return int(np.sign(value))


# --------------------------------------------------------------------------- result files


def result_path(out: Path, teacher: str, n: int, index: int) -> Path:
    return Path(out) / "studies" / teacher / f"n{n:03d}" / f"study-{index:04d}.json"


def write_result(out: Path, result: dict) -> Path:
    """Write one study's result atomically (a kill never leaves half a file)."""
    path = result_path(out, result["teacher"], result["n"], result["study"])
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".study.", suffix=".tmp")
    with os.fdopen(fd, "w", encoding="utf-8") as handle:
        json.dump(result, handle, sort_keys=True, separators=(",", ":"))
    os.replace(tmp, path)
    return path


def read_result(path: Path) -> dict | None:
    """A finished study's result, or None when the file is missing or unreadable (redo it)."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("version") == RESULT_VERSION else None


# --------------------------------------------------------------------------- power


def wilson(successes: int, trials: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a proportion (95% by default); (nan, nan) without trials."""
    if trials == 0:
        return math.nan, math.nan
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = (
        z / (1 + z * z / trials) * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials))
    )
    # at p = 0 and p = 1 one bound is p exactly; rounding put it 1e-17 beyond p
    return min(p, max(0.0, centre - half)), max(p, min(1.0, centre + half))


def power_rows(results: Iterable[dict], alpha: float = 0.05) -> list[dict]:
    """Tidy rows: one per (teacher, test, metric, condition, n) with power and its interval."""
    tally: dict[tuple, list[int]] = {}
    for result in results:
        for test in result["tests"]:
            key = (result["teacher"], test["test"], test["metric"], test["condition"], result["n"])
            counts = tally.setdefault(key, [0, 0, 0])
            p = test["p"]
            untestable = p is None or (isinstance(p, float) and math.isnan(p))
            counts[0] += 1
            counts[1] += (not untestable) and p < alpha
            counts[2] += untestable
    rows = []
    for (teacher, test, metric, condition, n), (studies, hits, untested) in sorted(tally.items()):
        low, high = wilson(hits, studies)
        rows.append(
            {
                "teacher": teacher,
                "test": test,
                "metric": metric,
                "condition": condition,
                "n_per_group": n,
                "studies": studies,
                "significant": hits,
                "power": hits / studies,
                "ci_low": low,
                "ci_high": high,
                "untestable": untested,
                "alpha": alpha,
            }
        )
    return rows


def smallest_n(rows: Sequence[dict], target: float = 0.8) -> list[dict]:
    """Per (teacher, test, metric, condition): the smallest n whose power >= target (None when
    no n reaches it) and the smallest n whose Wilson lower bound does."""
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault(
            (row["teacher"], row["test"], row["metric"], row["condition"]), []
        ).append(row)
    out = []
    for key, items in groups.items():
        items.sort(key=lambda r: r["n_per_group"])
        point = next((r["n_per_group"] for r in items if r["power"] >= target), None)
        sure = next((r["n_per_group"] for r in items if r["ci_low"] >= target), None)
        out.append(
            {
                "teacher": key[0],
                "test": key[1],
                "metric": key[2],
                "condition": key[3],
                "n_for_target": point,
                "n_for_target_ci": sure,
                "target": target,
                "power_at_largest_n": items[-1]["power"],
                "largest_n": items[-1]["n_per_group"],
            }
        )
    return out


def groups_sizes(text: str) -> list[int]:
    """``"10,13,20"`` -> [10, 13, 20] (ValueError for anything else or n < 3)."""
    try:
        sizes = sorted({int(part) for part in text.split(",") if part.strip()})
    except ValueError:
        raise ValueError(f"{text!r} is not a list of whole numbers (e.g. 10,13,20)") from None
    if not sizes or sizes[0] < 3:
        raise ValueError("group sizes must be integers >= 3 (the tests need 3 per group)")
    return sizes


CONDITION_NAMES = {"ef_vs_nf": "EF vs NF", **{c: condition_label(c) for c in CONDITIONS}}


# --------------------------------------------------------------------------- outputs

HEADLINE = (
    "n_demonstrations",
    "teaching_efficiency",
    "early_teaching_efficiency",
    "final_performance",
    "action_final_accuracy",
    "goal_final_accuracy",
    "goal_final_certainty",
)
"""The Mann-Whitney metrics drawn in the power-curve figure."""


def false_positive_rows(rows: Sequence[dict], teacher: str = "null") -> list[dict]:
    """Per EF-vs-NF test under `teacher`: studies pooled over every n, the rejection rate and
    its Wilson interval, and whether the interval contains alpha. (The Wilcoxon tests compare
    initial with final accuracy, which really differ under every teacher: not false positives.)"""
    pooled: dict[tuple, list[int]] = {}
    alpha = 0.05
    for row in rows:
        if row["teacher"] != teacher or row["test"] not in (
            "mann_whitney",
            "kruskal_wallis",
            PAIRED,
        ):
            continue
        alpha = row["alpha"]
        counts = pooled.setdefault((row["test"], row["metric"], row["condition"]), [0, 0, 0])
        counts[0] += row["studies"]
        counts[1] += row["significant"]
        counts[2] = max(counts[2], row["significant"] / row["studies"])
    out = []
    for (test, metric, condition), (studies, hits, worst) in sorted(pooled.items()):
        low, high = wilson(hits, studies)
        out.append(
            {
                "test": test,
                "metric": metric,
                "condition": condition,
                "studies": studies,
                "false_positive_rate": hits / studies,
                "ci_low": low,
                "ci_high": high,
                "worst_n_rate": worst,
                "contains_alpha": low <= alpha <= high,
            }
        )
    return out


EFFECT_METRIC = "n_demonstrations"
"""The headline metric whose EF-vs-NF effect `effect_rows` compares across arms."""


def effect_rows(results: Iterable[dict], alpha: float = 0.05) -> list[dict]:
    """Per arm and n: studies, mean NF - EF number of demonstrations, its share of the
    adaptive teacher's (same n), and the Mann-Whitney power with its Wilson interval; the
    sham's row beside the real explainer's says how much of the effect needs the content."""
    cells: dict[tuple[str, int], list[tuple[float, bool]]] = {}
    for result in results:
        people = result["participants"]
        if not {p["condition"] for p in people} <= set(CONDITIONS):  # the study's own arms
            continue
        means = [
            np.mean([p[EFFECT_METRIC] for p in people if p["condition"] == c]) for c in CONDITIONS
        ]
        p = next(
            (
                t["p"]
                for t in result["tests"]
                if t["test"] in EF_VS_NF and t["metric"] == EFFECT_METRIC
            ),
            None,
        )
        significant = isinstance(p, (int, float)) and p == p and p < alpha
        cells.setdefault((result["teacher"], result["n"]), []).append(
            (float(means[1] - means[0]), significant)
        )
    rows: list[dict[str, Any]] = []
    for (arm, n), values in sorted(
        cells.items(), key=lambda kv: (kv[0][1], kv[0][0] == "null", kv[0][0])
    ):
        effect = float(np.mean([v for v, _ in values]))
        hits = sum(h for _, h in values)
        low, high = wilson(hits, len(values))
        rows.append(
            {
                "arm": arm,
                "n_per_group": n,
                "studies": len(values),
                "effect": effect,
                "power": hits / len(values),
                "ci_low": low,
                "ci_high": high,
            }
        )
    for row in rows:
        real = next(
            (r for r in rows if r["arm"] == "adaptive" and r["n_per_group"] == row["n_per_group"]),
            None,
        )
        row["share_of_adaptive"] = (
            row["effect"] / real["effect"] if real and real["effect"] else math.nan
        )
    return rows


def effect_markdown(rows: Sequence[dict]) -> str:
    """`effect_rows` as a Markdown table."""
    lines = [
        "| teacher + explainer | n per group | studies | NF - EF demonstrations (mean) | "
        "share of adaptive's | power (95% Wilson) |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        share = "-" if math.isnan(r["share_of_adaptive"]) else f"{r['share_of_adaptive']:.2f}"
        lines.append(
            f"| {markdown_text(r['arm'])} | {r['n_per_group']} | {r['studies']} | "
            f"{r['effect']:+.1f} | {share} | {_pct(r['power'])} "
            f"[{_pct(r['ci_low'])}, {_pct(r['ci_high'])}] |"
        )
    return "\n".join(lines)


def power_figure(rows: Sequence[dict], stem: Path, alpha: float, target: float) -> list[Path]:
    """Power curves (Mann-Whitney, headline metrics) with Wilson 95% bars, one panel per
    teacher; the null teacher's panel is the false-positive rate (alpha dashed)."""
    import matplotlib
    from matplotlib.figure import Figure

    from lfdtui.analysis.figures import RC, _save

    teachers = sorted({r["teacher"] for r in rows}, key=lambda t: (t == "null", t))
    sizes = sorted({r["n_per_group"] for r in rows})
    test, contrast = curve_test(rows)
    dodge = 0.012 * (sizes[-1] - sizes[0] if len(sizes) > 1 else 1)
    with matplotlib.rc_context(RC):
        fig = Figure(figsize=(5.2 * len(teachers), 4.8), layout="constrained")
        axes = fig.subplots(1, len(teachers), squeeze=False)[0]
        for ax, teacher in zip(axes, teachers, strict=True):
            top = 0.0
            for k, metric in enumerate(HEADLINE):
                mine = sorted(
                    (
                        r
                        for r in rows
                        if r["teacher"] == teacher
                        and r["metric"] == metric
                        and r["test"] == test
                        and r["condition"] == contrast
                    ),
                    key=lambda r: r["n_per_group"],
                )
                if not mine:
                    continue
                x = [r["n_per_group"] + (k - len(HEADLINE) / 2) * dodge for r in mine]
                y = [r["power"] for r in mine]
                err = [
                    [r["power"] - r["ci_low"] for r in mine],
                    [r["ci_high"] - r["power"] for r in mine],
                ]
                top = max([top] + [r["ci_high"] for r in mine])
                ax.errorbar(x, y, yerr=err, marker="o", ms=3, capsize=2, lw=1.2, label=metric)
            null = teacher == "null"
            ax.axhline(
                alpha if null else target,
                ls="--",
                color="grey",
                lw=1,
                label=f"alpha = {alpha:g}" if null else f"target {target:g}",
            )
            ax.set_ylim(0, min(1.02, max(0.2, top + 0.03)) if null else 1.02)
            ax.set_xticks(sizes)
            ax.set_xlabel("participants per group (n)")
            ax.set_ylabel(
                f"false-positive rate (p < {alpha:g})" if null else f"power (p < {alpha:g})"
            )
            counts = sorted({r["studies"] for r in rows if r["teacher"] == teacher}) or [0]
            studies = str(counts[0]) if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"
            compared = contrast_label(contrast)
            same = "EF = NF" if contrast == "ef_vs_nf" else "arms alike"
            ax.set_title(
                f"{teacher}: {same + ' by construction' if null else compared}, "
                f"{studies} simulated studies per n\n"
                f"{'Mann-Whitney U' if test == 'mann_whitney' else TEST_NAMES[test]}, "
                "95% Wilson intervals",
                fontsize=9,
            )
            ax.legend(
                fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3, frameon=False
            )
        stem.parent.mkdir(parents=True, exist_ok=True)
        return _save(fig, stem)


def write_power_csv(path: Path, rows: Sequence[dict]) -> Path:
    import csv

    columns = list(rows[0]) if rows else ["teacher", "test", "metric", "condition", "n_per_group"]
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns, lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow(
                {k: (f"{v:.6f}" if isinstance(v, float) else v) for k, v in row.items()}
            )
    return path


TEST_NAMES = {
    "mann_whitney": "Mann-Whitney",
    "kruskal_wallis": "Kruskal-Wallis",
    "wilcoxon": "Wilcoxon",
    PAIRED: "paired Wilcoxon signed-rank",
}


def contrast_label(contrast: str) -> str:
    """A contrast as tables name it: "EF vs NF", "all arms", "adaptive vs random"."""
    if contrast == OMNIBUS:
        return "all arms"
    return CONDITION_NAMES.get(contrast, contrast.replace("_vs_", " vs "))


def _power_by_n(rows: Sequence[dict], test: str, contrast: str, sizes: Sequence[int]) -> list[str]:
    """The power table by n of one contrast's `test`: a row per headline metric."""
    lines = [
        "| metric | " + " | ".join(f"n={n}" for n in sizes) + " |",
        "|---|" + "---|" * len(sizes),
    ]
    for metric in HEADLINE:
        cells = []
        for n in sizes:
            row = next(
                (
                    r
                    for r in rows
                    if r["metric"] == metric
                    and r["test"] == test
                    and r["condition"] == contrast
                    and r["n_per_group"] == n
                ),
                None,
            )
            cells.append(
                f"{_pct(row['power'])} [{_pct(row['ci_low'])}, {_pct(row['ci_high'])}]"
                if row
                else "-"
            )
        lines.append(f"| {metric} | " + " | ".join(cells) + " |")
    return lines


def curve_test(rows: Sequence[dict]) -> tuple[str, str]:
    """The (test, contrast) the power curves draw: EF vs NF by Mann-Whitney, or for a study
    of its own arms the Kruskal-Wallis test over all of them, for a within study the paired
    Wilcoxon test of EF vs NF."""
    if any(r["test"] == PAIRED for r in rows):
        return PAIRED, "ef_vs_nf"
    if any(r["condition"] == "ef_vs_nf" for r in rows) or not any(
        r["condition"] == OMNIBUS for r in rows
    ):
        return "mann_whitney", "ef_vs_nf"
    return "kruskal_wallis", OMNIBUS


def _pct(value: float) -> str:
    return "-" if value is None or math.isnan(value) else f"{100 * value:.1f}%"


def power_markdown(
    rows: Sequence[dict], run: dict, figure: Sequence[Path], effects: Sequence[dict] = ()
) -> str:
    """The Markdown summary: the effect on demonstrations per arm (`effect_rows`), smallest n
    for the target power, the power table, the false-positive rates under the null teacher."""
    target, alpha = run["target"], run["alpha"]
    lines = [
        "# Power analysis (simulated studies)",
        "",
        f"Teachers {markdown_text(', '.join(run['teachers']))}; population "
        f"{markdown_text(run['population'])} "
        f"(sha256 {markdown_text(run['population_sha256'][:12])}); "
        f"study {markdown_text(run['study'])} (sha256 "
        f"{markdown_text(run['study_sha256'][:12])}); seed {run['seed']}; "
        f"n per group {run['sizes']}; "
        f"alpha {alpha}; target power {target}. Every study is fresh (not a resample). "
        "All data are simulated; time metrics come from the population's response-time model.",
        "",
    ]
    if run.get("design") == "within":
        lines += [
            "A within-participant study: n is the number of participants, each doing "
            "every block (the orders in turn); the test is the paired Wilcoxon "
            "signed-rank test of each participant's EF - NF difference "
            "(`wilcoxon_paired`).",
            "",
        ]
    if figure:
        lines += [f"![power curves]({figure[0].name})", ""]
    if effects:
        lines += [
            "## Effect on the number of demonstrations, by teacher and explainer",
            "",
            effect_markdown(effects),
            "",
        ]
    for teacher in (t for t in run["teachers"] if t != "null"):
        mine = [r for r in rows if r["teacher"] == teacher]
        lines += [
            f"## Teacher {teacher}: smallest n per group with power >= {target}",
            "",
            "| test | metric | groups | n (power >= target) | n (Wilson low >= target) | "
            "power at largest n |",
            "|---|---|---|---|---|---|",
        ]
        for s in sorted(
            smallest_n(mine, target), key=lambda s: (s["test"], s["metric"], s["condition"])
        ):
            lines.append(
                f"| {s['test']} | {s['metric']} | {contrast_label(s['condition'])} | "
                f"{s['n_for_target'] or '> ' + str(s['largest_n'])} | "
                f"{s['n_for_target_ci'] or '> ' + str(s['largest_n'])} | "
                f"{_pct(s['power_at_largest_n'])} |"
            )
        contrasts = list(
            dict.fromkeys((r["test"], r["condition"]) for r in mine if r["test"] != "wilcoxon")
        )
        if contrasts in ([], [("mann_whitney", "ef_vs_nf")]):
            lines += ["", "Power by n (Mann-Whitney, headline metrics; 95% Wilson interval):", ""]
            lines += _power_by_n(mine, "mann_whitney", "ef_vs_nf", run["sizes"])
        for test, contrast in contrasts if contrasts != [("mann_whitney", "ef_vs_nf")] else []:
            lines += [
                "",
                f"Power by n, {contrast_label(contrast)} ({TEST_NAMES[test]}, headline "
                "metrics; 95% Wilson interval):",
                "",
            ]
            lines += _power_by_n(mine, test, contrast, run["sizes"])
        lines.append("")
    if "null" in run["teachers"]:
        fp = false_positive_rows(rows)
        bad = [r for r in fp if not r["contains_alpha"]]
        lines += [
            "## False-positive rate (teacher null: EF and NF behave identically)",
            "",
            f"Pooled over every n. {len(fp) - len(bad)} of {len(fp)} tests have a 95% "
            f"interval containing alpha = {alpha}.",
            "",
            "| test | metric | groups | studies | rate | 95% CI | worst n |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in fp:
            lines.append(
                f"| {r['test']} | {r['metric']} | {contrast_label(r['condition'])} | "
                f"{r['studies']} | {_pct(r['false_positive_rate'])} | "
                f"[{_pct(r['ci_low'])}, {_pct(r['ci_high'])}]"
                f"{'' if r['contains_alpha'] else ' (excludes alpha)'} | "
                f"{_pct(r['worst_n_rate'])} |"
            )
        lines.append("")
    return "\n".join(lines)
