"""Tidy CSV exports (for R and pandas) and the data dictionary describing every column.

Format: UTF-8, comma separated, a header row, RFC 4180 quoting; a missing value is an empty
field (R ``read.csv(na.strings = "")``, pandas reads it as NaN); booleans are ``TRUE`` /
``FALSE``; times are seconds (``t_mono``, see the session log); performance is in percent.
Only the analysed participants appear in the participant-level tables; ``sessions.csv`` lists
every input file with its status and the reason it was left out, if it was.
"""

from __future__ import annotations

import csv
import functools
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from lfdtui.analysis.metrics import KINDS, PHASES, Selection
from lfdtui.analysis.stats import StudyStats
from lfdtui.safetext import csv_cell, markdown_text

TABLE_FILES = {
    "sessions": "sessions.csv",
    "participants": "participants.csv",
    "sets": "sets.csv",
    "predictions": "predictions.csv",
    "demonstrations": "demonstrations.csv",
    "events": "events.csv",
    "descriptives": "descriptives.csv",
    "normality": "normality.csv",
    "mann_whitney": "mann_whitney.csv",
    "wilcoxon": "wilcoxon.csv",
}
TABLE_PURPOSE = {
    "sessions": "one row per input file: its status and, when left out, why",
    "participants": "one row per analysed participant: every metric",
    "sets": "one row per demonstration set (learning result) per participant",
    "predictions": "one row per action or goal prediction",
    "demonstrations": "one row per demonstration attempt (practice included, flagged)",
    "events": "one row per logged event of the analysed participants",
    "descriptives": "descriptive statistics per metric and condition (and pooled)",
    "normality": "Shapiro-Wilk test per metric and condition (and pooled)",
    "mann_whitney": "Mann-Whitney U test EF vs NF per metric",
    "wilcoxon": "Wilcoxon signed-rank test, initial vs final prediction accuracy, per condition",
}

P, C = "participant", "condition"
PROVENANCE = (
    "provenance",
    "string",
    "",
    "human, simulated (header flag; schema 1: id sim-...), "
    "or partly simulated (finished by resume --teacher); "
    "simulated times come from a response-time model",
)
_ID = [
    (P, "string", "", "participant id (log header)"),
    (C, "string", "", "condition: ef (explanatory feedback) or nf (no feedback)"),
]

