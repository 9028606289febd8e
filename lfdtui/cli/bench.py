"""`lfdtui bench`: time and size the learning core on open grids and the default map
(the scenario: `lfdtui.sim.bench_scenario`)."""

from __future__ import annotations

import json
import statistics
import time
import tracemalloc
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np
import typer
from rich import box
from rich.console import Console
from rich.table import Table

from lfdtui.cli.learn_cmd import LearnerName, demo_terminals
from lfdtui.explain.rollout import summarise_rollouts
from lfdtui.explain.sampling import sample_explanations
from lfdtui.learn import make_learner
from lfdtui.sim.bench_scenario import DEMONSTRATIONS, bench_demonstrations, open_grid
from lfdtui.world.demos import Demonstration
from lfdtui.world.dynamics import GridWorld
from lfdtui.world.grid import GridMap, load_map

DEFAULT_SIZES = "8,16,32,48,64,128"
EXPLANATIONS = 5
MIB = 1024 * 1024


def run_once(
    world: GridWorld, demos: list[Demonstration], learner: str, seed: int
) -> dict[str, Any]:
    """One fit + plan + explanation; times in seconds.

    `fit_seconds` and `plan_seconds` are the learner's own; `total_seconds` is the wall time of
    the whole `fit` call (including setup such as building the transition matrix) plus the
    explanation.
    """
    terminals = demo_terminals(demos)
    start = time.perf_counter()
    result = make_learner(learner).fit(world, demos)
    fitted = time.perf_counter()
    summary = summarise_rollouts(world, result.policy, terminals)
    sample_explanations(world, result.policy, terminals, EXPLANATIONS, seed)
    done = time.perf_counter()
    return {
        "fit_seconds": result.fit_seconds,
        "plan_seconds": result.plan_seconds,
        "explain_seconds": done - fitted,
        "total_seconds": done - start,
        "iterations": result.iterations,
        "performance": summary.performance,
        "goal_reach_rate": summary.goal_reach_rate,
    }


def peak_memory_mib(world: GridWorld, demos: list[Demonstration], learner: str, seed: int) -> float:
    """tracemalloc's peak (MiB) over one fit + plan + explanation."""
    was_tracing = tracemalloc.is_tracing()
    if not was_tracing:
        tracemalloc.start()
    tracemalloc.reset_peak()
    baseline = tracemalloc.get_traced_memory()[0]
    try:
        run_once(world, demos, learner, seed)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        if not was_tracing:
            tracemalloc.stop()
    return (peak - baseline) / MIB


def bench_map(
    grid_map: GridMap, size: int | None, runs: int, seed: int, learner: str
) -> dict[str, Any]:
    """A bench row: medians over `runs` runs after one warm-up, peak memory from one more
    traced run."""
    world = GridWorld(grid_map)
    demos = bench_demonstrations(world, DEMONSTRATIONS, np.random.default_rng(seed))
    run_once(world, demos, learner, seed)  # warm-up, not timed: first-use imports and caches
    measured = [run_once(world, demos, learner, seed) for _ in range(runs)]
    rows, cols = grid_map.shape
    row: dict[str, Any] = {
        "map": grid_map.name,
        "size": size,
        "rows": rows,
        "cols": cols,
        "states": world.n_states,
        "learner": learner,
        "runs": runs,
        "demonstrations": len(demos),
        "horizon": max(len(d.actions) for d in demos),
    }
    for key in (
        "fit_seconds",
        "plan_seconds",
        "explain_seconds",
        "total_seconds",
        "iterations",
        "performance",
        "goal_reach_rate",
    ):
        row[key] = statistics.median(m[key] for m in measured)
    row["iterations"] = int(row["iterations"])
    row["peak_mib"] = peak_memory_mib(world, demos, learner, seed)
    return row


