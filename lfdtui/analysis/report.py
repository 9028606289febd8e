"""The analysis report: one Markdown file that states what was analysed (and what was left out,
and why), the paper's tables, and links every CSV and figure (relative links only)."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path

from lfdtui import __version__
from lfdtui.analysis.arms import DESIGN_FILES, DESIGN_PREFIX, DESIGN_PURPOSE
from lfdtui.analysis.exports import TABLE_FILES, TABLE_PURPOSE
from lfdtui.analysis.metrics import Selection, ever_reached_100, study_arms
from lfdtui.analysis.stats import StudyStats, describe
from lfdtui.safetext import markdown_text
from lfdtui.study.vocab import CONDITIONS, PerformanceDefinition, condition_label

DEFINITIONS = """\
* **Robot performance** (%): share of the non-goal free states whose noise-free rollout of the
  learnt policy ends in a state of T_u (the terminal states of the participant's valid
  demonstrations); after each set, and *final* = after the last set. The any-goal share is in
  `final_goal_reach` / `sets.csv`.
* **Number of demonstrations**: valid demonstrations the final robot learnt from.
* **Teaching efficiency** = final performance / number of demonstrations (% per demonstration).
* **Early teaching efficiency** = performance after 4 sets / its demonstrations (20 with 5 per
  set). A participant who stopped before 4 sets is scored at their last set (their early
  efficiency equals their teaching efficiency; `early_truncated` = TRUE); the variant that always
  divides by 20 is `early_teaching_efficiency_20` (exported, not tested).
* **Prediction accuracy**: correct answers (0-5) per sub-task, initial (after set 1) and final
  (after the last set) separately; **certainty**: mean 1-7 rating; **time**: summed seconds,
  each prediction from the `step` record that opened it to its answer (`t_mono`; pauses between a
  quit and a resume not counted); `*_time_s` without a phase = initial + final. An unfinished
  sub-task gives no value.
* **Perception**: survey answers raw (Q4 mental demand is a reverse scale: higher = more
  demanding; tests and Fig. 9 use it raw, as the paper does; reversing changes only the sign of
  the effect size). `q4_reversed` = 8 - Q4; `perception_mean` = mean of Q1-Q3 and reversed Q4.
* Sena & Howard's *efficacy* and *efficiency* coincide here with robot performance and teaching
  efficiency (the share of start states taught successfully, and that per demonstration).
* **Tests**: Shapiro-Wilk per metric and condition; Mann-Whitney U two-sided EF vs NF, `U` =
  U_EF, effect sizes rank-biserial `r_rb = 2U_EF/(n_EF n_NF) - 1` and `r_z = Z/sqrt(N)` (both
  positive when EF is higher); Wilcoxon signed-rank two-sided on final - initial accuracy within
  a condition, `W` = min(W+, W-), effect size matched-pairs rank-biserial (positive when final is
  higher). Stars: *** p < 0.001, ** p < 0.01, * p < 0.05, ns, on the raw p (the paper applied
  no correction for multiple comparisons); `p (Holm)` adjusts within each family of distinct
  tests, an alias (the same test under another name) counted once. A test needs 3 values per
  group (pairs) that are not all equal; otherwise the table gives the descriptive statistics
  and a note.
