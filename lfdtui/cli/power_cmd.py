"""`lfdtui power`: simulation-based power analysis of a study, on Dask."""

from __future__ import annotations

import functools
import json
import math
import time
from collections.abc import Callable
from pathlib import Path

import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from lfdtui.cli.common import check_jobs, explainer_name
from lfdtui.errors import LfdError
from lfdtui.safetext import rich_text
from lfdtui.study.vocab import CONDITIONS

RUN_FILE = "power-run.json"
RUN_KEYS = ("seed", "study_sha256", "population_sha256", "lfdtui")
"""What must match for a folder's finished studies to be reused (resume)."""
MAX_GROUP_SIZE = 1000
"""--n: at most this many participants per group."""
MAX_STUDIES = 100_000
"""--studies: at most this many studies per group size and teacher (each is a task held in
memory until it runs)."""
MAX_SESSIONS = 5_000_000
"""A run simulates at most this many sessions (over 20 times the default run's 226 000)."""


def _out_errors(command: Callable) -> Callable:
    """`command` with a failure to write its --out folder (a file there, no permission, a
    full disk) as one LfdError naming the path."""

    @functools.wraps(command)
    def run(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except OSError as exc:
            raise LfdError(
                f"cannot write the power run's files ({exc.strerror or exc})",
                where=str(exc.filename or kwargs.get("out")),
                hint="give --out a folder you can write, with free disk space",
            ) from None

    return run


@_out_errors
def power(
    sizes: str = typer.Option(
        "10,13,20,30,40", "--n", help="Participants per group to simulate, comma-separated."
    ),
    studies: int = typer.Option(
        500, "--studies", min=1, help="Fresh simulated studies per group size and teacher."
    ),
    teacher: str = typer.Option(
        "adaptive,null",
        "--teacher",
        help="Teacher model(s), comma-separated; null (EF = NF) measures the false-positive rate.",
    ),
    explainer: str | None = typer.Option(
        None,
        "--explainer",
        help="Explainer(s) EF participants see, comma-separated: adaptive "
        "(the paper's, the default), random (the robot's trajectories from random starts), none "
        "(nothing) or sham (a decoy robot's trajectories with the same counts: a control). The "
        "null teacher ignores explanations and runs once, with adaptive. A study file with its "
        "own [conditions] names each arm's explainer instead (then this option is refused).",
    ),
    population: Path | None = typer.Option(
        None, "--population", help="Population file (default: the shipped default)."
    ),
    study: Path | None = typer.Option(
        None, "--study", help="Study file (default: the packaged default)."
    ),
    seed: int = typer.Option(1, "--seed", help="Seed of the whole run (same seed = same studies)."),
    out: Path = typer.Option(
        Path("power"),
        "--out",
        help="Folder for the results; an interrupted "
        "run given the same folder resumes from the studies it finished.",
    ),
    jobs: int = typer.Option(
        0,
        "--jobs",
        "-j",
        min=0,
        help="Local Dask worker processes (0: one per core; 1: no cluster).",
    ),
    scheduler: str | None = typer.Option(
        None, "--scheduler", help="Run on an existing Dask cluster, e.g. tcp://HOST:8786."
    ),
    keep_logs: bool = typer.Option(
        False,
        "--keep-logs",
        help="Also keep every session's full log "
        "(crash-safe) under OUT/logs; by default only per-participant summaries.",
    ),
    alpha: float = typer.Option(
        0.05, "--alpha", min=1e-6, max=0.5, help="Significance level of every test."
    ),
    target: float = typer.Option(
        0.8, "--target", min=0.01, max=0.999, help="Power to find the smallest n for."
    ),
    report_only: bool = typer.Option(
        False,
        "--report-only",
        help="Simulate nothing: write the "
        "outputs from the studies already finished in OUT (e.g. "
        "while the run goes on elsewhere, or after it was stopped).",
    ),
) -> None:
    """Simulate fresh studies at each group size, run the tests `analyze` runs, and report power.

    For every metric and test: the power (share of studies with p < alpha) with a Wilson 95%
    interval, the smallest n per group with power >= target, and, with --teacher null, the
    false-positive rate. Writes OUT/power.csv (tidy), OUT/power.md (summary) and
    OUT/power_curve.png/.svg. Reproducible by seed for any number of workers.

    Example: lfdtui power --n 10,13,20,30 --studies 200 --teacher adaptive,null --out power/

    Example: lfdtui power --n 13 --teacher adaptive --explainer adaptive,sham --out power/
    """
    import lfdtui
    from lfdtui.analysis import power as P
    from lfdtui.sim.executor import default_jobs, open_executor
    from lfdtui.sim.population import load_population
    from lfdtui.sim.teachers import teachers, uses_population
    from lfdtui.study.config import load_study

    config = load_study(study)
    group_sizes, names, arms = _bounded_run(
        sizes, studies, teacher, explainer, config.condition_names
    )
    jobs = check_jobs(jobs)
    for option, value in (("--alpha", alpha), ("--target", target)):
        if not math.isfinite(value):  # click's range lets NaN through
            raise LfdError(f"{value} is not a number", where=option)
    for name in names:
        if name not in teachers() or not uses_population(name):
            raise LfdError(
                f"unknown or unsuitable teacher {name!r}",
                where="--teacher",
                hint="one of ironing, adaptive, null",
            )
    people = load_population(population)
    run = {
        "seed": seed,
        "study": config.name,
        "study_sha256": config.sha256,
        "population": people.name,
        "population_sha256": people.sha256,
        "lfdtui": lfdtui.__version__,
        "teachers": [P.arm_name(*a) for a in arms],
        "sizes": group_sizes,
        **(
            {"conditions": list(config.condition_names)}
            if config.condition_names != CONDITIONS
            else {}
        ),
        "studies": studies,
        "alpha": alpha,
        "target": target,
        **({"design": "within"} if config.design is not None else {}),
    }
    if report_only and not (out / RUN_FILE).exists():
        raise LfdError(
            "no power run in this folder",
            where=str(out),
            hint="run lfdtui power without --report-only first",
        )
    _claim_folder(out, run, rewrite=not report_only)
    logs_dir = str(out / "logs") if keep_logs else None
    # study by study across every (teacher, n), so an interrupted run has even cells
    tasks = [
        P.StudyTask(config, people, name, n, i, seed, logs_dir, shown)
        for i in range(studies)
        for n in group_sizes
        for name, shown in arms
    ]
    results, todo = _finished(out, tasks)
    console = Console(stderr=True)
    if report_only:
        _report(out, results, len(todo), run, console)
        return
    if results:
        console.print(
            f"resuming: {len(results)} of {len(tasks)} studies already finished in "
            f"{rich_text(out)}",
            highlight=False,
        )
    with open_executor(jobs or default_jobs(), scheduler) as executor:
        console.print(
            f"running {len(todo)} studies ({sum(t.sessions for t in todo)} sessions) on "
            f"{executor.where}",
            highlight=False,
        )
        _run(executor, todo, out, results, console)
    _write_outputs(out, results, run, console)


def _bounded_run(
    sizes: str,
    studies: int,
    teacher: str,
    explainer: str | None,
    conditions: tuple[str, ...] = CONDITIONS,
) -> tuple[list[int], list[str], list[tuple[str, str | None]]]:
    """The group sizes, teacher names (each once) and (teacher, explainer) arms asked for, if
    the run is within `MAX_GROUP_SIZE`, `MAX_STUDIES` and `MAX_SESSIONS`; LfdError naming the
    option otherwise. A study with its own `conditions` runs each teacher once, every arm
    with its own explainer (None)."""
    from lfdtui.analysis import power as P

    try:
        group_sizes = P.groups_sizes(sizes)
    except ValueError as exc:
        raise LfdError(str(exc), where="--n") from None
    if group_sizes[-1] > MAX_GROUP_SIZE:
        raise LfdError(
            f"{group_sizes[-1]} participants per group; at most {MAX_GROUP_SIZE}", where="--n"
        )
    if studies > MAX_STUDIES:
        raise LfdError(
            f"{studies} studies per group size; at most {MAX_STUDIES}", where="--studies"
        )
    names = list(dict.fromkeys(t.strip() for t in teacher.split(",") if t.strip()))
    if not names:
        raise LfdError("no teacher given", where="--teacher", hint="e.g. adaptive,null")
    if tuple(conditions) != CONDITIONS:
        if explainer is not None:
            raise LfdError(
                "the study's conditions name their own explainers",
                where="--explainer",
                hint="leave --explainer out, or give a study of EF and NF (e.g. the default study)",
            )
        arms: list[tuple[str, str | None]] = [(t, None) for t in names]
    else:
        from lfdtui.explain.registry import DEFAULT_EXPLAINER

        arms = list(_arms(names, explainer or DEFAULT_EXPLAINER))
    sessions = studies * len(conditions) * sum(group_sizes) * len(arms)
    if sessions > MAX_SESSIONS:
        raise LfdError(
            f"the run would simulate {sessions} sessions; at most {MAX_SESSIONS}",
            where="--studies",
            hint="fewer --studies, smaller --n or fewer teachers and explainers",
        )
    return group_sizes, names, arms


def _arms(teachers: list[str], explainers: str) -> list[tuple[str, str]]:
    """(teacher, explainer) pairs to simulate, each once; the null teacher only with the
    default explainer (it ignores what it is shown: another explainer gives it the same
    inputs)."""
    from lfdtui.explain.registry import DEFAULT_EXPLAINER

    shown = [explainer_name(e.strip()) for e in explainers.split(",") if e.strip()]
    if not shown:
        raise LfdError("no explainer given", where="--explainer", hint="e.g. adaptive,sham")
    return list(
        dict.fromkeys((t, DEFAULT_EXPLAINER if t == "null" else e) for t in teachers for e in shown)
    )


def _report(out: Path, results: list[dict], not_run: int, run: dict, console: Console) -> None:
    """--report-only: the outputs from the studies finished so far."""
    if not results:
        raise LfdError("no finished studies of these teachers and group sizes", where=str(out))
    console.print(f"reporting {len(results)} finished studies ({not_run} not run)", highlight=False)
    _write_outputs(out, results, run, console)


def _claim_folder(out: Path, run: dict, rewrite: bool = True) -> None:
    """Check that the run in OUT/power-run.json (if any) is the same one, then write it
    (unless not `rewrite`)."""
    path = out / RUN_FILE
    if out.exists() and not out.is_dir():
        raise LfdError(
            "is not a folder",
            where=str(out),
            hint="give --out a folder, or a path that does not exist yet",
        )
    if path.exists():
        try:
            before = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            raise LfdError("cannot read the run description", where=str(path)) from None
        different = [k for k in RUN_KEYS if before.get(k) != run[k]]
        if different:
            raise LfdError(
                f"this folder holds a different power run ({different[0]} differs)",
                where=str(out),
                hint="use another --out folder, or the same seed, study and population",
            )
    if rewrite:
        out.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(run, indent=1) + "\n", encoding="utf-8")


