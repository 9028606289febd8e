"""Analysis of session logs: per-participant metrics, statistics, tidy exports, figures, report.

Pipeline (every step a function of the logs, nothing else)::

    load_sessions(paths)            -> metrics.LoadedSession per file (validated, classified)
    select_sessions(loaded, ...)    -> the participants analysed + every exclusion, with reasons
    stats.analyse(participants)     -> descriptives, Shapiro-Wilk, Mann-Whitney U, Wilcoxon
    exports.write_tables(...)       -> tidy CSVs + data dictionary
    figures.write_figures(...)      -> Fig. 5-9 style PNG + SVG
    report.write_report(...)        -> report.md linking all of them

`lfdtui analyze` (lfdtui/cli/analyze_cmd.py) runs it. This package never imports textual.
"""

from lfdtui.analysis.metrics import (
    LoadedSession,
    Selection,
    load_session,
    load_sessions,
    participant_metrics,
    select_sessions,
    summarise_log,
)

__all__ = [
    "LoadedSession",
    "Selection",
    "load_session",
    "load_sessions",
    "participant_metrics",
    "select_sessions",
    "summarise_log",
]
