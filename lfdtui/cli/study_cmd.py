"""`lfdtui study show|check|budget`: the effective study configuration and its budgets."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import typer

from lfdtui.safetext import plain
from lfdtui.study.budget import BudgetTable
from lfdtui.study.config import StudyConfig, load_study
from lfdtui.world.dynamics import GridWorld

app = typer.Typer(
    no_args_is_help=True,
    rich_markup_mode=None,
    help="Show and check study configuration files.\n\nExample: lfdtui study show",
)


@app.command("show")
def show(
    file: Path | None = typer.Argument(
        None, help="A study .toml file; omit for the default study."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the configuration as JSON."),
    toml: bool = typer.Option(
        False,
        "--toml",
        help="Print the file's TOML text (the default study's is a documented template to copy).",
    ),
) -> None:
    """Print the effective configuration of a study (the file merged over the default).

    Example: lfdtui study show --toml > my_study.toml
    """
    config = load_study(file)
    if toml:
        typer.echo(config.text, nl=False)
        return
    data = config.to_dict(include_text=False)
    if as_json:
        typer.echo(json.dumps(data, indent=2))
        return
    typer.echo("\n".join(plain(line) for line in setting_lines(data)))


def setting_lines(data: dict, prefix: str = "") -> list[str]:
    """The configuration as one `dotted.key: value` line per setting, for people (`--json`
    is the form for programs): a long text shows its first line and its length."""
    lines = []
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            lines += setting_lines(value, name + ".") if value else [f"{name}: (none)"]
        elif isinstance(value, list) and value and isinstance(value[0], (dict, str)):
            for index, item in enumerate(value):
                lines += (
                    setting_lines(item, f"{name}[{index}].")
                    if isinstance(item, dict)
                    else [f"{name}[{index}]: {_short_text(item)}"]
                )
        else:
            lines.append(f"{name}: {_short_text(value) if isinstance(value, str) else value}")
    return lines


def _short_text(text: str) -> str:
    first = text.strip().split("\n")[0]
    if not first:
        return "(empty)"
    return first if first == text.strip() else f"{first} ... ({len(text)} characters)"


TEMPLATE_CONSEQUENCE = {
    "texts.explanatory_statement": "run, resume, join and serve refuse a statement with such "
    "parts unless --pilot",
}
"""What lfdtui does with a template part left in a text; other texts are shown as written."""


@app.command("check")
def check(
    file: Path | None = typer.Argument(
        None, help="The study .toml file to validate; omit for the default study."
    ),
    online: bool = typer.Option(
        False,
        "--online",
        help="The study is served by link (serve, "
        "join over SSH, a platform): warn about texts that assume a "
        "researcher in the room (on by itself for a study with "
        "[platform] parameters or a completion redirect).",
    ),
) -> None:
    """Validate a study file; a bad one gets an error naming the key and the allowed values.
    Warns about template parts still to fill in and, for a study served by link, about
    texts written for a lab.

    Example: lfdtui study check my_study.toml --online
    """
    from lfdtui.study.wording import in_room_warnings, served_by_link, unfilled_parts

    config = load_study(file)
    where = file or "the default study"
    for key, part in unfilled_parts(config):
        consequence = TEMPLATE_CONSEQUENCE.get(key, "participants would see it as written")
        typer.echo(
            plain(f"warning: {where}: {key}: {part} is still to be filled in ({consequence})"),
            err=True,
        )
    if online or served_by_link(config):
        for line in in_room_warnings(config, str(where)):
            typer.echo(plain(line), err=True)
    lowest = min(
        _checked_budgets(config, file, where, key, map_name) for key, map_name in study_maps(config)
    )
    maps = ", ".join(m for _, m in study_maps(config))
    design = (
        f", within design of {config.design.count} blocks ({config.design.order} orders)"
        if config.design
        else ""
    )
    typer.echo(
        plain(
            f"ok: study {config.name!r} ({where}): map{'s' if design else ''} {maps}, "
            f"learner {config.learner}, {config.demos_per_set} demonstrations per set, "
            f"{config.min_sets} to {config.max_sets} sets, condition {config.condition}"
            f"{design}, performance {config.performance}, budget rule "
            f"{config.budget.rule} (every start has at least {lowest:.0%}); "
            f"sha256 {config.sha256[:12]}"
        )
    )


def study_maps(config: StudyConfig) -> list[tuple[str, str]]:
    """(study file key, map) of every map the study's participants teach on: world.map, or
    a within design's block maps."""
    if config.design is None:
        return [("world.map", config.map)]
    return [(f"design.blocks[{i}].map", b.map) for i, b in enumerate(config.design.blocks)]


