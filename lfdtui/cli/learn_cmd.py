"""`lfdtui learn`: fit a learner on a demonstrations file and show what it learnt.

`learn_report` turns a learner's result into the JSON-able dict that `lfdtui learn --json`
prints; other code (logs, the study engine) can reuse it.
"""

from __future__ import annotations

import itertools
import json
from enum import Enum
from typing import Any

import typer
from rich import box
from rich.console import Console
from rich.table import Table
from rich.text import Text

from lfdtui.cli import render
from lfdtui.cli.common import choice, choice_metavar
from lfdtui.errors import DemoError
from lfdtui.explain.rollout import OUTCOMES, RolloutSummary, Trajectory, summarise_rollouts
from lfdtui.explain.sampling import sample_explanations
from lfdtui.learn import LEARNER_SPECS, LearnerName, LearnResult, make_learner
from lfdtui.safetext import rich_text
from lfdtui.study.budget import BudgetTable
from lfdtui.study.config import PERFORMANCE_DEFINITIONS, load_study
from lfdtui.study.performance import policy_performances
from lfdtui.world.demos import Demonstration, load_demonstrations
from lfdtui.world.dynamics import GridWorld
from lfdtui.world.grid import ACTIONS, load_map


def demo_terminals(demos: list[Demonstration]) -> frozenset[int]:
    """T_u: the set of terminal states of the demonstrations."""
    return frozenset(d.terminal for d in demos)


def outcome_by_state(summary: RolloutSummary) -> dict[int, str]:
    """Start state -> 'preferred' | 'non_preferred' | 'none' (where its rollout ends)."""
    return {int(s): OUTCOMES[int(o)] for s, o in zip(summary.starts, summary.outcome, strict=True)}


def learn_report(
    world: GridWorld,
    demos: list[Demonstration],
    result: LearnResult,
    explanations: list[Trajectory] | None = None,
    summary: RolloutSummary | None = None,
) -> dict[str, Any]:
    """The JSON-able report of a fit.

    Keys: `learner`, `map` (name), `slip`, `demonstrations` (count), `terminals` (T_u as
    [row, col] cells), `reward` (rows x cols, None on walls), `policy` (rows x cols of action
    names, None on walls and goals), `outcome` (rows x cols of 'preferred' | 'non_preferred' |
    'none': where the noise-free rollout from the cell ends; None on walls and goals),
    `performance` (share of start cells whose rollout ends in T_u) and `goal_reach_rate`
    (share reaching any goal), both 0..1, `iterations`, `fit_seconds`, `plan_seconds`; and
    with `explanations` (not None) an `explanations` list of {start, states, successful,
    end_reason}. `summary` is recomputed from the policy and T_u when not given.
    """
    grid_map = world.map
    terminals = demo_terminals(demos)
    if summary is None:
        summary = summarise_rollouts(world, result.policy, terminals)
    outcome_of = outcome_by_state(summary)
    rows, cols = grid_map.shape
    reward: list[list[float | None]] = [[None] * cols for _ in range(rows)]
    policy: list[list[str | None]] = [[None] * cols for _ in range(rows)]
    outcome: list[list[str | None]] = [[None] * cols for _ in range(rows)]
    for s in range(world.n_states):
        r, c = grid_map.cell(s)
        reward[r][c] = float(result.reward[s])
        if not world.is_goal[s]:
            policy[r][c] = ACTIONS[int(result.policy[s])]
            outcome[r][c] = outcome_of[s]
    report: dict[str, Any] = {
        "learner": result.learner,
        "map": grid_map.name,
        "slip": world.slip,
        "demonstrations": len(demos),
        "terminals": [list(grid_map.cell(s)) for s in sorted(terminals)],
        "reward": reward,
        "policy": policy,
        "outcome": outcome,
        "performance": summary.performance,
        "goal_reach_rate": summary.goal_reach_rate,
        "iterations": int(result.iterations),
        "fit_seconds": float(result.fit_seconds),
        "plan_seconds": float(result.plan_seconds),
    }
    if explanations is not None:
        report["explanations"] = [t.to_json(world) for t in explanations]
    return report


