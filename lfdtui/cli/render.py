"""Rich drawing helpers: maps, reward heat maps, policies and rollout outcomes as text grids.

Every cell kind differs by glyph, not by colour alone (colour is lost over SSH, with
``TERM=dumb`` or ``NO_COLOR``). In the default (unicode) style a cell is two columns wide when
the grid fits the console, and rows and columns are labelled; in the ASCII style a cell is one
character and there are no labels, so `maps show --ascii` prints a valid map file. The
glyphs and colours are the app's (`lfdtui.glyphs`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from rich.columns import Columns
from rich.console import Console, RenderableType
from rich.panel import Panel
from rich.text import Text

from lfdtui.glyphs import OUTCOME_ROLE, PALETTE, Glyphs, glyphs_for
from lfdtui.world.dynamics import GridWorld
from lfdtui.world.grid import GridMap

# (`glyphs_for`, UNICODE and ASCII are also reached through this module.)

STYLES = {
    "wall": PALETTE["wall"],
    "free": PALETTE["free"],
    "preferred": PALETTE["preferred"],
    "non_preferred": PALETTE["non_preferred"],
    "arrow": "white",
    **{f"to_{outcome}": PALETTE[role] for outcome, role in OUTCOME_ROLE.items()},
}
"""Rich style of each thing drawn: the app's palette (`lfdtui.glyphs`); a policy's arrows white."""

HEAT_COLOURS = (
    "#30123b",
    "#4145ab",
    "#4675ed",
    "#39a2fc",
    "#1bcfd4",
    "#24eca6",
    "#61fc6c",
    "#a4fc3b",
    "#d1e834",
    "#f3c63a",
)
"""Background colours of the ten reward levels 0 (lowest) .. 9 (highest)."""

Cell = tuple[str, str]  # (glyph, style)


def goal_cell(grid_map: GridMap, state: int, glyphs: Glyphs) -> Cell | None:
    """The glyph and style of a goal state, or None when `state` is not a goal."""
    kind = grid_map.kind(state)
    if kind == "preferred":
        return glyphs.preferred, STYLES["preferred"]
    if kind == "non_preferred":
        return glyphs.non_preferred, STYLES["non_preferred"]
    return None


def cell_width(grid_map: GridMap, ascii_only: bool, console_width: int) -> int:
    """2 columns per cell when the labelled grid fits the console, else 1."""
    if ascii_only:
        return 1
    label = len(str(grid_map.shape[0] - 1)) + 1
    return 2 if label + 2 * grid_map.shape[1] + 4 <= console_width else 1


def draw_grid(
    grid_map: GridMap,
    cell: Callable[[int], Cell],
    wall: Cell,
    *,
    width: int = 2,
    labels: bool = True,
) -> Text:
    """A grid as rich Text: `cell(state)` gives each open cell's glyph and style.

    `width` is the number of columns per cell (the glyph is left-aligned, padded with spaces;
    a wall glyph is repeated so walls read as solid blocks). With `labels`, each line starts
    with its row index and a header gives the column index read downwards (a line of tens
    over a line of units when there are more than 10 columns: 10 is 1 over 0).
    """
    rows, cols = grid_map.shape
    label_width = len(str(rows - 1))
    text = Text(no_wrap=True, overflow="ignore")
    if labels:
        for place in reversed(range(len(str(cols - 1)))):
            digits = (
                str(c // 10**place % 10) if c >= 10**place or place == 0 else " "
                for c in range(cols)
            )
            header = "".join(d.ljust(width) for d in digits)
            text.append(" " * (label_width + 1) + header.rstrip() + "\n", style="dim")
    for r in range(rows):
        if labels:
            text.append(str(r).rjust(label_width) + " ", style="dim")
        for c in range(cols):
            state = int(grid_map.state_of[r, c])
            if state < 0:
                glyph, style = wall
                text.append((glyph * width)[:width], style=style)
            else:
                glyph, style = cell(state)
                text.append(glyph.ljust(width), style=style)
        if r < rows - 1:
            text.append("\n")
    return text


def map_grid(
    grid_map: GridMap, ascii_only: bool = False, width: int = 2, labels: bool = True
) -> Text:
    """The map itself: walls, free cells and the two kinds of goal."""
    g = glyphs_for(ascii_only)

    def cell(state: int) -> Cell:
        return goal_cell(grid_map, state, g) or (g.free, STYLES["free"])

    return draw_grid(grid_map, cell, (g.wall, STYLES["wall"]), width=width, labels=labels)


def reward_levels(world: GridWorld, reward: np.ndarray) -> np.ndarray:
    """(S,) level 0..9 of each state's reward, linear from the lowest (0) to the highest (9)
    reward over the non-goal states; goals are clipped into 0..9 (their reward is usually far
    above the rest and would flatten the scale)."""
    low, high = reward_range(world, reward)
    if high - low <= 1e-12:
        return np.zeros(world.n_states, dtype=np.int64)
    return np.clip(np.floor((reward - low) / (high - low) * 10), 0, 9).astype(np.int64)


def reward_range(world: GridWorld, reward: np.ndarray) -> tuple[float, float]:
    """(lowest, highest) reward over the non-goal states (over all states if there are none)."""
    free = reward[~world.is_goal] if (~world.is_goal).any() else reward
    return float(free.min()), float(free.max())


def heat_grid(
    world: GridWorld,
    reward: np.ndarray,
    ascii_only: bool = False,
    width: int = 2,
    labels: bool = True,
) -> Text:
    """The reward as a heat map: a digit 0-9 per non-goal cell (its level, see
    `reward_levels`) on a background colour by level; goals keep their goal glyph."""
    g = glyphs_for(ascii_only)
    levels = reward_levels(world, reward)

    def cell(state: int) -> Cell:
        goal = goal_cell(world.map, state, g)
        if goal is not None:
            return goal
        level = int(levels[state])
        fg = "black" if level >= 4 else "white"
        return str(level), f"{fg} on {HEAT_COLOURS[level]}"

    return draw_grid(world.map, cell, (g.wall, STYLES["wall"]), width=width, labels=labels)


def policy_grid(
    world: GridWorld,
    policy: np.ndarray,
    ascii_only: bool = False,
    width: int = 2,
    labels: bool = True,
) -> Text:
    """The policy as arrows; goals drawn as goals."""
    g = glyphs_for(ascii_only)

    def cell(state: int) -> Cell:
        return goal_cell(world.map, state, g) or (g.arrows[int(policy[state])], STYLES["arrow"])

    return draw_grid(world.map, cell, (g.wall, STYLES["wall"]), width=width, labels=labels)


def outcome_grid(
    world: GridWorld,
    outcome_of: dict[int, str],
    ascii_only: bool = False,
    width: int = 2,
    labels: bool = True,
) -> Text:
    """Where the noise-free rollout from each start cell ends: `outcome_of[state]` is
    'preferred', 'non_preferred' or 'none'."""
    g = glyphs_for(ascii_only)
    by_outcome = {
        "preferred": (g.to_preferred, STYLES["to_preferred"]),
        "non_preferred": (g.to_non_preferred, STYLES["to_non_preferred"]),
        "none": (g.fail, STYLES["to_none"]),
    }

    def cell(state: int) -> Cell:
        return goal_cell(world.map, state, g) or by_outcome[outcome_of[state]]

    return draw_grid(world.map, cell, (g.wall, STYLES["wall"]), width=width, labels=labels)


def legend(items: Sequence[tuple[str, str, str]]) -> Text:
    """One line 'glyph meaning  glyph meaning ...' from (glyph, style, meaning) items."""
    text = Text(no_wrap=False)
    for i, (glyph, style, meaning) in enumerate(items):
        if i:
            text.append("   ")
        text.append(glyph, style=style)
        text.append(f" {meaning}")
    return text


def map_legend(ascii_only: bool) -> Text:
    g = glyphs_for(ascii_only)
    return legend(
        [
            (g.preferred, STYLES["preferred"], "preferred goal"),
            (g.non_preferred, STYLES["non_preferred"], "non-preferred goal"),
            (g.wall, STYLES["wall"], "wall"),
            (g.free, STYLES["free"], "free"),
        ]
    )


def show_panels(
    console: Console,
    panels: Sequence[tuple[str, RenderableType]],
    grid_width: int,
    ascii_only: bool = False,
) -> None:
    """Print titled grids: side by side in frames when a framed grid (`grid_width` + 4
    columns) fits the console, else one below the other under a title line, uncropped.
    ASCII style never uses frames."""
    if not ascii_only and grid_width + 4 <= console.width:
        console.print(Columns([Panel(body, title=title, expand=False) for title, body in panels]))
        return
    for title, body in panels:
        console.print(Text(f"-- {title} --" if ascii_only else title, style="bold"))
        console.print(body, crop=False, soft_wrap=True)