def _checked_budgets(config: StudyConfig, file, where, key: str, map_name: str) -> float:
    """The lowest chance of any start on `map_name` (set by `key`); exit 1 with the error
    when a start is below min_chance."""
    table = budget_table(replace(config, map=map_name))
    low = table.below_floor()
    if len(low):
        cells = ", ".join(
            f"{tuple(table.world.map.cell(int(s)))} {table.chance[s]:.1%}" for s in low
        )
        on = "" if key == "world.map" else f" on {key} {map_name}"
        typer.echo(
            plain(
                f"error: {where}: budget: {len(low)} start(s){on} below min_chance "
                f"{config.budget.min_chance:.0%} (the chance of reaching the target "
                f"within the budget, driving optimally): {cells}"
            ),
            err=True,
        )
        typer.echo(
            plain(
                "hint: raise budget.preferred_reach, slack or extra, or change "
                "budget.rule; see every start with: lfdtui study budget"
                + (f" {file}" if file else "")
            ),
            err=True,
        )
        raise typer.Exit(1)
    return float(table.chance[table.world.start_states].min())


def budget_table(config: StudyConfig) -> BudgetTable:
    return BudgetTable(GridWorld(config.load_map(), config.slip), config.budget)


def budget_grids(table: BudgetTable) -> str:
    """Three plain-text grids of every start: budget (moves), target (P/N), chance (%)."""
    gm, starts = table.world.map, set(table.world.start_states.tolist())
    rows, cols = gm.shape
    kinds = {**{s: "P" for s in gm.preferred}, **{s: "N" for s in gm.non_preferred}}

    def grid(title: str, value) -> list[str]:
        lines = [title, "     " + "".join(f"{c:>4}" for c in range(cols))]
        for r in range(rows):
            cells = []
            for c in range(cols):
                state = int(gm.state_of[r, c])
                cells.append(
                    "   #"
                    if state < 0
                    else f"{kinds[state]:>4}"
                    if state not in starts
                    else f"{value(state):>4}"
                )
            lines.append(f"{r:>4} " + "".join(cells))
        return lines

    out = grid("budget (moves):", lambda s: int(table.moves[s]))
    out += [""] + grid(
        "target (P preferred, N non-preferred):",
        lambda s: "P" if table.targets_preferred[s] else "N",
    )
    out += [""] + grid(
        "chance of reaching the target within the budget, driving optimally (%):",
        lambda s: f"{100 * table.chance[s]:.0f}",
    )
    return "\n".join(out)


@app.command("budget")
def budget(
    file: Path | None = typer.Argument(
        None, help="A study .toml file; omit for the default study."
    ),
) -> None:
    """Print every start's action budget, target goal and the exact probability that a
    participant who drives optimally under the slip reaches the target within the budget.

    Example: lfdtui study budget my_study.toml
    """
    config = load_study(file)
    table = budget_table(config)
    rule, starts = config.budget, table.world.start_states
    worst = int(starts[table.chance[starts].argmin()])
    typer.echo(
        plain(
            f"study {config.name!r}, map {config.map}, slip {config.slip:g}: budget "
            f"rule {rule.rule} (preferred_reach {rule.preferred_reach}, slack "
            f"{rule.slack:g}, extra {rule.extra})"
        )
    )
    typer.echo(budget_grids(table))
    typer.echo(
        f"{len(starts)} starts, {int(table.targets_preferred[starts].sum())} target the "
        f"preferred goal; lowest chance {table.chance[worst]:.1%} at "
        f"{tuple(table.world.map.cell(worst))}; {len(table.below_floor())} below "
        f"min_chance {rule.min_chance:.0%}"
    )
