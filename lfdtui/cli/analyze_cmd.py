"""`lfdtui analyze`: session logs -> metrics, the paper's statistics, tidy CSVs, figures, report."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich import box
from rich.console import Console
from rich.table import Table

from lfdtui.cli.common import check_jobs, flag
from lfdtui.cli.session_cmd import AllowOldLogs
from lfdtui.errors import LfdError
from lfdtui.safetext import plain, rich_text
from lfdtui.study.vocab import CONDITIONS, Condition, condition_label

if TYPE_CHECKING:
    from lfdtui.analysis.drawing import Drawn

AUTO_PARALLEL_FROM = 200
"""With --jobs 0 (automatic), logs are read in parallel from this many files on."""


def _cpus() -> int:
    return (
        len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    )


def _auto_jobs(n_files: int) -> int:
    return min(_cpus(), 8) if n_files >= AUTO_PARALLEL_FROM else 1


Inputs = Annotated[
    list[Path],
    typer.Argument(
        metavar="DIR|FILES...",
        help="Session folders (searched recursively for *.jsonl) and/or log files.",
    ),
]
OutOption = Annotated[
    Path, typer.Option("--out", help="Folder for report.md, tables/ and figures/.")
]
IncludeIncomplete = Annotated[
    bool,
    flag(
        "--include-incomplete",
        "Also analyse incomplete (quit, cut off) and "
        "aborted sessions, with the data up to where they stopped.",
    ),
]
IncludeSimulated = Annotated[
    bool,
    flag(
        "--include-simulated",
        "Also analyse simulated and partly simulated "
        "sessions (a teacher played them, or finished them with resume "
        "--teacher) next to human ones; by default they are left out when there "
        "are human sessions.",
    ),
]
JobsOption = Annotated[
    int,
    typer.Option(
        "--jobs",
        min=0,
        help=f"Processes reading the logs (0 = automatic: parallel from "
        f"{AUTO_PARALLEL_FROM} logs on) and drawing the figures (0 = one per CPU).",
    ),
]
FiguresOption = Annotated[bool, flag("--figures/--no-figures", "Draw the figures (PNG and SVG).")]
EventsOption = Annotated[
    bool, flag("--events/--no-events", "Write events.csv (one row per event).")
]
ZeroMethodOption = Annotated[
    str,
    typer.Option(
        "--zero-method",
        metavar="wilcox|pratt",
        help="Zero differences in the Wilcoxon test: dropped before ranking (wilcox, scipy's "
        "default) or ranked and left out of the sums (pratt). Named in the report.",
    ),
]
ComparePaper = Annotated[
    bool,
    flag(
        "--compare-paper",
        "Add the paper's reported figures (Table II, the counts in "
        "its Results) beside this study's, to the report and tables/compare_paper.csv.",
    ),
]
IncludeUnverified = Annotated[
    bool,
    flag(
        "--include-unverified",
        "Also analyse logs that fail a check (hash "
        "chain, ranges, hashes), marked [unverified] in every table.",
    ),
]
VerifyOption = Annotated[
    bool,
    flag(
        "--verify",
        "Also replay every log through the engine (in parallel) and leave "
        "out any that differs: for a final analysis.",
    ),
]
StrictOption = Annotated[
    bool,
    flag(
        "--strict",
        "Exit 1 when any log is invalid, missing (the ledger names it) "
        "or not named by the ledger (the analysis is still written); so does "
        "--verify. Without either the exit status is 1 only when an input is "
        "missing or no participant could be analysed, and 2 when no log is found "
        "at all.",
    ),
]
IncludeUnlisted = Annotated[
    bool,
    flag(
        "--include-unlisted",
        "Also analyse logs that the ledger beside them "
        "does not name (by default they are listed and left out).",
    ),
]


def analyze(
    inputs: Inputs,
    out: OutOption = Path("analysis"),
    include_incomplete: IncludeIncomplete = False,
    include_simulated: IncludeSimulated = False,
    jobs: JobsOption = 0,
    figures: FiguresOption = True,
    events: EventsOption = True,
    zero_method: ZeroMethodOption = "wilcox",
    compare_paper: ComparePaper = False,
    include_unverified: IncludeUnverified = False,
    verify: VerifyOption = False,
    strict: StrictOption = False,
    include_unlisted: IncludeUnlisted = False,
    allow_old: AllowOldLogs = False,
) -> None:
    """Analyse session logs like the paper: per-participant metrics, Shapiro-Wilk, Mann-Whitney U
    (EF vs NF) and Wilcoxon signed-rank (initial vs final accuracy), tidy CSVs with a data
    dictionary, Figs. 5-9 style figures and one Markdown report linking them all.

    Every log is verified as by `lfdtui log check` (schema, sequence, clock, protocol order,
    hash chain and ledger, header and value ranges), and every folder's logs against its
    ledger (a log it names that is gone is reported; one it does not name is left out unless
    --include-unlisted); a log that fails, or is incomplete,
    is reported with its reason and left out (failed ones can be kept, marked, with
    --include-unverified) (incomplete ones can be included with
    --include-incomplete); sessions that declined consent are listed separately. With only one
    condition, or too few participants, the tables give descriptive statistics and a note.

    Example: lfdtui analyze pilot/ --out pilot-analysis
    """
    from lfdtui.analysis import stats
    from lfdtui.analysis.arms import analyse_study
    from lfdtui.analysis.drawing import FigureDrawer
    from lfdtui.analysis.metrics import (
        INVALID,
        MISSING,
        UNLISTED,
        find_logs,
        ledger_inventory,
        load_sessions,
        metric_specs,
        select_sessions,
        simulated_time_labels,
        study_arms,
    )
    from lfdtui.store.folder_trust import trust_notes

    if zero_method not in stats.ZERO_METHODS:
        raise typer.BadParameter(
            f"{zero_method!r}: use one of {', '.join(stats.ZERO_METHODS)}",
            param_hint="--zero-method",
        )
    check_jobs(jobs)
    with FigureDrawer((jobs or _cpus()) if figures else 1) as drawer:
        console = Console()
        started = time.perf_counter()
        paths, missing = find_logs(inputs)
        paths, left_out, ledger_notes = ledger_inventory(paths, inputs, include_unlisted)
        if not paths:
            for item in left_out:  # a folder whose every log was deleted: name them
                console.print(f"[red]problem:[/] {rich_text(item.reason)}", highlight=False)
            raise LfdError(
                "no such file or folder"
                if len(missing) == len(inputs)
                else "no session logs (*.jsonl) found",
                where=" ".join(str(i) for i in inputs),
                hint="give a sessions folder or log files",
            )
        for message in missing:  # the others are analysed
            typer.echo(f"warning: {plain(message)}", err=True)
        workers = jobs or (_auto_jobs(len(paths)) if not verify else _auto_jobs(AUTO_PARALLEL_FROM))
        loaded = load_sessions(
            paths,
            jobs=workers,
            with_events=events,
            include_unverified=include_unverified,
            replay=verify,
            allow_old=allow_old,
        )
        read_seconds = time.perf_counter() - started
        selection = select_sessions(loaded + left_out, include_incomplete, include_simulated)
        selection.notes[:0] = [
            *ledger_notes,
            *dict.fromkeys(n for p in paths for n in trust_notes(p)),
        ]
        survey_items = selection.included[0].survey_items if selection.included else None
        specs = metric_specs(survey_items) if survey_items else metric_specs()
        if selection.simulated:
            specs = simulated_time_labels(specs)
        participants = [i.usable_summary.metrics for i in selection.included]
        arms = study_arms(selection.included)  # EF and NF, or the study file's conditions
        results = analyse_study(
            participants, specs, zero_method=zero_method, conditions=tuple(arms), labels=arms
        )
        paired = _within(participants, specs, zero_method, tuple(arms))
        if paired is not None:
            results.design = None  # the design's tests are the paired ones, not between arms
            selection.notes.append(
                "within-participant study: each block is a row of participants.csv, and the "
                "between-condition Mann-Whitney tests treat the blocks as independent; the "
                "design's "
                "tests are the paired ones (design_omnibus.csv, design_pairwise.csv, "
                "design_order.csv; the last section of this report)"
            )

        try:
            report_path, tables, drawn = _write_outputs(
                out,
                selection,
                results,
                specs,
                events,
                drawer if figures else None,
                compare_paper,
                include_incomplete,
                len(paths),
                meanwhile=lambda: _print_summary(
                    console, selection, results, len(paths), workers, read_seconds, arms
                ),
            )
            if paired is not None:
                tables.update(_write_within(out, report_path, paired, console))
        except OSError as exc:  # a full or read-only disk, a file where a folder should be
            raise LfdError(
                f"cannot write the analysis ({exc.strerror or exc}); the logs are unchanged",
                where=str(exc.filename or out),
                hint="give --out a folder you can write, with free disk space",
            ) from None
        console.print(
            f"wrote {rich_text(report_path)}, {len(tables)} tables in "
            f"{rich_text(out / 'tables')}"
            + (
                f", {len(drawn)} figures (PNG + SVG) in {rich_text(out / 'figures')}"
                if drawn
                else ""
            ),
            highlight=False,
        )
        console.print(f"done in {time.perf_counter() - started:.1f} s", style="dim")
        if not selection.included:
            console.print(
                "[red]no participant could be analysed[/] (see the reasons above)", highlight=False
            )
        invalid = any(i.status in (INVALID, MISSING, UNLISTED) for i in selection.excluded)
        if missing or not selection.included or ((strict or verify) and invalid):
            raise typer.Exit(1)


def _write_outputs(
    out: Path,
    selection,
    results,
    specs,
    events: bool,
    drawer,
    compare_paper: bool,
    include_incomplete: bool,
    n_files: int,
    meanwhile: Callable[[], None],
):
    """Write the tables, figures (by `drawer`; None: none) and report into `out`, and call
    `meanwhile` while the figures are drawn; (report path, tables, figures drawn)."""
    from lfdtui.analysis import arms, exports, report

    out.mkdir(parents=True, exist_ok=True)
    drawing = (
        drawer.draw(out / "figures", selection, results, specs, _threshold(selection))
        if drawer is not None and selection.included
        else list
    )
    tables = arms.write_tables(out / "tables", selection, results, with_events=events)
    paper_rows = None
    if compare_paper:
        from lfdtui.analysis.paper import comparison_rows

        paper_rows = comparison_rows(selection, results)
        exports.write_csv(
            out / "tables" / "compare_paper.csv",
            paper_rows,
            ["key", "label", "paper", "this_study", "source"],
        )
    meanwhile()
    drawn: Drawn = drawing()
    report_path = report.write_report(
        out / "report.md",
        selection,
        results,
        tables,
        drawn,
        include_incomplete,
        n_files,
        paper_rows,
    )
    return report_path, tables, drawn


def _within(participants: list[dict], specs, zero_method: str, arms: tuple[str, ...]):
    """The paired tests of a within study's blocks over its `arms` in study order
    (`lfdtui.analysis.within`), None for a between study."""
    from lfdtui.analysis.within import is_within, within_study

    if not is_within(participants):
        return None
    return within_study(participants, specs, zero_method, arms)


def _write_within(out: Path, report_path: Path, paired, console: Console) -> dict:
    """The paired tests' tables in OUT/tables, their section at the end of the report, and
    one line per metric on the console (omnibus p and the order check's p)."""
    from lfdtui.analysis.report import fmt_p
    from lfdtui.analysis.within import within_markdown, write_within_tables

    written = write_within_tables(out / "tables", paired) if paired.stats.omnibus else {}
    with open(report_path, "a", encoding="utf-8") as handle:
        handle.write("\n" + within_markdown(paired))
    console.print(
        f"[bold]within participants[/]: {len(paired.participants)} paired "
        f"({' vs '.join(paired.stats.arms)})",
        highlight=False,
    )
    for note in paired.notes:
        console.print(f"  note: {rich_text(note)}", highlight=False)
    order = {row["metric"]: row for row in paired.stats.order}
    for row in paired.stats.omnibus:
        console.print(
            f"  {rich_text(row['label'])}: {row['test']} p {fmt_p(row['p'])}, "
            f"order p {fmt_p(order.get(row['metric'], {}).get('p'))}",
            highlight=False,
        )
    return {f"design_{name}": entry for name, entry in written.items()}


def _threshold(selection) -> float | None:
    """The performance threshold (%) of the analysed study, for Fig. 5 (None if they differ)."""
    values = {i.threshold_pct for i in selection.included if i.threshold_pct is not None}
    return values.pop() if len(values) == 1 else None


def _print_summary(
    console: Console,
    selection,
    results,
    n_files: int,
    workers: int,
    seconds: float,
    arms: dict[str, str] | None = None,
) -> None:
    from lfdtui.analysis.report import fmt, fmt_p, outcome_summary

    counts = results.counts
    per_arm = (
        f"EF {counts.get(Condition.EF, 0)}, NF {counts.get(Condition.NF, 0)}"
        if results.design is None and not (arms and tuple(arms) != CONDITIONS)
        else ", ".join(
            f"{rich_text(condition_label(a, arms))} {counts.get(a, 0)}" for a in (arms or counts)
        )
    )
    console.print(
        f"[bold]{n_files}[/] log file(s) read in {seconds:.1f} s"
        + (f" ({workers} processes)" if workers > 1 else "")
        + f": [bold]{len(selection.included)}[/] analysed ({per_arm}), "
        f"{len(selection.excluded)} left out, "
        f"{len(selection.declined)} declined consent",
        highlight=False,
    )
    if selection.excluded:
        table = Table(title="Left out", box=box.SIMPLE_HEAD, title_justify="left")
        for col in ("file", "status", "reason"):
            table.add_column(col, overflow="fold")
        for item in sorted(selection.excluded, key=lambda i: i.file):
            table.add_row(rich_text(item.file), item.status, rich_text(item.reason))
        console.print(table)
    if selection.declined:
        console.print(
            "declined consent (not analysed): "
            + ", ".join(rich_text(f"{i.participant} ({i.file})") for i in selection.declined),
            highlight=False,
        )
    for note in selection.notes + results.notes:
        console.print(f"[yellow]note:[/] {rich_text(note)}", highlight=False)
    outcome = outcome_summary(selection)
    if outcome:
        table = Table(title="Teaching outcome", box=box.SIMPLE_HEAD, title_justify="left")
        for col in (
            "condition",
            "n",
            "reached threshold",
            "reached 100%",
            "stopped at max sets",
            "continued",
            "median demos to threshold",
        ):
            table.add_column(col, justify="right")
        for r in outcome:
            table.add_row(
                r["condition"],
                str(r["n"]),
                str(r["reached_threshold"]),
                str(r["reached_100"]),
                str(r["stopped_at_max_sets"]),
                str(r["voluntary_continuation"]),
                fmt(r["median_demos_to_threshold"], 1),
            )
        console.print(table)
    if not selection.included:
        return
    if results.design is not None:  # the study's own arms
        _print_design(console, results.design, arms or {})
    elif all(r["p"] != r["p"] for r in results.mann_whitney):  # no between-condition test ran
        _print_descriptives(console, results)
    else:
        _print_mann_whitney(console, results)
    table = Table(
        title="Initial vs final prediction accuracy: Wilcoxon signed-rank (two-sided)",
        box=box.SIMPLE_HEAD,
        title_justify="left",
        pad_edge=False,
    )
    table.add_column("metric", min_width=15)
    for col in ("p", "μI ± σI", "μF ± σF", "W", "r", "n"):
        table.add_column(col, justify="right", no_wrap=True)
    for r in results.wilcoxon:
        table.add_row(
            rich_text(r["label"]),
            fmt_p(r["p"], r["stars"]) if not r["note"] else _short_note(r["note"]),
            f"{fmt(r['mean_initial'], 2)} ± {fmt(r['sd_initial'], 2)}",
            f"{fmt(r['mean_final'], 2)} ± {fmt(r['sd_final'], 2)}",
            _short(r["W"]),
            _short(r["r_rb"]),
            str(r["n_pairs"]),
        )
    console.print(table)
    console.print(
        "Full tables with means, sd, Z and r = Z/sqrt(N): mann_whitney.csv, wilcoxon.csv, "
        "descriptives.csv (and report.md).",
        style="dim",
        highlight=False,
    )
    rejected = sorted({r["label"] for r in results.normality if r["normal"] == "no"})
    tested = sorted({r["label"] for r in results.normality if r["normal"]})
    by_group = {r["condition"] for r in results.normality if r["normal"] == "no"}
    if tested:
        groups = ", ".join(
            "pooled" if c == "all" else rich_text(condition_label(c, arms))
            for c in sorted(by_group)
        )
        console.print(
            f"Shapiro-Wilk: normality rejected (p < 0.05) for {len(rejected)} of "
            f"{len(tested)} metrics in at least one group"
            f"{f' ({groups})' if groups else ''}; per group: normality.csv.",
            highlight=False,
        )


def _print_mann_whitney(console: Console, results) -> None:
    from lfdtui.analysis.report import fmt_p

    rows: list[tuple[str, str, str, str, str, str, bool]] = []
    for r in results.mann_whitney:
        p_text = fmt_p(r["p"], r["stars"]) if not r["note"] else _short_note(r["note"])
        rows.append(
            (
                rich_text(r["label"]),
                f"{_short(r['median_ef'])} [{_short(r['iqr_ef'])}]",
                f"{_short(r['median_nf'])} [{_short(r['iqr_nf'])}]",
                _short(r["U_ef"]),
                p_text,
                _short(r["r_rb"]),
                r["stars"] not in ("", "ns"),
            )
        )
    # The title fits 80 columns; U, p and r are never cut (the metric names wrap instead).
    table = Table(
        title="EF vs NF: Mann-Whitney U, two-sided (r rank-biserial, > 0: EF higher)",
        box=box.SIMPLE_HEAD,
        title_justify="left",
        pad_edge=False,
    )
    table.add_column("metric", min_width=16, ratio=1)
    for col in ("EF median [IQR]", "NF median [IQR]"):
        table.add_column(col, justify="right")
    for index, col in ((3, "U"), (4, "p"), (5, "r")):
        table.add_column(
            col,
            justify="right",
            no_wrap=True,
            min_width=max([len(col)] + [len(str(row[index])) for row in rows]),
        )
    for *cells, significant in rows:
        cells[4] = f"[bold]{cells[4]}[/]" if significant else cells[4]
        table.add_row(*cells)
    console.print(table)


def _print_design(console: Console, design, labels: dict[str, str]) -> None:
    """The Kruskal-Wallis test of each distinct metric over the study's arms, and how many
    pairs of arms differ after Holm (the full tables: design_omnibus.csv, design_pairwise.csv)."""
    from lfdtui.analysis.report import fmt, fmt_p

    names = ", ".join(rich_text(condition_label(a, labels)) for a in design.arms)
    table = Table(
        title=f"{len(design.arms)} arms ({names}): Kruskal-Wallis H, two-sided "
        "(ε² = H/(n-1)); pairs by Mann-Whitney U, Holm per metric",
        box=box.SIMPLE_HEAD,
        title_justify="left",
        pad_edge=False,
    )
    table.add_column("metric", min_width=16, ratio=1)
    for col in ("H", "df", "p", "ε²", "pairs p<.05"):
        table.add_column(col, justify="right", no_wrap=True)
    for r in design.omnibus:
        if r["alias_of"]:
            continue
        pairs = [p for p in design.pairwise if p["metric"] == r["metric"]]
        hits = sum(1 for p in pairs if p["p_holm"] < 0.05)
        p_text = fmt_p(r["p"], r["stars"]) if not r["note"] else _short_note(r["note"])
        table.add_row(
            rich_text(r["label"]),
            _short(r["statistic"]),
            str(r["df"]),
            f"[bold]{p_text}[/]" if r["stars"] not in ("", "ns") else p_text,
            fmt(r["effect_size"], 3),
            f"{hits}/{len(pairs)}",
        )
    console.print(table)
    console.print(
        "Full tables (medians per arm, U, Z, r_rb, Holm): design_omnibus.csv, "
        "design_pairwise.csv (and report.md).",
        style="dim",
        highlight=False,
    )


def _print_descriptives(console: Console, results) -> None:
    """Per-condition n, median [IQR], mean ± sd, when no between-condition test could run."""
    from lfdtui.analysis.report import fmt

    present = [c for c in CONDITIONS if results.counts.get(c)]
    table = Table(
        title="Descriptive statistics (no between-condition test: see the note)",
        box=box.SIMPLE_HEAD,
        title_justify="left",
        pad_edge=False,
    )
    table.add_column("metric", min_width=22)
    for c in present:
        for col in ("n", "median [IQR]", "mean ± sd"):
            table.add_column(f"{condition_label(c)} {col}", justify="right")
    rows: dict[str, dict] = {}
    for r in results.descriptives:
        if r["condition"] in present:
            rows.setdefault(r["metric"], {"label": r["label"]})[r["condition"]] = r
    for entry in rows.values():
        cells = [rich_text(entry["label"])]
        for c in present:
            d = entry.get(c)
            cells += (
                [
                    str(d["n"]),
                    f"{_short(d['median'])} [{_short(d['iqr'])}]",
                    f"{fmt(d['mean'], 2)} ± {fmt(d['sd'], 2)}",
                ]
                if d
                else ["0", "-", "-"]
            )
        table.add_row(*cells)
    console.print(table)


def _short(value) -> str:
    """A compact number for the terminal: '-' for missing, 3 significant digits."""
    if value is None or value == "" or (isinstance(value, float) and value != value):
        return "-"
    if isinstance(value, float) and value == int(value) and abs(value) < 1e6:
        return str(int(value))
    return f"{value:.3g}" if isinstance(value, float) else str(value)


def _short_note(note: str) -> str:
    if not note:
        return ""
    if note.startswith("too few"):
        return "too few n"
    if note.startswith("all values equal"):
        return "all equal"
    if note.startswith("no participant changed"):
        return "no change"
    return note