# (column, type, unit, description) per table; dynamic participant columns are added by
# `participant_columns`.
COLUMNS: dict[str, list[tuple[str, str, str, str]]] = {
    "sessions": [
        ("file", "string", "", "log file name (relative to the folder given, never absolute)"),
        *_ID,
        (
            "status",
            "string",
            "",
            "complete, incomplete (quit or cut off: resumable), aborted, "
            "declined (consent), invalid (failed validation), duplicate, "
            "missing (the ledger names it, the file is gone), unlisted "
            "(the ledger does not name it)",
        ),
        PROVENANCE,
        ("included", "bool", "", "whether the session is analysed"),
        ("reason", "string", "", "why it is left out, or what is partial about it"),
    ],
    "participants": [
        *_ID,
        ("status", "string", "", "complete, or incomplete/aborted with --include-incomplete"),
        (
            "end_how",
            "string",
            "",
            "how the session ended: completed, quit, aborted (empty: cut off)",
        ),
        PROVENANCE,
        (
            "teacher",
            "string",
            "",
            "the simulated teacher(s) that played it (header, resume records)",
        ),
        ("file", "string", "", "log file name"),
        ("study_name", "string", "", "study name (header)"),
        ("study_sha256", "string", "", "first 12 hex digits of the study configuration's SHA-256"),
        ("seed", "integer", "", "session seed"),
        ("started_utc", "string", "ISO-8601", "session start time, UTC"),
        ("lfdtui_version", "string", "", "lfdtui version that wrote the log"),
        ("sets", "integer", "sets", "demonstration sets learnt (learned records)"),
        (
            "n_demonstrations",
            "integer",
            "demos",
            "number of demonstrations: valid demonstrations the final robot learnt from (last set)",
        ),
        (
            "valid_demonstrations",
            "integer",
            "demos",
            "all valid study demonstrations logged (differs from "
            "n_demonstrations only in an unfinished set)",
        ),
        (
            "invalid_demonstrations",
            "integer",
            "demos",
            "study demonstrations that did not end in a goal",
        ),
        ("invalid_budget", "integer", "demos", "invalid: action budget spent"),
        ("invalid_abandoned", "integer", "demos", "invalid: restarted by the participant"),
        ("invalid_interrupted", "integer", "demos", "invalid: cut off by a quit/crash and resume"),
        ("practice_attempts", "integer", "demos", "practice demonstration attempts"),
        ("slips", "integer", "moves", "moves that slipped perpendicular in study demonstrations"),
        (
            "final_performance",
            "number",
            "%",
            "robot performance after the last set, by the "
            "study's definition (performance_definition)",
        ),
        (
            "final_goal_reach",
            "number",
            "%",
            "share of non-goal free states whose rollout reaches any goal",
        ),
        (
            "final_performance_t_u",
            "number",
            "%",
            "final performance, definition t_u: rollout ends in T_u",
        ),
        (
            "final_performance_any_goal",
            "number",
            "%",
            "final performance, definition any_goal: rollout ends in either goal",
        ),
        (
            "final_performance_rule_target",
            "number",
            "%",
            "final performance, definition rule_target: "
            "rollout ends in the goal the budget rule "
            "assigns to its start",
        ),
        (
            "performance_definition",
            "string",
            "",
            "the definition that drove the threshold and was shown (study protocol.performance)",
        ),
        ("max_performance", "number", "%", "highest performance over the sets"),
        ("unconverged_fits", "integer", "sets", "sets whose learner fit did not converge"),
        ("reached_100", "bool", "", "final performance is 100%"),
        ("teaching_efficiency", "number", "%/demo", "final_performance / n_demonstrations"),
        (
            "early_teaching_efficiency",
            "number",
            "%/demo",
            "performance after set 4 / its demonstrations (20); before 4 sets: at the last set",
        ),
        (
            "early_teaching_efficiency_20",
            "number",
            "%/demo",
            "performance after set min(4, sets) / (4 x demonstrations per set), always /20",
        ),
        (
            "early_set_used",
            "integer",
            "set",
            "set whose performance early_teaching_efficiency uses",
        ),
        ("early_truncated", "bool", "", "the participant stopped before 4 sets"),
        (
            "reached_threshold",
            "bool",
            "",
            "performance exceeded the study threshold (95%) in some set",
        ),
        ("sets_to_threshold", "integer", "sets", "first set above the threshold"),
        ("demos_to_threshold", "integer", "demos", "valid demonstrations at that set"),
        (
            "task_end",
            "string",
            "",
            "why the teaching task ended: threshold, max_sets (empty: it did not)",
        ),
        (
            "stopped_at_max_sets",
            "bool",
            "",
            "reached the maximum number of sets without the threshold",
        ),
        (
            "ended_at_max_sets",
            "bool",
            "",
            "taught the maximum number of sets (threshold reached or not)",
        ),
        ("voluntary_continuation", "bool", "", "chose to continue teaching after the task ended"),
        ("voluntary_sets", "integer", "sets", "sets given after the task first ended"),
        (
            "teaching_time_s",
            "number",
            "s",
            "from the first study demonstration step to the last learning",
        ),
    ],
    "sets": [
        *_ID,
        ("set", "integer", "", "demonstration set number, from 1"),
        ("demonstrations", "integer", "demos", "valid demonstrations learnt from so far"),
        (
            "performance",
            "number",
            "%",
            "robot performance after the set, by the study's definition "
            "(performance_definition; t_u in schema-1 logs)",
        ),
        ("goal_reach", "number", "%", "share of states whose rollout reaches any goal"),
        ("performance_t_u", "number", "%", "performance, definition t_u (rollout ends in T_u)"),
        ("performance_any_goal", "number", "%", "performance, definition any_goal"),
        ("performance_rule_target", "number", "%", "performance, definition rule_target"),
        ("threshold_reached", "bool", "", "performance above the study threshold"),
        ("task_ended", "bool", "", "the teaching task had ended at this set"),
        ("voluntary", "bool", "", "a set given voluntarily after the task ended"),
        ("learner", "string", "", "learner name"),
        ("iterations", "integer", "", "learner iterations"),
        (
            "converged",
            "bool",
            "",
            "the learner's optimiser converged (empty: schema-1 log or no optimiser)",
        ),
        ("gradient_norm", "number", "", "largest gradient component at the end of the fit"),
        ("t_mono", "number", "s", "time of the learned record"),
    ],
    "predictions": [
        *_ID,
        ("kind", "string", "", "action or goal prediction"),
        ("phase", "string", "", "initial (after set 1) or final (after the last set)"),
        ("index", "integer", "", "prediction number within the sub-task, from 1"),
        ("row", "integer", "", "row of the state asked about (0 = top)"),
        ("col", "integer", "", "column of the state asked about (0 = left)"),
        (
            "answer",
            "string",
            "",
            "the participant's answer (action name, or preferred/non_preferred/none)",
        ),
        ("correct_answer", "string", "", "the robot's learnt action / the rollout's outcome"),
        ("correct", "bool", "", "answer == correct_answer"),
        ("certainty", "integer", "1-7", "certainty rating"),
        ("t_open", "number", "s", "t_mono of the step record that first opened this prediction"),
        ("t_answer", "number", "s", "t_mono of the answer"),
        (
            "time_s",
            "number",
            "s",
            "time the prediction's window was open: t_answer - t_open, "
            "minus any quit-to-resume gap (windows close at a quit)",
        ),
    ],
    "demonstrations": [
        *_ID,
        (
            "attempt_number",
            "integer",
            "",
            "attempt number over the whole session (practice included)",
        ),
        ("practice", "bool", "", "a practice demonstration (practice map)"),
        ("set", "integer", "", "demonstration set (empty for practice)"),
        ("attempt", "integer", "", "attempt number within the practice or the study phase"),
        ("start_row", "integer", "", "start cell row"),
        ("start_col", "integer", "", "start cell column"),
        ("target", "string", "", "goal the budget rule asks for: preferred or non_preferred"),
        ("budget", "integer", "moves", "action budget"),
        (
            "distance_preferred",
            "integer",
            "moves",
            "shortest distance to the preferred goal (-1: none)",
        ),
        (
            "distance_non_preferred",
            "integer",
            "moves",
            "shortest distance to the non-preferred goal (-1: none)",
        ),
        ("moves", "integer", "moves", "moves made"),
        ("slips", "integer", "moves", "moves that slipped"),
        ("t_open", "number", "s", "t_mono of the step record that opened the attempt"),
        ("valid", "bool", "", "ended in a goal state (counts toward the set)"),
        (
            "reason",
            "string",
            "",
            "goal, budget (spent), abandoned (restarted), interrupted (resume)",
        ),
        ("goal", "string", "", "goal reached (preferred / non_preferred; empty if invalid)"),
        ("end_row", "integer", "", "last cell row"),
        ("end_col", "integer", "", "last cell column"),
        ("length", "integer", "moves", "actions in the demonstration"),
        ("t_end", "number", "s", "t_mono of the demo_end record"),
        ("duration_s", "number", "s", "t_end - t_open"),
        (
            "valid_index",
            "integer",
            "",
            "running count of valid study demonstrations (empty if not one)",
        ),
    ],
    "events": [
        *_ID,
        ("seq", "integer", "", "event number in the log, from 1"),
        ("type", "string", "", "record type (step, move, demo_end, learned, predict_action, ...)"),
        (
            "t_mono",
            "number",
            "s",
            "seconds since the session started (pauses between quit and resume excluded)",
        ),
        ("t_utc", "string", "ISO-8601", "wall-clock time, UTC"),
        ("name", "string", "", "step name (step records) or the step continued (continue records)"),
        ("phase", "string", "", "prediction phase, where the record has one"),
        ("index", "integer", "", "prediction index, where the record has one"),
        ("set", "integer", "", "demonstration set, where the record has one"),
        (
            "detail",
            "json",
            "",
            "the record's other fields as JSON, without the bulky ones "
            "(policy, outcome, reward, explanations, trajectories, states, actions: see the log)",
        ),
    ],
    "descriptives": [
        ("metric", "string", "", "participants.csv column"),
        ("label", "string", "", "metric name as in the tables and figures"),
        ("group", "string", "", "performance, accuracy, certainty, time, perception or extra"),
        ("condition", "string", "", "ef, nf, or all (pooled)"),
        ("n", "integer", "", "participants with a value"),
        ("mean", "number", "", "mean"),
        ("sd", "number", "", "standard deviation (ddof 1)"),
        ("median", "number", "", "median"),
        ("q1", "number", "", "25th percentile (linear interpolation)"),
        ("q3", "number", "", "75th percentile"),
        ("iqr", "number", "", "q3 - q1"),
        ("min", "number", "", "minimum"),
        ("max", "number", "", "maximum"),
    ],
    "normality": [
        ("metric", "string", "", "participants.csv column"),
        ("label", "string", "", "metric name"),
        ("condition", "string", "", "ef, nf, or all (pooled)"),
        ("n", "integer", "", "values tested"),
        ("W", "number", "", "Shapiro-Wilk statistic"),
        ("p", "number", "", "p-value"),
        ("normal", "string", "", "yes if p >= 0.05 (normality not rejected), no otherwise"),
        ("note", "string", "", "why no test was run"),
    ],
    "mann_whitney": [
        ("metric", "string", "", "participants.csv column"),
        ("label", "string", "", "metric name"),
        ("group", "string", "", "metric group (figure)"),
        ("unit", "string", "", "unit of the metric"),
        ("n_ef", "integer", "", "EF participants with a value"),
        ("n_nf", "integer", "", "NF participants with a value"),
        ("median_ef", "number", "", "EF median"),
        ("iqr_ef", "number", "", "EF interquartile range"),
        ("mean_ef", "number", "", "EF mean"),
        ("sd_ef", "number", "", "EF standard deviation"),
        ("median_nf", "number", "", "NF median"),
        ("iqr_nf", "number", "", "NF interquartile range"),
        ("mean_nf", "number", "", "NF mean"),
        ("sd_nf", "number", "", "NF standard deviation"),
        ("U_ef", "number", "", "Mann-Whitney U of EF (pairs with EF higher, ties 1/2)"),
        ("U_nf", "number", "", "n_ef * n_nf - U_ef"),
        (
            "z",
            "number",
            "",
            "normal-approximation Z (tie-corrected, no continuity correction); + = EF higher",
        ),
        ("p", "number", "", "two-sided p-value"),
        ("stars", "string", "", "*** p<0.001, ** p<0.01, * p<0.05, ns"),
        (
            "p_holm",
            "number",
            "",
            "Holm-adjusted p over the distinct Mann-Whitney tests of the "
            "analysis (an alias row: the p_holm of the metric it repeats)",
        ),
        ("r_rb", "number", "", "rank-biserial correlation 2U_ef/(n_ef n_nf) - 1; + = EF higher"),
        ("r_z", "number", "", "effect size r = Z / sqrt(n_ef + n_nf)"),
        ("method", "string", "", "exact or asymptotic p-value"),
        ("note", "string", "", "why no test was run"),
        (
            "alias_of",
            "string",
            "",
            "the metric whose test this row repeats (same U and p; not "
            "counted in Holm); empty for a distinct test",
        ),
    ],
    "wilcoxon": [
        ("condition", "string", "", "ef or nf"),
        ("metric", "string", "", "action_accuracy or goal_accuracy (initial vs final)"),
        ("label", "string", "", "row label as in the paper's table"),
        ("n_pairs", "integer", "", "participants with both an initial and a final value"),
        ("n_nonzero", "integer", "", "pairs with a non-zero difference (the test uses these)"),
        ("mean_initial", "number", "", "mean initial accuracy (0-5)"),
        ("sd_initial", "number", "", "sd of initial accuracy"),
        ("median_initial", "number", "", "median initial accuracy"),
        ("mean_final", "number", "", "mean final accuracy (0-5)"),
        ("sd_final", "number", "", "sd of final accuracy"),
        ("median_final", "number", "", "median final accuracy"),
        ("W", "number", "", "Wilcoxon statistic min(W+, W-)"),
        ("W_plus", "number", "", "rank sum of the pairs with final > initial"),
        ("W_minus", "number", "", "rank sum of the pairs with final < initial"),
        ("z", "number", "", "normal-approximation Z (asymptotic method only)"),
        ("p", "number", "", "two-sided p-value"),
        ("stars", "string", "", "*** p<0.001, ** p<0.01, * p<0.05, ns"),
        ("r_rb", "number", "", "matched-pairs rank-biserial (W+ - W-)/(W+ + W-); + = final higher"),
        ("method", "string", "", "exact, exact permutation (ties/zeros, n<=13) or asymptotic"),
        (
            "zero_method",
            "string",
            "",
            "zero differences: wilcox (dropped) or pratt (ranked, then left out)",
        ),
        ("p_holm", "number", "", "Holm-adjusted p over all Wilcoxon tests of the analysis"),
        ("note", "string", "", "why no test was run"),
    ],
}