"""


def fmt(value, digits: int = 3) -> str:
    """A number for a table: NaN/None -> '-', integers plain, others to `digits` decimals."""
    if value is None or value == "":
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int,)):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        if value == int(value) and abs(value) < 1e9:
            return str(int(value))
        if abs(value) < 0.5 * 10**-digits:  # tiny (e.g. simulated times): significant digits
            return f"{value:.{max(digits, 2)}g}"
        return f"{value:.{digits}f}"
    return str(value)


def fmt_p(p: float, star: str = "") -> str:
    if p is None or (isinstance(p, float) and math.isnan(p)):
        return "-"
    text = "<0.001" if p < 0.001 else f"{p:.3f}"
    return f"{text}{star if star != 'ns' else ' ns'}"


def outcome_summary(selection: Selection) -> list[dict]:
    """Per condition: participants, how many reached the threshold, ended at 100%, were at
    100% after some set (the whole history), stopped at max sets, continued voluntarily;
    median sets and demonstrations to the threshold."""
    rows = []
    arms = study_arms(selection.included)  # EF and NF, or the study file's own conditions
    for condition in arms:
        people = [
            i.summary.metrics
            for i in selection.included
            if i.summary is not None and i.condition == condition
        ]
        if not people:
            continue
        reached = [p for p in people if p["reached_threshold"]]
        rows.append(
            {
                "condition": condition_label(condition, arms),
                "n": len(people),
                "reached_threshold": len(reached),
                "reached_100": sum(1 for p in people if p["reached_100"]),
                "ever_reached_100": sum(1 for p in people if ever_reached_100(p)),
                "stopped_at_max_sets": sum(1 for p in people if p["stopped_at_max_sets"]),
                "voluntary_continuation": sum(1 for p in people if p["voluntary_continuation"]),
                "median_demos_to_threshold": describe([p["demos_to_threshold"] for p in reached])[
                    "median"
                ],
                "median_demonstrations": describe([p["n_demonstrations"] for p in people])[
                    "median"
                ],
                "median_final_performance": describe([p["final_performance"] for p in people])[
                    "median"
                ],
            }
        )
    return rows


def _mann_whitney_section(stats: StudyStats, tables, base: Path) -> list[str]:
    lines: list[str] = []
    lines += [
        "## EF vs NF: Mann-Whitney U",
        "",
        "Median [IQR] and mean ± sd per condition; U = U_EF; effect sizes positive when EF is "
        f"higher. CSV: [{TABLE_FILES['mann_whitney']}]({_rel(tables['mann_whitney'][0], base)}); "
        f"all descriptives: [{TABLE_FILES['descriptives']}]"
        f"({_rel(tables['descriptives'][0], base)}).",
        "",
    ]
    distinct = [r for r in stats.mann_whitney if not r["alias_of"]]
    tested = sum(1 for r in distinct if not math.isnan(r["p"]))
    lines += [HOLM_NOTE.format(family=f"the {tested} distinct Mann-Whitney tests"), ""]
    lines += _table(
        [
            "metric",
            "n EF/NF",
            "EF median [IQR]",
            "NF median [IQR]",
            "EF mean ± sd",
            "NF mean ± sd",
            "U",
            "p",
            "p (Holm)",
            "r_rb",
            "r_z",
            "note",
        ],
        [
            (
                r["label"] + (f" ({r['unit']})" if r["unit"] else ""),
                f"{r['n_ef']}/{r['n_nf']}",
                f"{fmt(r['median_ef'])} [{fmt(r['iqr_ef'])}]",
                f"{fmt(r['median_nf'])} [{fmt(r['iqr_nf'])}]",
                f"{fmt(r['mean_ef'])} ± {fmt(r['sd_ef'])}",
                f"{fmt(r['mean_nf'])} ± {fmt(r['sd_nf'])}",
                fmt(r["U_ef"], 1),
                fmt_p(r["p"], r["stars"]),
                fmt_p(r["p_holm"]),
                fmt(r["r_rb"]),
                fmt(r["r_z"]),
                r["note"],
            )
            for r in distinct
        ],
    )
    lines.append("")
    return lines + _aliases_lines(stats)


def _aliases_lines(stats: StudyStats) -> list[str]:
    """One line naming each alias and the test it repeats (reported once, above)."""
    labels = {r["metric"]: r["label"] for r in stats.mann_whitney}
    aliases = [
        f"`{r['metric']}` ({markdown_text(r['label'])}) = `{r['alias_of']}` "
        f"({markdown_text(labels[r['alias_of']])})"
        for r in stats.mann_whitney
        if r["alias_of"]
    ]
    if not aliases:
        return []
    return [
        "Aliases, the same tests as the rows they name (same U and p; reported once and "
        "not counted in Holm; in the CSV with `alias_of`): " + "; ".join(aliases) + ".",
        "",
    ]


def _descriptives_section(stats: StudyStats, tables, base: Path) -> list[str]:
    """When no between-condition test could run: per-condition descriptives and the reason."""
    present = [c for c in CONDITIONS if stats.counts.get(c)]
    lines = [
        "## Descriptive statistics",
        "",
        "No between-condition test could run (see the notes above); per condition: n, "
        f"median [IQR], mean ± sd. CSV: [{TABLE_FILES['descriptives']}]"
        f"({_rel(tables['descriptives'][0], base)}); the test table with its notes: "
        f"[{TABLE_FILES['mann_whitney']}]({_rel(tables['mann_whitney'][0], base)}).",
        "",
    ]
    rows: dict[str, dict] = {}
    for r in stats.descriptives:
        if r["condition"] in present:
            rows.setdefault(r["metric"], {"label": r["label"]})[r["condition"]] = r
    headers = ["metric"] + [
        f"{condition_label(c)} {h}" for c in present for h in ("n", "median [IQR]", "mean ± sd")
    ]
    body = []
    for entry in rows.values():
        cells = [entry["label"]]
        for c in present:
            d = entry[c]
            cells += [
                d["n"],
                f"{fmt(d['median'])} [{fmt(d['iqr'])}]",
                f"{fmt(d['mean'])} ± {fmt(d['sd'])}",
            ]
        body.append(cells)
    return lines + _table(headers, body) + [""]


def _table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    def cell(text) -> str:
        return markdown_text(text)

    out = ["| " + " | ".join(headers) + " |", "| " + " | ".join("---" for _ in headers) + " |"]
    out += ["| " + " | ".join(cell(c) for c in row) + " |" for row in rows]
    return out


def _rel(path: Path, base: Path) -> str:
    return Path(os.path.relpath(path, base)).as_posix()


HOLM_NOTE = (
    "p (Holm): Holm's step-down adjustment for multiple comparisons within {family}; "
    "the paper reports raw p-values only, with no correction."
)
ZERO_WORDS = {
    "wilcox": "dropped before ranking, scipy's default",
    "pratt": "ranked, then left out of both rank sums (Pratt)",
}
TABLE2_NOTE = (
    "Note on the paper's Table II: its U_F values (148 and 152.5 with n = 13; 84 and "
    "89 with n = 10) exceed the largest value a signed-rank statistic can take at "
    "those n (n(n+1)/2 = 91 and 55), so they cannot come from the paired test the "
    "text names and are not reproduced here."
)

PERFORMANCE_WORDS: dict[str, str] = {
    PerformanceDefinition.T_U: (
        "`t_u`, the share of start cells whose noise-free rollout ends in a goal the "
        "participant demonstrated (the paper's Sec. III)"
    ),
    PerformanceDefinition.ANY_GOAL: (
        "`any_goal`, the share of start cells whose rollout ends in either goal (the paper's "
        "Metrics)"
    ),
    PerformanceDefinition.RULE_TARGET: (
        "`rule_target`, the share of start cells whose rollout ends in the goal the budget "
        "rule assigns to that start"
    ),
}


def performance_sentence(selection: Selection) -> str:
    """One sentence naming the performance definition(s) that drove the threshold."""
    used = sorted(
        {
            str(p.summary.metrics.get("performance_definition", PerformanceDefinition.T_U))
            for p in selection.included
            if p.summary is not None
        }
    ) or [PerformanceDefinition.T_U]
    words = " and ".join(PERFORMANCE_WORDS.get(name, f"`{name}`") for name in used)
    arms = study_arms(selection.included)
    compared = (
        "EF vs NF"
        if tuple(arms) == CONDITIONS
        else "between the " + ", ".join(arms.values()) + " arms"
    )
    return (
        f"The threshold and the performance participants saw were defined as {words}; "
        f"all three definitions are tested {compared} below (`final_performance_*`)."
    )


def paper_section(rows: list[dict]) -> list[str]:
    """The paper's reported figures beside this study's (`lfdtui.analysis.paper`)."""
    lines = [
        "## Side by side with the paper",
        "",
        "The paper's reported figures (shipped in `lfdtui/analysis/data/paper.toml`, each "
        "with where it stands in the paper) beside this study's. Table II's U_F cannot be "
        "a signed-rank statistic (see the note above); W is ours.",
        "",
    ]
    lines += _table(
        ["quantity", "paper", "this study", "source in the paper"],
        [(r["label"], r["paper"], r["this_study"], r["source"]) for r in rows],
    )
    return lines + [""]


def write_report(
    path: Path,
    selection: Selection,
    stats: StudyStats,
    tables: dict[str, tuple[Path, int]],
    figures: Sequence[tuple[str, str, list[Path]]],
    include_incomplete: bool,
    n_inputs: int,
    paper_rows: list[dict] | None = None,
) -> Path:
    """Write report.md at `path`; every link is relative to its folder."""
    base = path.parent
    lines = _heading_section(selection, include_incomplete, n_inputs)
    lines += _sessions_section(selection, stats, tables, base)
    lines += _outcome_section(selection)
    if stats.design is not None:
        lines += _design_section(stats, tables, base)
    elif stats.mann_whitney and all(math.isnan(r["p"]) for r in stats.mann_whitney):
        lines += _descriptives_section(stats, tables, base)
    else:
        lines += _mann_whitney_section(stats, tables, base)
    lines += _wilcoxon_section(stats, tables, base)
    if paper_rows is not None:
        lines += paper_section(paper_rows)
    lines += _normality_section(stats, tables, base)
    lines += _figures_section(figures, base)
    lines += _tables_section(tables, base)
    lines += ["", "## Definitions", "", DEFINITIONS]
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def _design_section(stats: StudyStats, tables, base: Path) -> list[str]:
    """The between-arm tests of a study whose arms are not EF and NF: Kruskal-Wallis per
    metric (with each arm's median [IQR]), then the pairwise Mann-Whitney tests' CSV."""
    design = stats.design
    links = "; ".join(
        f"[{DESIGN_FILES[t]}]({_rel(tables[t][0], base)})"
        for t in (DESIGN_PREFIX + "omnibus", DESIGN_PREFIX + "pairwise")
        if t in tables
    )
    lines = [
        f"## {len(design.arms)} arms: Kruskal-Wallis and pairwise Mann-Whitney U",
        "",
        f"Arms: {', '.join(markdown_text(a) for a in design.arms)}. Kruskal-Wallis H per "
        "metric (tie-corrected, chi-square p, effect size epsilon^2 = H / (n - 1)), Holm "
        "over the distinct metrics; every pair of arms by Mann-Whitney U (two-sided, "
        "r_rb > 0: the first arm higher), Holm over the pairs of each metric. CSV: "
        f"{links}.",
        "",
    ]
    rows = [
        (
            r["label"],
            fmt(r["statistic"], 2),
            str(r["df"]),
            fmt_p(r["p"], r["stars"]) if not r["note"] else r["note"],
            fmt_p(r["p_holm"]),
            fmt(r["effect_size"], 3),
            *(f"{fmt(r[f'median_{a}'], 3)} [{fmt(r[f'iqr_{a}'], 3)}]" for a in design.arms),
        )
        for r in design.omnibus
        if not r["alias_of"]
    ]
    lines += _table(
        [
            "metric",
            "H",
            "df",
            "p",
            "p (Holm)",
            "epsilon^2",
            *(f"{markdown_text(a)} median [IQR]" for a in design.arms),
        ],
        rows,
    )
    significant = [r for r in design.pairwise if not r["alias_of"] and r["p_holm"] < 0.05]
    lines += [
        "",
        f"Pairs with Holm-adjusted p < 0.05: {len(significant)} of "
        f"{sum(1 for r in design.pairwise if not r['alias_of'])}"
        + (
            ": "
            + "; ".join(
                f"{markdown_text(r['label'])} {markdown_text(r['arm_a'])} vs "
                f"{markdown_text(r['arm_b'])} (p = {fmt(r['p_holm'], 3)}, "
                f"r_rb = {fmt(r['r_rb'], 2)})"
                for r in significant
            )
            if significant
            else ""
        )
        + ".",
        "",
    ]
    return lines


def _heading_section(selection: Selection, include_incomplete: bool, n_inputs: int) -> list[str]:
    """The title, what was read, and a warning when simulated data is analysed."""
    lines = [
        "# lfdtui analysis report",
        "",
        f"Generated {datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')} by lfdtui "
        f"{__version__} from {n_inputs} session log file(s). Incomplete sessions "
        + ("**included** (`--include-incomplete`)." if include_incomplete else "left out."),
        "",
    ]
    if selection.simulated:
        lines += [
            f"> **Simulated data.** {len(selection.simulated)} of {len(selection.included)} "
            "analysed participants are simulated or partly simulated (column `provenance`); "
            "their prediction and teaching times come from the population's response-time "
            "model, not from measured human times.",
            "",
        ]
    return lines


def _sessions_section(selection: Selection, stats: StudyStats, tables, base: Path) -> list[str]:
    """Who was analysed, left out (and why) or declined, and the notes."""
    counts = stats.counts
    arms = study_arms(selection.included)
    per_condition = ", ".join(f"{condition_label(c, arms)} {counts.get(c, 0)}" for c in arms)
    lines = [
        "## Sessions",
        "",
        f"* analysed: **{len(selection.included)}** participants ({per_condition})",
        f"* left out: **{len(selection.excluded)}** (invalid, incomplete, aborted, "
        "duplicate, missing or unlisted; "
        "listed below)",
        f"* declined consent: **{len(selection.declined)}** "
        "(reported separately, no data analysed)",
        f"* every file with its status: [{TABLE_FILES['sessions']}]"
        f"({_rel(tables['sessions'][0], base)})",
        "",
    ]
    notes = selection.notes + stats.notes
    if notes:
        lines += ["**Notes**", ""] + [f"* {markdown_text(n)}" for n in notes] + [""]
    if selection.excluded:
        lines += ["### Left out", ""]
        lines += _table(
            ["file", "participant", "status", "reason"],
            [
                (i.file, i.participant or "-", i.status, i.reason)
                for i in sorted(selection.excluded, key=lambda i: i.file)
            ],
        )
        lines.append("")
    if selection.declined:
        lines += ["### Declined consent", ""]
        lines += _table(
            ["file", "participant", "condition"],
            [(i.file, i.participant, i.condition) for i in selection.declined],
        )
        lines.append("")
    return lines


def _outcome_section(selection: Selection) -> list[str]:
    """The teaching outcome per condition (`outcome_summary`), or nothing without participants."""
    outcome = outcome_summary(selection)
    if not outcome:
        return []
    lines = ["## Teaching outcome", "", performance_sentence(selection), ""]
    lines += _table(
        [
            "condition",
            "n",
            "reached threshold",
            "100% at the end",
            "100% after some set",
            "stopped at max sets",
            "continued voluntarily",
            "median demos to threshold",
            "median demos",
            "median final performance (%)",
        ],
        [
            (
                r["condition"],
                r["n"],
                r["reached_threshold"],
                r["reached_100"],
                r["ever_reached_100"],
                r["stopped_at_max_sets"],
                r["voluntary_continuation"],
                fmt(r["median_demos_to_threshold"], 1),
                fmt(r["median_demonstrations"], 1),
                fmt(r["median_final_performance"], 1),
            )
            for r in outcome
        ],
    )
    return lines + [""]


def _wilcoxon_section(stats: StudyStats, tables, base: Path) -> list[str]:
    """Initial vs final prediction accuracy within each condition (the paper's Table II)."""
    zero_methods = sorted({r["zero_method"] for r in stats.wilcoxon}) or ["wilcox"]
    lines = [
        "## Initial vs final prediction accuracy: Wilcoxon signed-rank",
        "",
        f"Within each condition (the paper's Table II). Zero differences: "
        f"`{', '.join(zero_methods)}` ({ZERO_WORDS.get(zero_methods[0], '')}; "
        f"`analyze --zero-method`). CSV: [{TABLE_FILES['wilcoxon']}]"
        f"({_rel(tables['wilcoxon'][0], base)}).",
        "",
        HOLM_NOTE.format(family=f"the {len(stats.wilcoxon)} Wilcoxon tests"),
        "",
        TABLE2_NOTE,
        "",
    ]
    lines += _table(
        [
            "metric",
            "p",
            "p (Holm)",
            "μ_I ± σ_I",
            "μ_F ± σ_F",
            "W",
            "W+",
            "r_rb",
            "n (non-zero)",
            "method",
            "note",
        ],
        [
            (
                r["label"],
                fmt_p(r["p"], r["stars"]),
                fmt_p(r["p_holm"]),
                f"{fmt(r['mean_initial'], 2)} ± {fmt(r['sd_initial'], 2)}",
                f"{fmt(r['mean_final'], 2)} ± {fmt(r['sd_final'], 2)}",
                fmt(r["W"], 1),
                fmt(r["W_plus"], 1),
                fmt(r["r_rb"]),
                f"{r['n_pairs']} ({r['n_nonzero']})",
                r["method"] or "-",
                r["note"],
            )
            for r in stats.wilcoxon
        ],
    )
    return lines + [""]


def _shapiro_cell(r: dict | None) -> str:
    """One Shapiro-Wilk result as 'W (p) normal', its note, or '-' when there is none."""
    if r is None:
        return "-"
    if r["note"]:
        return r["note"]
    return f"{r['W']:.3f} ({fmt_p(r['p'])}) {r['normal']}"


def _normality_section(stats: StudyStats, tables, base: Path) -> list[str]:
    """Shapiro-Wilk per metric, one column per condition (and pooled)."""
    lines = [
        "## Normality: Shapiro-Wilk",
        "",
        f"W (p) per condition; `no` = normality rejected at 0.05. CSV: [{TABLE_FILES['normality']}]"
        f"({_rel(tables['normality'][0], base)}).",
        "",
    ]
    by_metric: dict[str, dict] = {}
    for r in stats.normality:
        by_metric.setdefault(r["metric"], {"label": r["label"]})[r["condition"]] = r
    conditions = [c for c in (*CONDITIONS, "all") if any(c in v for v in by_metric.values())]
    lines += _table(
        ["metric"] + ["pooled" if c == "all" else condition_label(c) for c in conditions],
        [[v["label"]] + [_shapiro_cell(v.get(c)) for c in conditions] for v in by_metric.values()],
    )
    return lines + [""]


def _figures_section(figures: Sequence[tuple[str, str, list[Path]]], base: Path) -> list[str]:
    """Each figure shown (PNG) with links to its PNG and SVG files."""
    lines = ["## Figures", ""]
    for _name, caption, paths in figures:
        png = next(p for p in paths if p.suffix == ".png")
        svg = next(p for p in paths if p.suffix == ".svg")
        lines += [
            f"### {caption}",
            "",
            f"![{caption}]({_rel(png, base)})",
            "",
            f"[PNG]({_rel(png, base)}) · [SVG]({_rel(svg, base)})",
            "",
        ]
    return lines


def _tables_section(tables: dict[str, tuple[Path, int]], base: Path) -> list[str]:
    """A link to every CSV with what it holds and its row count, then the data dictionary."""
    lines = ["## Tables (CSV)", ""]
    for table, (table_path, count) in tables.items():
        if table == "data_dictionary":
            continue
        purpose = {**TABLE_PURPOSE, **DESIGN_PURPOSE}[table]
        lines.append(f"* [{table_path.name}]({_rel(table_path, base)}): {purpose} ({count} rows)")
    if "data_dictionary" in tables:
        dd = tables["data_dictionary"][0]
        lines.append(
            f"* [{dd.name}]({_rel(dd, base)}) and [data_dictionary.md]"
            f"({_rel(dd.with_suffix('.md'), base)}): every column of every table"
        )
    return lines