def fit(world: GridWorld, demos: list[Demonstration], learner: str, **settings) -> LearnResult:
    """Fit the named learner (its default settings, overridden by `settings`)."""
    return make_learner(learner, **settings).fit(world, demos)


def parse_sweeps(sweeps: list[str], learner: str) -> list[tuple[str, list]]:
    """``["l2=0,0.1", "smoothness=3"]`` -> [("l2", [0.0, 0.1]), ("smoothness", [3.0])], typed
    by the learner's settings (`LEARNER_SPECS`); bad input is a BadParameter naming it."""
    allowed = LEARNER_SPECS[learner].settings
    out = []
    for sweep in sweeps:
        name, sep, values = sweep.partition("=")
        name = name.strip()
        if not sep or name not in allowed or not values.strip():
            raise typer.BadParameter(
                f"{sweep!r}: expected NAME=V1,V2,... with NAME one of: "
                f"{', '.join(allowed) or '(none: this learner has no settings)'}",
                param_hint="--sweep",
            )
        kind = allowed[name]
        try:
            out.append((name, [_sweep_value(kind, v.strip()) for v in values.split(",")]))
        except ValueError:
            raise typer.BadParameter(
                f"{sweep!r}: every value of {name} must be {_kind_text(kind)}", param_hint="--sweep"
            ) from None
    return out


def _sweep_value(kind: type | tuple[str, ...], text: str) -> object:
    """One swept value of a setting: a number of its type, true or false, or one of its names
    (as a study file's ``[learner.settings]`` takes them); ValueError when it is none."""
    if isinstance(kind, tuple):
        if text not in kind:
            raise ValueError(text)
        return text
    if kind is bool:
        if text not in ("true", "false"):
            raise ValueError(text)
        return text == "true"
    return kind(text)


def _kind_text(kind: type | tuple[str, ...]) -> str:
    if isinstance(kind, tuple):
        return "one of " + ", ".join(kind)
    return {int: "a whole number", float: "a number", bool: "true or false"}.get(kind, "a value")


def sweep_rows(
    world: GridWorld,
    demos: list[Demonstration],
    learner: str,
    sweeps: list[tuple[str, list]],
    budgets: BudgetTable,
) -> list[dict[str, Any]]:
    """One fit per combination of the swept settings: the settings, the three performances
    (0..1), whether it converged, iterations and fit seconds."""
    names = [name for name, _ in sweeps]
    rows = []
    for values in itertools.product(*(v for _, v in sweeps)):
        settings = dict(zip(names, values, strict=True))
        try:
            result = fit(world, demos, learner, **settings)
        except ValueError as exc:
            raise typer.BadParameter(f"{settings}: {exc}", param_hint="--sweep") from None
        performances = policy_performances(world, result.policy, demo_terminals(demos), budgets)
        rows.append(
            {
                **settings,
                **performances,
                "converged": result.info.get("converged"),
                "iterations": int(result.iterations),
                "fit_seconds": round(result.fit_seconds + result.plan_seconds, 3),
            }
        )
    return rows


def sweep_table(rows: list[dict[str, Any]], names: list[str], ascii_only: bool) -> Table:
    table = Table(title="performance per setting", box=box.ASCII if ascii_only else box.HEAVY_HEAD)
    for column in [*names, *PERFORMANCE_DEFINITIONS, "converged", "iterations", "fit s"]:
        table.add_column(column, justify="right")
    for row in rows:
        table.add_row(
            *(f"{row[n]:g}" if isinstance(row[n], float) else str(row[n]) for n in names),
            *(f"{row[d]:.1%}" for d in PERFORMANCE_DEFINITIONS),
            {True: "yes", False: "no", None: "-"}[row["converged"]],
            str(row["iterations"]),
            f"{row['fit_seconds']:.2f}",
        )
    return table


def check_slip(value: float) -> float:
    if not 0.0 <= value < 1.0:
        raise typer.BadParameter(f"must be in [0, 1), got {value:g}")
    return value