def _prediction_columns() -> list[tuple[str, str, str, str]]:
    out = []
    for kind in KINDS:
        for phase in PHASES:
            pre = f"{kind}_{phase}"
            out += [
                (f"{pre}_n", "integer", "", f"{phase} {kind} predictions answered"),
                (
                    f"{pre}_accuracy",
                    "integer",
                    "0-5",
                    f"correct {phase} {kind} predictions (empty if the sub-task is unfinished)",
                ),
                (
                    f"{pre}_certainty",
                    "number",
                    "1-7",
                    f"mean certainty of the {phase} {kind} predictions",
                ),
                (
                    f"{pre}_time_s",
                    "number",
                    "s",
                    f"summed time of the {phase} {kind} predictions "
                    "(each from its step record to its answer)",
                ),
            ]
        out.append((f"{kind}_time_s", "number", "s", f"{kind} prediction time: initial + final"))
    return out


BLOCK_COLUMNS: list[tuple[str, str, str, str]] = [
    (
        "block",
        "integer",
        "",
        "within designs only: the block's position in the participant's "
        "order (1 = first); each block is a row of its own",
    ),
    (
        "block_order",
        "string",
        "",
        "within designs only: the participant's order of conditions, block by block (ef>nf)",
    ),
]
"""participants.csv's columns of a within design's block (after participant and condition)."""


