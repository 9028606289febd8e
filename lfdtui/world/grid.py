"""Map files: parsing, validation and the shipped maps.

A map is a text file, one character per cell: ``#`` wall, ``.`` free, ``P`` preferred goal,
``N`` non-preferred goal. Coordinates are ``(row, col)``, 0-based, row 0 at the top.
States are the non-wall cells, numbered in row-major order.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path

import numpy as np

from lfdtui.errors import MapError
from lfdtui.textfile import read_text_file

WALL, FREE, PREFERRED, NON_PREFERRED = "#", ".", "P", "N"
MAX_MAP_BYTES = 1 << 20
"""A map file larger than this is refused (1 MiB: a 1000 x 1000 grid)."""
MAX_MAP_STATES = 128 * 128
"""A map has at most this many non-wall cells (those of an open 128 x 128 world): a fit's
time and memory, `lfdtui study check`'s budget table and a learned record's line in the log
grow with them (a 128 x 128 world's record is about 1 MiB; the log reader takes 8 MiB)."""
MAP_CHARS = (WALL, FREE, PREFERRED, NON_PREFERRED)
ACTIONS = ("up", "down", "left", "right")
"""Absolute actions, in index order. This order is also the tie-break order everywhere."""
ACTION_DELTAS = ((-1, 0), (1, 0), (0, -1), (0, 1))
PERPENDICULAR = ((2, 3), (2, 3), (0, 1), (0, 1))
"""For each action index, the two perpendicular action indices a slip can produce."""

Cell = tuple[int, int]


def direction(a: Cell, b: Cell) -> str | None:
    """The action that moves from cell `a` to the neighbouring cell `b` ('up', 'down', 'left',
    'right'), or None when `b` is not one step from `a` (the same cell, or farther)."""
    delta = (b[0] - a[0], b[1] - a[1])
    return ACTIONS[ACTION_DELTAS.index(delta)] if delta in ACTION_DELTAS else None


@dataclass(frozen=True)
class GridMap:
    """A validated grid map.

    `grid` is a (rows, cols) array of the map characters; `state_of` maps a cell to its
    state index (-1 on walls); `cells` is the (S, 2) array of (row, col) per state.
    """

    name: str
    text: str
    grid: np.ndarray
    state_of: np.ndarray = field(repr=False)
    cells: np.ndarray = field(repr=False)
    preferred: tuple[int, ...]
    non_preferred: tuple[int, ...]

    @property
    def shape(self) -> tuple[int, int]:
        rows, cols = self.grid.shape
        return rows, cols

    @property
    def n_states(self) -> int:
        return len(self.cells)

    @property
    def goals(self) -> tuple[int, ...]:
        return self.preferred + self.non_preferred

    @cached_property
    def is_goal(self) -> np.ndarray:
        """(S,) bool: the state is a goal."""
        mask = np.zeros(self.n_states, dtype=bool)
        mask[list(self.goals)] = True
        return mask

    @property
    def start_states(self) -> np.ndarray:
        """Indices of the free non-goal states (where demonstrations and rollouts start)."""
        return np.flatnonzero(~self.is_goal)

    def state(self, cell: Sequence[int]) -> int:
        """State index of a (row, col) cell (a `Cell`, or a logged ``[row, col]``); raises
        ValueError on walls or outside the map."""
        r, c = cell
        rows, cols = self.shape
        if not (0 <= r < rows and 0 <= c < cols) or self.state_of[r, c] < 0:
            raise ValueError(f"cell {tuple(cell)} is not a free cell of map {self.name!r}")
        return int(self.state_of[r, c])

    def cell(self, state: int) -> Cell:
        return self._cell_tuples[state]

    @cached_property
    def _cell_tuples(self) -> list[Cell]:
        """`cells` as (row, col) tuples of ints: `cell` is asked thousands of times a session,
        where unpacking a NumPy row each time was a few microseconds."""
        return [(int(r), int(c)) for r, c in self.cells]

    def kind(self, state: int) -> str:
        """'preferred', 'non_preferred' or 'free'."""
        if state in self.preferred:
            return "preferred"
        if state in self.non_preferred:
            return "non_preferred"
        return "free"


def parse_map(text: str, source: str = "<map>") -> GridMap:
    """Parse and validate map text; raise MapError naming `source`, line and column.

    Rows are separated by ``\n`` (a ``\r`` before it is dropped): only those count as line
    breaks, as in an editor, so a stray form feed or ``\u2028`` is an unknown character at
    its own line and column rather than a hidden extra row.
    """
    lines = text.split("\n")
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise MapError(
            "the map is empty", where=source, hint="write one line per row using # . P N"
        )
    width = len(lines[0].rstrip("\r"))
    rows = []
    for line_no, raw in enumerate(lines, start=1):
        line = raw.rstrip("\r")
        if len(line) != width:
            # The column is the first cell that is missing (short row) or extra (long row).
            raise MapError(
                f"row has {len(line)} cells but the first row has {width}",
                where=f"{source}:{line_no}:{min(len(line), width) + 1}",
                hint="every row must have the same length; pad with # walls",
            )
        for col_no, ch in enumerate(line, start=1):
            if ch not in MAP_CHARS:
                raise MapError(
                    f"unknown character {ch!r}",
                    where=f"{source}:{line_no}:{col_no}",
                    hint="use # wall, . free, P preferred goal, N non-preferred goal",
                )
        rows.append(list(line))
    if width == 0:
        raise MapError("the first row is empty", where=f"{source}:1")
    grid = np.array(rows, dtype="<U1")
    open_mask = grid != WALL
    n_states = int(open_mask.sum())
    if n_states > MAX_MAP_STATES:
        raise MapError(
            f"the map has {n_states} cells that are not walls; a map has at most "
            f"{MAX_MAP_STATES} (a fit's time and memory grow with them)",
            where=source,
            hint="use a smaller map, or wall off part of it",
        )
    state_of = np.full(grid.shape, -1, dtype=np.int64)
    state_of[open_mask] = np.arange(n_states)
    cells = np.argwhere(open_mask).astype(np.int64)
    preferred = tuple(int(state_of[r, c]) for r, c in np.argwhere(grid == PREFERRED))
    non_preferred = tuple(int(state_of[r, c]) for r, c in np.argwhere(grid == NON_PREFERRED))
    if not preferred and not non_preferred:
        raise MapError(
            "the map has no goal",
            where=source,
            hint="mark at least one cell P (preferred) or N (non-preferred)",
        )
    if not (grid == FREE).any():
        raise MapError(
            "the map has no free cell",
            where=source,
            hint="mark the cells the robot may stand on with .",
        )
    _check_reachability(grid, source)
    name = Path(source).stem if source != "<map>" else "map"
    return GridMap(
        name,
        "\n".join("".join(r) for r in rows) + "\n",
        grid,
        state_of,
        cells,
        preferred,
        non_preferred,
    )


def _check_reachability(grid: np.ndarray, source: str) -> None:
    """Every free cell must reach a goal, and every goal be reached from a free cell."""
    rows, cols = grid.shape
    reaches = np.zeros(grid.shape, dtype=bool)
    queue: deque[tuple[int, int]] = deque()
    for r, c in np.argwhere((grid == PREFERRED) | (grid == NON_PREFERRED)):
        queue.append((int(r), int(c)))
    goal_reached_from_free = {cell: False for cell in queue}
    while queue:
        r, c = queue.popleft()
        for dr, dc in ACTION_DELTAS:
            nr, nc = r + dr, c + dc
            if 0 <= nr < rows and 0 <= nc < cols and grid[nr, nc] == FREE:
                if (r, c) in goal_reached_from_free:
                    goal_reached_from_free[(r, c)] = True
                if not reaches[nr, nc]:
                    reaches[nr, nc] = True
                    queue.append((nr, nc))
    for (r, c), ok in goal_reached_from_free.items():
        if not ok:
            raise MapError(
                f"goal {grid[r, c]} at (row {r}, col {c}) cannot be reached from any free cell",
                where=f"{source}:{r + 1}:{c + 1}",
                hint="put a free cell . next to it",
            )
    stranded = np.argwhere((grid == FREE) & ~reaches)
    if len(stranded):
        r, c = (int(x) for x in stranded[0])
        raise MapError(
            f"free cell (row {r}, col {c}) cannot reach any goal"
            + (f" ({len(stranded)} such cells)" if len(stranded) > 1 else ""),
            where=f"{source}:{r + 1}:{c + 1}",
            hint="open a path to a goal, or make the cell a wall #",
        )


def shipped_maps() -> dict[str, str]:
    """Name -> map text of every map packaged with lfdtui."""
    folder = resources.files("lfdtui.world") / "maps"
    return {
        entry.name.removesuffix(".txt"): entry.read_text(encoding="utf-8")
        for entry in sorted(folder.iterdir(), key=lambda e: e.name)
        if entry.name.endswith(".txt")
    }


def load_map(name_or_path: str | Path) -> GridMap:
    """Load a shipped map by name, or a map file by path."""
    text_by_name = shipped_maps()
    key = str(name_or_path)
    if key in text_by_name:
        return parse_map(text_by_name[key], source=f"{key}.txt")
    text = read_text_file(
        name_or_path,
        MAX_MAP_BYTES,
        MapError,
        "a map file",
        missing="no such map file or shipped map",
        missing_hint="shipped maps: " + ", ".join(text_by_name),
    )
    return parse_map(text, source=key)