def run_bench(
    sizes: list[int],
    runs: int = 3,
    seed: int = 0,
    learner: str = "maxent",
    include_default: bool = True,
) -> list[dict[str, Any]]:
    """One row per open-grid size, then one for the shipped `default` map."""
    rows = [bench_map(open_grid(n), n, runs, seed, learner) for n in sizes]
    if include_default:
        rows.append(bench_map(load_map("default"), None, runs, seed, learner))
    return rows


def parse_sizes(text: str) -> list[int]:
    try:
        sizes = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise typer.BadParameter(
            f"expected comma-separated integers such as 8,16,32, got {text!r}"
        ) from None
    if not sizes:
        raise typer.BadParameter("give at least one size")
    if min(sizes) < 4:
        raise typer.BadParameter(f"sizes must be 4 or more, got {min(sizes)}")
    return sizes


def bench(
    sizes: str = typer.Option(
        DEFAULT_SIZES, "--sizes", help="Comma-separated open-grid sizes N (N x N)."
    ),
    runs: int = typer.Option(
        3, "--runs", min=1, help="Timed runs per map; the table shows medians."
    ),
    seed: int = typer.Option(
        0, "--seed", help="Seed of the demonstrations and the explanation sampling."
    ),
    learner: LearnerName = typer.Option(
        LearnerName.MAXENT, "--learner", help="The learner (default settings)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print a JSON list of row objects."),
    app: bool = typer.Option(
        False,
        "--app",
        help="Also time the terminal app through Pilot: "
        "start to first screen, and key press to screen updated on the "
        "demonstration screen (200 moves).",
    ),
    throughput: int = typer.Option(
        0,
        "--throughput",
        min=0,
        help="Also run this many simulated "
        "default-study sessions three ways on 2 workers (before: "
        "old simulate path; pinned: BLAS pinned; after: the power "
        "path) and print sessions/s and the ratios to 'before'.",
    ),
    targets: bool = typer.Option(
        False,
        "--targets",
        help="Instead, check the speed targets, each "
        "against its baseline measured in the same run: analyze, log "
        "check, fits at 48 and 128, start-up (takes minutes).",
    ),
    study_logs: Path = typer.Option(
        None,
        "--study-logs",
        help="With --targets: analyse these "
        "session logs (default: simulate 26 participants first).",
    ),
) -> None:
    """Benchmark learning on N x N open grids and the shipped default map.

    Per map: 20 demonstrations from random starts driven to the nearer goal under the slip;
    then, median over --runs runs: fit, value-iteration (plan) and explanation time
    (rollouts from every state + sampling 5 trajectories), total, L-BFGS iterations and robot
    performance; peak memory (tracemalloc) over one more fit + plan + explanation.

    With --targets: one row per target (work, seconds, baseline, its seconds, ratio, target,
    met), whole processes where the baseline is one; the machine and its load are printed too.

    Example: lfdtui bench --sizes 8,16,32 --runs 1 --app
    """
    if targets:
        from lfdtui.cli.bench_targets import run_targets

        figures = run_targets(study_logs)
        if as_json:
            typer.echo(json.dumps(figures))
        else:
            Console(highlight=False).print(targets_table(figures))
        return
    size_list = parse_sizes(sizes)
    name = learner.value if isinstance(learner, Enum) else str(learner)
    rows = run_bench(size_list, runs, seed, name)
    app_figures = None
    if app:
        from lfdtui.tui.pilot import bench_app

        app_figures = bench_app(200)
    sim_rows = _throughput_rows(throughput) if throughput else None
    if as_json:
        payload: Any = rows if app_figures is None else {"learning": rows, "app": app_figures}
        if sim_rows is not None:
            payload = {
                **(payload if isinstance(payload, dict) else {"learning": rows}),
                "throughput": sim_rows,
            }
        typer.echo(json.dumps(payload, allow_nan=False))
        return
    console = Console(highlight=False)
    console.print(bench_table(rows))
    if app_figures is not None:
        console.print(
            "app: "
            + ", ".join(
                f"{key} {value:.4g}" if isinstance(value, float) else f"{key} {value}"
                for key, value in app_figures.items()
            )
        )
    for row in sim_rows or []:
        console.print(
            f"throughput {row['variant']}: {row['sessions']} sessions ({row['sets']} sets) "
            f"in {row['seconds']:.1f} s on {row['workers']} workers = "
            f"{row['sessions_per_s']:.2f} sessions/s, x{row['ratio']:.2f} of before; "
            f"1000 sessions in {1000 / row['sessions_per_s']:.0f} s "
            f"(load average {row['load_before']:.1f} -> {row['load_after']:.1f})"
            + (
                f"; {row['learner_share']:.0%} of the session time in the learner's fit, "
                f"{row['cpu_per_session']:.2f} CPU s per session (1000 sessions on "
                f"{row['workers']} idle cores: "
                f"{1000 * row['cpu_per_session'] / row['workers']:.0f} s)"
                if "learner_share" in row
                else ""
            )
        )