def participant_columns(selection: Selection) -> list[tuple[str, str, str, str]]:
    """participants.csv's columns: the fixed ones, the demographic and survey items of the
    analysed studies (described from their texts), the prediction metrics, the session counts."""
    fixed = list(COLUMNS["participants"])
    demographic: list[tuple[str, str, str, str]] = []
    survey: list[tuple[str, str, str, str]] = []
    seen: set[str] = set()
    for item in selection.included:
        for entry in item.demographic_items:
            key = f"demographic_{entry['id']}"
            if key not in seen:
                seen.add(key)
                demographic.append(
                    (
                        key,
                        "integer",
                        "1-7",
                        f"demographic rating (1 = {entry.get('low', '')}, "
                        f"7 = {entry.get('high', '')}): {entry.get('text', '')}",
                    )
                )
        for key in item.usable_summary.metrics:
            if key.startswith("demographic_") and key not in seen:
                seen.add(key)
                demographic.append(
                    (key, "integer", "1-7", f"demographic rating '{key[12:]}' (1-7)")
                )
        for entry in item.survey_items:
            key = entry["id"]
            if key in seen:
                continue
            seen.add(key)
            label = f" ({entry['label']})" if entry.get("label") else ""
            survey.append(
                (
                    key,
                    "integer",
                    "1-7",
                    f"survey item{label}, raw answer (1 = {entry.get('low', '')}, "
                    f"7 = {entry.get('high', '')}): {entry.get('text', '')}"
                    + (" [reverse scale]" if entry["reverse"] else ""),
                )
            )
            if entry["reverse"]:
                survey.append(
                    (
                        f"{key}_reversed",
                        "integer",
                        "1-7",
                        f"8 - {key}: the reverse-scale item turned so that "
                        "higher = more favourable",
                    )
                )
    tail = [
        (
            "perception_mean",
            "number",
            "1-7",
            "mean of the survey items with reverse items "
            "reversed (8 - x): higher = more favourable",
        ),
        ("feedback", "string", "", "optional free-text feedback"),
        ("resumes", "integer", "", "times the session was resumed"),
        ("quits", "integer", "", "times the participant quit (and came back, if resumed)"),
        ("events", "integer", "", "events in the log"),
        ("duration_s", "number", "s", "t_mono of the last event (session length without pauses)"),
    ]
    columns = fixed[:12] + demographic + fixed[12:] + _prediction_columns() + survey + tail
    if any(item.block is not None for item in selection.included):  # a within design
        columns[2:2] = BLOCK_COLUMNS
    known = {c[0] for c in columns}
    for item in selection.included:  # never drop a metric: an undocumented one is flagged
        for key in item.usable_summary.metrics:
            if key not in known:
                known.add(key)
                columns.append((key, "", "", UNDOCUMENTED))
    return columns


