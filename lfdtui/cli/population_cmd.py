"""`lfdtui population show|check|calibrate`: the populations simulated participants come from."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

app = typer.Typer(
    no_args_is_help=True,
    rich_markup_mode="markdown",
    help="Populations of simulated participants (a distribution per teacher parameter)."
    "\n\nExample: lfdtui population show default",
)

POPULATION_ARG = typer.Argument(
    "default",
    metavar="POPULATION",
    help="A population file (.toml), or 'default' for the shipped one.",
)


@app.command("show")
def show(population: str = POPULATION_ARG) -> None:
    """Show every parameter's distribution, its mean and SD (bounds applied), and its meaning.

    Example: lfdtui population show default
    """
    from lfdtui.safetext import rich_text
    from lfdtui.sim.population import PARAMETERS, load_population

    people = load_population(population)
    table = Table(
        title=f"population {rich_text(people.name)} ({rich_text(people.source)}, "
        f"sha256 {people.sha256[:12]})"
    )
    for column in ("parameter", "distribution", "mean", "sd", "meaning"):
        table.add_column(column, justify="right" if column in ("mean", "sd") else "left")
    for name, meaning in PARAMETERS.items():
        dist = people.parameters[name]
        mean, sd = dist.mean_sd()
        table.add_row(name, dist.describe(), f"{mean:.3g}", f"{sd:.3g}", meaning)
    console = Console()
    if people.description:
        console.print(rich_text(people.description))
    console.print(table)


@app.command("check")
def check(population: str = POPULATION_ARG) -> None:
    """Check a population file: TOML, known parameters and distributions, valid bounds.

    Exit 0 when it is valid; an `error:` line naming the file and key otherwise.

    Example: lfdtui population check my_population.toml
    """
    from lfdtui.safetext import plain
    from lfdtui.sim.population import PARAMETERS, load_population

    people = load_population(population)
    own = len(PARAMETERS)
    typer.echo(
        f"{plain(people.source)}: ok: population {people.name!r}, {own} parameters "
        f"(sha256 {people.sha256[:12]})"
    )


@app.command("calibrate")
def calibrate(
    population: str = POPULATION_ARG,
    studies: int = typer.Option(100, "--studies", min=2, help="Simulated 13 + 13 studies."),
    teacher: str = typer.Option("adaptive", "--teacher", help="Teacher model of the participants."),
    study: Path | None = typer.Option(
        None, "--study", help="Study file (default: the packaged default)."
    ),
    seed: int = typer.Option(1, "--seed", help="Seed of the simulated studies."),
    jobs: int = typer.Option(
        0, "--jobs", "-j", min=0, help="Local Dask workers (0: one per core; 1: no cluster)."
    ),
    scheduler: str | None = typer.Option(
        None, "--scheduler", help="An existing Dask cluster, tcp://HOST:8786."
    ),
    from_power: Path | None = typer.Option(
        None,
        "--from-power",
        help="Use the finished n = 13 "
        "studies of this `lfdtui power` folder (same "
        "teacher) instead of simulating new ones.",
    ),
) -> None:
    """Compare the population with the paper's 26-person study: Table II prediction accuracy,
    EF reaching 100%, NF stopping at 10 sets, no certainty difference (the table of
    docs/paper/calibration.md).

    Example: lfdtui population calibrate default --studies 100 --seed 1
    """
    if from_power is not None:
        _calibrate_from_power(from_power, teacher)
        return
    from lfdtui.analysis.calibration import PAPER_N, calibration_markdown, calibration_rows
    from lfdtui.analysis.power import StudyTask, run_study
    from lfdtui.sim.executor import default_jobs, open_executor
    from lfdtui.sim.population import load_population
    from lfdtui.study.config import load_study

    people, config = load_population(population), load_study(study)
    tasks = [StudyTask(config, people, teacher, PAPER_N, i, seed) for i in range(studies)]
    results = []
    console = Console(stderr=True)
    with (
        open_executor(jobs or default_jobs(), scheduler) as executor,
        Progress(
            TextColumn("calibrate"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeRemainingColumn(),
            console=console,
        ) as progress,
    ):
        bar = progress.add_task("studies", total=studies)
        for _, result in executor.run(run_study, tasks):
            results.append(result)
            progress.advance(bar)
    typer.echo(calibration_markdown(calibration_rows(results), studies, people.name))


def _calibrate_from_power(folder: Path, teacher: str) -> None:
    """The calibration table from a power run's n = 13 studies of `teacher`; a result file
    that cannot be calibrated, or an unreadable power-run.json, is an error naming the file."""
    from lfdtui.analysis.calibration import (
        PAPER_N,
        calibration_markdown,
        calibration_rows,
        result_problem,
    )
    from lfdtui.analysis.power import read_result
    from lfdtui.errors import LfdError

    paths = sorted((folder / "studies" / teacher / f"n{PAPER_N:03d}").glob("study-*.json"))
    found = [(p, r) for p, r in ((p, read_result(p)) for p in paths) if r is not None]
    if len(found) < 2:
        raise LfdError(
            f"fewer than 2 finished n = {PAPER_N} studies of teacher {teacher!r}",
            where=str(folder),
            hint=f"run lfdtui power with --n including {PAPER_N}",
        )
    population = _run_population(folder / "power-run.json")
    for path, result in found:
        problem = result_problem(result)
        if problem:
            raise LfdError(f"not a power study result: {problem}", where=str(path))
    results = [r for _, r in found]
    typer.echo(calibration_markdown(calibration_rows(results), len(results), population))


def _run_population(path: Path) -> str:
    """The population named by a power run's description (power-run.json); an error naming
    the file when it is missing, not JSON, or names no population."""
    import json

    from lfdtui.errors import LfdError

    try:
        run = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        raise LfdError("cannot read the run description", where=str(path)) from None
    if not isinstance(run, dict) or not isinstance(run.get("population"), str):
        raise LfdError(
            "the run description names no population (key 'population')", where=str(path)
        )
    return run["population"]


@app.command("pilot")
def pilot(
    population: str = POPULATION_ARG,
    n: int = typer.Option(4, "--n", min=3, max=13, help="Participants per condition."),
    seed: int = typer.Option(
        1, "--seed", help="Seed of the pilot (its study 0, as in lfdtui power)."
    ),
    study: Path | None = typer.Option(
        None, "--study", help="Study file (default: the packaged default)."
    ),
) -> None:
    """A small fixed-seed pilot table: the adaptive teacher shown the paper's explainer and
    the sham, and the null teacher, on the same participants (the pilot table of
    docs/guide/piloting.md).

    Example: lfdtui population pilot default --n 4 --seed 1
    """
    from lfdtui.analysis.pilot import pilot_markdown, pilot_rows
    from lfdtui.sim.population import load_population
    from lfdtui.study.config import load_study

    typer.echo(pilot_markdown(pilot_rows(load_study(study), load_population(population), n, seed)))
