"""The analysis of a within-participant study (`lfdtui.study.design`): each participant's
blocks paired by participant id, compared by `lfdtui.analysis.designs.within_arms` (Wilcoxon
signed-rank of the per-participant differences, Friedman for more than two conditions, the
order-effect check over the block positions).

A participant is paired only with every block of the design analysed; one who stopped after
block 1 (or whose later block is left out) is named in a note and left out of the paired
tests (their blocks stay in the per-participant tables).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from lfdtui.analysis.designs import DesignStats, design_columns, within_arms, write_design_tables
from lfdtui.analysis.metrics import MetricSpec
from lfdtui.safetext import markdown_text
from lfdtui.study.design import BLOCK_COLUMN
from lfdtui.study.vocab import CONDITIONS

PARTICIPANT, ARM = "participant", "condition"
"""The per-participant table's id and arm columns the blocks are paired by."""


@dataclass
class WithinStudy:
    """The paired tests of a within study and who they pair (`participants`: ids with every
    block analysed), with notes on those left out."""

    stats: DesignStats
    participants: list[str]
    notes: list[str] = field(default_factory=list)


def is_within(rows: Sequence[dict]) -> bool:
    """Whether per-participant rows are blocks of a within design (they name a block)."""
    return any(row.get(BLOCK_COLUMN) is not None for row in rows)


def within_study(
    rows: Sequence[dict],
    specs: Sequence[MetricSpec],
    zero_method: str = "wilcox",
    arms: Sequence[str] | None = None,
) -> WithinStudy:
    """The paired tests of the blocks in `rows` (one per participant and block, as
    `lfdtui.analysis.metrics` makes them), over those of `arms` the rows name, in that order
    (default: the conditions the rows name, in the vocabulary's order); no tests (a note says
    why) when fewer than two participants have every block."""
    named = {str(row[ARM]) for row in rows}
    chosen = (
        tuple(a for a in arms if a in named)
        if arms is not None
        else tuple([c for c in CONDITIONS if c in named] + sorted(named - set(CONDITIONS)))
    )
    by_id: dict[str, list[dict]] = {}
    for row in rows:
        by_id.setdefault(str(row[PARTICIPANT]), []).append(row)
    complete = {
        pid
        for pid, blocks in by_id.items()
        if sorted(str(b[ARM]) for b in blocks) == sorted(chosen)
    }
    notes = []
    if partial := sorted(set(by_id) - complete):
        notes.append(
            f"{len(partial)} participant(s) without every block analysed are left out "
            f"of the paired tests: {', '.join(partial)}"
        )
    if len(complete) < 2 or len(chosen) < 2:
        notes.append("fewer than 2 participants with every block: no paired tests")
        return WithinStudy(DesignStats(chosen, within=True), sorted(complete), notes)
    paired = [row for row in rows if str(row[PARTICIPANT]) in complete]
    stats = within_arms(
        paired,
        specs,
        arms=chosen,
        arm_column=ARM,
        participant_column=PARTICIPANT,
        block_column=BLOCK_COLUMN,
        zero_method=zero_method,
    )
    return WithinStudy(stats, sorted(complete), notes + stats.notes)


def write_within_tables(folder: Path, study: WithinStudy) -> dict[str, tuple[Path, int]]:
    """design_omnibus.csv, design_pairwise.csv and design_order.csv of the paired tests."""
    return write_design_tables(folder, study.stats)


def within_markdown(study: WithinStudy) -> str:
    """The report's section on the paired tests: one row per metric (omnibus test, n, p,
    Holm p, effect size) and the order-effect check."""
    arms = study.stats.arms
    lines = [
        "## Within participants: paired tests",
        "",
        f"{len(study.participants)} participant(s) with every block ({' and '.join(arms)}), "
        "paired by participant id. Tables: `design_omnibus.csv`, `design_pairwise.csv`, "
        "`design_order.csv`.",
        "",
    ]
    lines += [f"- {note}" for note in study.notes]
    if study.stats.omnibus:
        lines += [
            "",
            "| metric | test | n | statistic | p | p (Holm) | effect | order p |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        order = {row["metric"]: row for row in study.stats.order}
        for row in study.stats.omnibus:
            check = order.get(row["metric"], {})
            lines.append(
                f"| {markdown_text(str(row['label']))} | {row['test']} | {row['n']} | "
                f"{_num(row['statistic'])} | {_num(row['p'])} | "
                f"{_num(row.get('p_holm'))} | {row['effect_measure']} "
                f"{_num(row['effect_size'])} | {_num(check.get('p'))} |"
            )
    return "\n".join(lines) + "\n"


def _num(value) -> str:
    if isinstance(value, (int, float)) and not isinstance(value, bool) and value == value:
        return f"{value:.4g}"
    return ""


def design_table_columns(study: WithinStudy) -> dict[str, list[tuple[str, str, str, str]]]:
    """The design tables' columns for the data dictionary (`designs.design_columns`)."""
    return design_columns(study.stats)