UNDOCUMENTED = "(undocumented)"


def _fmt(value: Any) -> str:
    if value is None:
        return ""
    if type(value) is str:
        return _text_cell(value)
    if isinstance(value, bool):
        return "TRUE" if value else "FALSE"
    if isinstance(value, float):
        if math.isnan(value) or math.isinf(value):
            return ""
        if value == int(value) and abs(value) < 1e15:
            return str(int(value)) if abs(value) >= 1 or value == 0 else f"{value:.10g}"
        return f"{value:.10g}"
    if isinstance(value, (int, float)):
        return str(value)
    return csv_cell(value)  # text from a log: no formulas, no control characters


_text_cell = functools.lru_cache(maxsize=1 << 16)(csv_cell)
"""`csv_cell` of a string, remembered: ids, conditions and event types repeat in every row."""


def write_csv(path: Path, rows: Iterable[dict], columns: Sequence[str]) -> int:
    """Write `rows` (dicts; missing keys are empty) with exactly `columns`; returns the row count.
    The header row's names are `csv_cell`s too: a survey item's id comes from a log."""
    count = 0
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow([_text_cell(c) for c in columns])
        for row in rows:
            writer.writerow([_fmt(row.get(c)) for c in columns])
            count += 1
    return count


def _sessions_rows(selection: Selection) -> list[dict]:
    rows = []
    included = {id(i) for i in selection.included}
    for item in sorted(selection.all, key=lambda i: i.file):
        rows.append(
            {
                "file": item.file,
                P: item.participant,
                C: item.condition,
                "status": item.status,
                "provenance": item.provenance,
                "included": id(item) in included,
                "reason": item.reason,
            }
        )
    return rows