LEARNER_PARSER = choice(LearnerName, "learner", "--learner")
"""``--learner``'s parser: a learner's name, or an error naming the choices."""
LEARNER_METAVAR = choice_metavar(LearnerName)


def learn(
    map_name: str = typer.Option(
        ..., "--map", metavar="NAME|FILE", help="A shipped map name or a map file."
    ),
    demos_path: str = typer.Option(
        ...,
        "--demos",
        metavar="FILE",
        help='Demonstrations JSON: {"demonstrations": [{"states": '
        '[[r, c], ...], "actions": ["up", ...]}]}.',
    ),
    learner: LearnerName = typer.Option(
        LearnerName.MAXENT,
        "--learner",
        parser=LEARNER_PARSER,
        metavar=LEARNER_METAVAR,
        help="The learner.",
    ),
    slip: float = typer.Option(
        0.2,
        "--slip",
        callback=check_slip,
        help="Total probability of a perpendicular move (half each "
        "side), in [0, 1). Demonstrations are checked against it.",
    ),
    explain: int = typer.Option(
        0, "--explain", metavar="K", min=0, help="Also sample K explanatory trajectories."
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of the explanation sampling."),
    as_json: bool = typer.Option(
        False, "--json", help="Print one JSON object instead of drawings."
    ),
    ascii_only: bool = typer.Option(False, "--ascii", help="Plain ASCII drawings, no labels."),
    sweep: list[str] = typer.Option(
        [],
        "--sweep",
        metavar="NAME=V1,V2,...",
        help="Fit once per combination of the given learner "
        "settings (repeatable) and print the three "
        "performances of each instead of drawings.",
    ),
    study_path: str = typer.Option(
        None,
        "--study",
        metavar="FILE",
        help="Study whose budget rule defines rule_target in "
        "--sweep (default: the default study's).",
    ),
) -> None:
    """Fit a learner on demonstrations and show the reward, policy and rollout outcomes.

    Draws the learnt reward as a heat map (levels 0-9), the policy as arrows and, per start
    cell, where its noise-free rollout ends; prints robot performance (share of start cells
    whose rollout ends in a terminal state of the demonstrations, T_u), goal reach rate,
    iterations and fit time. With --explain K, lists K sampled explanatory trajectories.
    With --sweep, fits once per combination of settings and prints t_u, any_goal and
    rule_target performance for each: how much the prior decides.

    Example: lfdtui learn --map open --demos demos.json --explain 5 --seed 1

    Example: lfdtui learn --map default --demos d.json --sweep l2=0,0.3 --sweep smoothness=0,3,10
    """
    grid_map = load_map(map_name)
    world = GridWorld(grid_map, slip=slip)
    demos = load_demonstrations(demos_path, world)
    if not demos:
        raise DemoError(
            "has no demonstrations",
            where=demos_path,
            hint="give at least one demonstration that reaches a goal",
        )
    name = learner.value if isinstance(learner, Enum) else str(learner)
    if sweep:
        print_sweep(world, demos, name, parse_sweeps(sweep, name), study_path, as_json, ascii_only)
        return
    result = fit(world, demos, name)
    terminals = demo_terminals(demos)
    summary = summarise_rollouts(world, result.policy, terminals)
    explanations = (
        sample_explanations(world, result.policy, terminals, explain, seed) if explain > 0 else None
    )
    report = learn_report(world, demos, result, explanations, summary)
    if as_json:
        typer.echo(json.dumps(report, allow_nan=False))
        return
    draw_report(world, result, summary, report, ascii_only)


def print_sweep(
    world: GridWorld,
    demos: list[Demonstration],
    learner: str,
    sweeps: list[tuple[str, list]],
    study_path: str | None,
    as_json: bool,
    ascii_only: bool,
) -> None:
    budget = load_study(study_path).budget
    rows = sweep_rows(world, demos, learner, sweeps, BudgetTable(world, budget))
    if as_json:
        typer.echo(
            json.dumps(
                {
                    "learner": learner,
                    "map": world.map.name,
                    "demonstrations": len(demos),
                    "budget_rule": budget.rule,
                    "rows": rows,
                },
                allow_nan=False,
            )
        )
        return
    console = Console(highlight=False)
    console.print(
        f"{learner} on map {rich_text(world.map.name)}, {len(demos)} demonstrations; "
        f"rule_target by budget rule {budget.rule}",
        soft_wrap=True,
    )
    console.print(sweep_table(rows, [name for name, _ in sweeps], ascii_only))


def draw_report(
    world: GridWorld,
    result: LearnResult,
    summary: RolloutSummary,
    report: dict[str, Any],
    ascii_only: bool,
) -> None:
    console = Console(highlight=False)
    grid_map = world.map
    width = render.cell_width(grid_map, ascii_only, console.width)
    labels = not ascii_only
    g = render.glyphs_for(ascii_only)
    console.print(
        f"{report['learner']} on map {rich_text(grid_map.name)} "
        f"({grid_map.shape[0]} x {grid_map.shape[1]}, {world.n_states} states, "
        f"slip {world.slip:g}), {report['demonstrations']} demonstrations, "
        f"T_u = {', '.join(str(tuple(c)) for c in report['terminals'])}",
        soft_wrap=True,
    )
    panels = [
        ("reward", render.heat_grid(world, result.reward, ascii_only, width, labels)),
        ("policy", render.policy_grid(world, result.policy, ascii_only, width, labels)),
        (
            "rollout outcome",
            render.outcome_grid(world, outcome_by_state(summary), ascii_only, width, labels),
        ),
    ]
    grid_width = len(str(grid_map.shape[0] - 1)) + 1 + width * grid_map.shape[1]
    render.show_panels(console, panels, grid_width, ascii_only)
    low, high = render.reward_range(world, result.reward)
    goal_glyph = {"preferred": g.preferred, "non_preferred": g.non_preferred}
    goal_rewards = ", ".join(
        f"{goal_glyph[grid_map.kind(s)]} {float(result.reward[s]):.3g}" for s in grid_map.goals
    )
    console.print(
        f"reward levels over non-goal cells: 0 = {low:.3g} .. 9 = {high:.3g}; "
        f"goal reward {goal_rewards}",
        soft_wrap=True,
    )
    console.print(render.map_legend(ascii_only))
    outcome_legend = render.legend(
        [
            (g.to_preferred, render.STYLES["to_preferred"], "preferred goal"),
            (g.to_non_preferred, render.STYLES["to_non_preferred"], "non-preferred goal"),
            (g.fail, render.STYLES["to_none"], "no goal"),
        ]
    )
    console.print(Text("rollout ends at: ") + outcome_legend)
    console.print(
        f"performance {report['performance']:.1%}   goal reach rate "
        f"{report['goal_reach_rate']:.1%}   iterations {report['iterations']}   "
        f"fit {report['fit_seconds']:.3f} s   plan {report['plan_seconds']:.3f} s",
        soft_wrap=True,
    )
    if report.get("explanations") is not None:
        console.print(
            explanation_table(
                report["explanations"], table_box=box.ASCII if ascii_only else box.HEAVY_HEAD
            )
        )


def explanation_table(
    explanations: list[dict[str, Any]], max_cells: int = 8, table_box: box.Box = box.HEAVY_HEAD
) -> Table:
    """The sampled trajectories: start, end, moves, successful, why it ended, and the path
    (its first `max_cells` cells)."""
    table = Table(title="explanatory trajectories", box=table_box)
    for column in ("#", "start", "end", "moves", "successful", "end reason", "path"):
        table.add_column(column)
    for i, item in enumerate(explanations, start=1):
        states = item["states"]
        path = " ".join(f"{r},{c}" for r, c in states[:max_cells])
        if len(states) > max_cells:
            path += f" ... (+{len(states) - max_cells})"
        table.add_row(
            str(i),
            str(tuple(item["start"])),
            str(tuple(states[-1])),
            str(len(states) - 1),
            "yes" if item["successful"] else "no",
            item["end_reason"],
            path,
        )
    return table