def _finished(out: Path, tasks: list) -> tuple[list[dict], list]:
    from lfdtui.analysis import power as P

    results, todo = [], []
    for task in tasks:
        result = P.read_result(P.result_path(out, task.arm, task.n, task.index))
        if result is not None:
            results.append(result)
        else:
            todo.append(task)
    return results, todo


def _run(executor, todo: list, out: Path, results: list[dict], console: Console) -> None:
    from lfdtui.analysis import power as P

    total = sum(t.sessions for t in todo)
    started = time.perf_counter()
    columns = (
        TextColumn("[bold]power"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("sessions  {task.fields[rate]} sessions/s"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=console, transient=False) as progress:
        bar = progress.add_task("sessions", total=total, rate="-")
        done = 0
        for _, result in executor.run(P.run_study, todo):
            P.write_result(out, result)
            results.append(result)
            done += len(result["participants"])
            rate = done / max(time.perf_counter() - started, 1e-9)
            progress.update(bar, completed=done, rate=f"{rate:.2f}")


def _write_outputs(out: Path, results: list[dict], run: dict, console: Console) -> None:
    from lfdtui.analysis import power as P

    wanted = {(t, n) for t in run["teachers"] for n in run["sizes"]}
    chosen = [
        r for r in results if (r["teacher"], r["n"]) in wanted and r["study"] < run["studies"]
    ]
    rows = P.power_rows(chosen, run["alpha"])
    csv_path = P.write_power_csv(out / "power.csv", rows)
    figure = P.power_figure(rows, out / "power_curve", run["alpha"], run["target"])
    md = out / "power.md"
    md.write_text(
        P.power_markdown(rows, run, figure, P.effect_rows(chosen, run["alpha"])) + "\n",
        encoding="utf-8",
    )
    headline = [
        s
        for s in P.smallest_n(rows, run["target"])
        if s["test"] != "wilcoxon" and s["metric"] == "n_demonstrations" and s["teacher"] != "null"
    ]
    for s in headline:
        contrast = "" if s["condition"] == "ef_vs_nf" else f" ({P.contrast_label(s['condition'])})"
        console.print(
            f"{s['teacher']}{contrast}: number of demonstrations reaches power "
            f"{run['target']} at n = "
            f"{s['n_for_target'] or 'more than ' + str(s['largest_n'])} per group",
            highlight=False,
        )
    fp = P.false_positive_rows(rows) if "null" in run["teachers"] else []
    tests = (
        "EF-vs-NF tests"
        if tuple(run.get("conditions", CONDITIONS)) == CONDITIONS
        else "between-arm tests"
    )
    if fp:
        worst = max(fp, key=lambda r: r["false_positive_rate"])
        console.print(
            f"null: false-positive rate {min(r['false_positive_rate'] for r in fp):.1%}-"
            f"{worst['false_positive_rate']:.1%} over {len(fp)} {tests} "
            f"(alpha {run['alpha']})",
            highlight=False,
        )
    files = [csv_path, md, *figure]
    console.print(f"wrote {', '.join(rich_text(f) for f in files)}", highlight=False)
