"""`lfdtui maps list|show|check`: the shipped maps and map files."""

from __future__ import annotations

import typer
from rich.console import Console
from rich.table import Table

from lfdtui.cli import render
from lfdtui.safetext import plain, rich_text
from lfdtui.world.grid import GridMap, load_map, parse_map, shipped_maps

app = typer.Typer(
    no_args_is_help=True,
    rich_markup_mode=None,
    help="List, draw and check grid-world maps.\n\nExample: lfdtui maps list",
)


def describe_goals(grid_map: GridMap) -> str:
    """'P (3, 8)  N (7, 1)': each goal's letter and (row, col)."""
    parts = [f"P {grid_map.cell(s)}" for s in grid_map.preferred]
    parts += [f"N {grid_map.cell(s)}" for s in grid_map.non_preferred]
    return "  ".join(parts)


def summary_line(grid_map: GridMap) -> str:
    rows, cols = grid_map.shape
    walls = rows * cols - grid_map.n_states
    return (
        f"{grid_map.name}: {rows} x {cols} cells, {grid_map.n_states} states, "
        f"{walls} walls, goals {describe_goals(grid_map)}"
    )


@app.command("list")
def list_maps() -> None:
    """List the maps shipped with lfdtui: name, size, states and goals.

    Goals are given as P (preferred) or N (non-preferred) with their (row, col), 0-based,
    row 0 at the top.

    Example: lfdtui maps list
    """
    table = Table(title="shipped maps")
    table.add_column("name", style="bold")
    table.add_column("size (rows x cols)")
    table.add_column("states", justify="right")
    table.add_column("goals")
    for name, text in shipped_maps().items():
        grid_map = parse_map(text, source=f"{name}.txt")
        rows, cols = grid_map.shape
        table.add_row(name, f"{rows} x {cols}", str(grid_map.n_states), describe_goals(grid_map))
    Console().print(table)


@app.command("show")
def show(
    name_or_file: str = typer.Argument(
        ..., metavar="MAP", help="A shipped map name (see `lfdtui maps list`) or a map file."
    ),
    ascii_only: bool = typer.Option(
        False,
        "--ascii",
        help="Plain characters # . P N, no labels or colour: the output is a valid map file.",
    ),
) -> None:
    """Draw a map: walls, free cells, the preferred and the non-preferred goal.

    Example: lfdtui maps show default
    """
    grid_map = load_map(name_or_file)
    if ascii_only:
        typer.echo(grid_map.text, nl=False)
        return
    console = Console(highlight=False)
    width = render.cell_width(grid_map, False, console.width)
    console.print(rich_text(summary_line(grid_map)), soft_wrap=True)
    console.print(render.map_grid(grid_map, width=width), crop=False, soft_wrap=True)
    console.print(render.map_legend(False))


@app.command("check")
def check(
    file: str = typer.Argument(..., metavar="FILE", help="The map file to validate."),
) -> None:
    """Validate a map file; print "ok: ..." with a summary, or the error (exit status 2).

    Checks: every row the same length, only # . P N, at least one goal and one free cell,
    every free cell can reach a goal and every goal can be reached from a free cell.

    Example: lfdtui maps check my_map.txt
    """
    grid_map = load_map(file)
    typer.echo(plain(f"ok: {file}: {summary_line(grid_map)}"))