def table_columns(selection: Selection) -> dict[str, list[tuple[str, str, str, str]]]:
    """Every table's columns with (type, unit, description): the data dictionary."""
    out = dict(COLUMNS)
    out["participants"] = participant_columns(selection)
    return out


def write_tables(
    folder: Path, selection: Selection, stats: StudyStats, with_events: bool = True
) -> dict[str, tuple[Path, int]]:
    """Write every table and the data dictionary into `folder`; returns {table: (path, rows)}."""
    folder.mkdir(parents=True, exist_ok=True)
    columns = table_columns(selection)
    people = [i.usable_summary for i in selection.included]
    rows: dict[str, Iterable[dict]] = {
        "sessions": _sessions_rows(selection),
        "participants": [s.metrics for s in people],
        "sets": [r for s in people for r in s.sets],
        "predictions": [r for s in people for r in s.predictions],
        "demonstrations": [r for s in people for r in s.demonstrations],
        "descriptives": stats.descriptives,
        "normality": stats.normality,
        "mann_whitney": stats.mann_whitney,
        "wilcoxon": stats.wilcoxon,
    }
    if with_events:
        rows["events"] = (r for s in people for r in s.events)
    written: dict[str, tuple[Path, int]] = {}
    for table, table_rows in rows.items():
        path = folder / TABLE_FILES[table]
        written[table] = (path, write_csv(path, table_rows, [c[0] for c in columns[table]]))
    written["data_dictionary"] = write_data_dictionary(
        folder, columns, [t for t in TABLE_FILES if t in rows]
    )
    return written


def write_data_dictionary(
    folder: Path,
    columns: dict[str, list[tuple[str, str, str, str]]],
    tables: Sequence[str],
    files: dict[str, str] | None = None,
    purposes: dict[str, str] | None = None,
) -> tuple[Path, int]:
    """data_dictionary.csv (table, file, column, type, unit, description) and a Markdown twin
    whose every cell is `markdown_text` (a survey label from a log is no HTML, link or cell break);
    `files` and `purposes` name tables beyond `TABLE_FILES` (e.g. the design tables)."""
    files = {**TABLE_FILES, **(files or {})}
    purposes = {**TABLE_PURPOSE, **(purposes or {})}
    entries = [
        {
            "table": t,
            "file": files[t],
            "column": name,
            "type": kind,
            "unit": unit,
            "description": text,
        }
        for t in tables
        for name, kind, unit, text in columns[t]
    ]
    path = folder / "data_dictionary.csv"
    count = write_csv(path, entries, ["table", "file", "column", "type", "unit", "description"])
    lines = [
        "# Data dictionary",
        "",
        "Every column of every table written by `lfdtui analyze`. A missing value is an empty "
        "field; booleans are TRUE/FALSE; times in seconds; performance in percent.",
        "",
    ]
    for t in tables:
        purpose = purposes[t]
        lines += [
            f"## {files[t]}",
            "",
            purpose[0].upper() + purpose[1:] + ".",
            "",
            "| column | type | unit | description |",
            "| --- | --- | --- | --- |",
        ]
        lines += [
            f"| `{markdown_text(n)}` | {markdown_text(k)} | {markdown_text(u)} | "
            f"{markdown_text(d)} |"
            for n, k, u, d in columns[t]
        ]
        lines.append("")
    (folder / "data_dictionary.md").write_text("\n".join(lines), encoding="utf-8")
    return path, count
