"""The analysis of a study of its own conditions (`[conditions.NAME]`, not EF and NF): the
study statistics of `lfdtui.analysis.stats` per arm, plus the between-arm design of
`lfdtui.analysis.designs` (Kruskal-Wallis and pairwise Mann-Whitney U over the arms), and the
tables of both. A study of EF and NF is analysed by `stats.analyse` alone, as before.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from lfdtui.analysis import exports
from lfdtui.analysis.designs import (
    DESIGN_TABLE_FILES,
    DESIGN_TABLE_PURPOSE,
    between_arms,
    design_columns,
    write_design_tables,
)
from lfdtui.analysis.metrics import MetricSpec, Selection
from lfdtui.analysis.stats import StudyStats, analyse
from lfdtui.study.vocab import CONDITIONS

ARM_COLUMN = "condition"
"""The participants' column naming their arm."""
DESIGN_PREFIX = "design_"
"""The tables' name of a design table (``design_omnibus``: `DESIGN_TABLE_FILES`' omnibus)."""
DESIGN_FILES = {DESIGN_PREFIX + name: file for name, file in DESIGN_TABLE_FILES.items()}
DESIGN_PURPOSE = {DESIGN_PREFIX + name: text for name, text in DESIGN_TABLE_PURPOSE.items()}


def analyse_study(
    participants: Sequence[dict],
    specs: Sequence[MetricSpec],
    zero_method: str = "wilcox",
    conditions: Sequence[str] = CONDITIONS,
    labels: dict[str, str] | None = None,
) -> StudyStats:
    """`stats.analyse` over the study's `conditions` (in study order; `labels` name ->
    label); a study whose conditions are not EF and NF also gets `StudyStats.design`, the
    between-arm tests over its arms that have participants (when at least two do)."""
    result = analyse(
        participants, specs, zero_method=zero_method, conditions=conditions, labels=labels
    )
    if tuple(conditions) != CONDITIONS:
        present = tuple(c for c in conditions if result.counts.get(c))
        if len(present) >= 2:
            result.design = between_arms(participants, specs, arms=present, arm_column=ARM_COLUMN)
    return result


def write_tables(
    folder: Path, selection: Selection, stats: StudyStats, with_events: bool = True
) -> dict[str, tuple[Path, int]]:
    """`exports.write_tables`, then (a study with `stats.design`) the design tables, named
    ``design_omnibus`` and ``design_pairwise``, in the data dictionary too."""
    written = exports.write_tables(folder, selection, stats, with_events=with_events)
    if stats.design is None:
        return written
    written.pop("data_dictionary")  # rewritten below with the design tables
    columns = exports.table_columns(selection)
    design = design_columns(stats.design)
    for name, table in write_design_tables(folder, stats.design).items():
        written[DESIGN_PREFIX + name] = table
        columns[DESIGN_PREFIX + name] = design[name]
    written["data_dictionary"] = exports.write_data_dictionary(
        folder,
        columns,
        [t for t in written if t != "data_dictionary"],
        DESIGN_FILES,
        DESIGN_PURPOSE,
    )
    return written