def _throughput_rows(sessions: int) -> list[dict[str, Any]]:
    """`lfdtui.sim.throughput` before / pinned / after, each with its ratio to before."""
    from lfdtui.sim.throughput import VARIANTS, measure

    rows = [measure(variant, sessions) for variant in VARIANTS]
    for row in rows:
        row["ratio"] = row["sessions_per_s"] / rows[0]["sessions_per_s"]
    return rows


def targets_table(figures: dict[str, Any]) -> Table:
    """The --targets rows as a rich table, the machine and load in the title."""
    load = "/".join(f"{v:.1f}" for v in figures["load_before"])
    table = Table(
        title=f"lfdtui bench --targets: {figures['cpus']} CPUs, {figures['cpu_model']}, "
        f"load {load} (1/5/15 min) before",
        box=box.SIMPLE_HEAD,
    )
    for column in ("work", "s", "baseline", "s", "ratio", "target", "met", "notes"):
        table.add_column(column, justify="right" if column in ("s", "ratio") else "left")
    for row in figures["rows"]:
        notes = ", ".join(
            f"{key} {value:.3g}" if isinstance(value, float) else f"{key} {value}"
            for key, value in row.items()
            if key
            in (
                "speedup",
                "performance",
                "baseline_performance",
                "iterations",
                "peak_mib",
                "baseline_peak_mib",
                "baseline_in_tmux_seconds",
                "work_ratio",
                "evaluations_ratio",
                "seconds_per_evaluation_ratio",
                "scaled_discount",
                "performance_at_scaled_discount",
                "note",
                "wall_seconds",
                "baseline_wall_seconds",
                "line_by_line_cpu_seconds",
                "line_by_line_wall_seconds",
            )
        )
        table.add_row(
            row["work"],
            f"{row['seconds']:.2f}",
            row["baseline"],
            f"{row['baseline_seconds']:.2f}",
            f"{row['ratio']:.2f}",
            row["target"],
            "yes" if row["met"] else "NO",
            notes,
        )
    return table


def bench_table(rows: list[dict[str, Any]]) -> Table:
    """The rows as a rich table (times in seconds, medians; memory in MiB)."""
    title = "lfdtui bench"
    if rows:
        title += (
            f": {rows[0]['learner']}, {DEMONSTRATIONS} demonstrations, "
            f"median of {rows[0]['runs']} run(s), seconds"
        )
    table = Table(title=title, box=box.SIMPLE_HEAD)
    for column in ("map", "states", "fit", "plan", "explain", "total", "iters", "peak MiB", "perf"):
        table.add_column(column, justify="left" if column == "map" else "right")
    for row in rows:
        table.add_row(
            row["map"],
            str(row["states"]),
            f"{row['fit_seconds']:.3f}",
            f"{row['plan_seconds']:.3f}",
            f"{row['explain_seconds']:.3f}",
            f"{row['total_seconds']:.3f}",
            str(row["iterations"]),
            f"{row['peak_mib']:.1f}",
            f"{row['performance']:.0%}",
        )
    return table
