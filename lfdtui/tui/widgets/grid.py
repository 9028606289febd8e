"""The grid world drawn as characters, line by line (`render_line` -> `Strip`), no widget per cell.

Every cell kind differs by its glyph, not by colour alone; the glyphs and the palette are
`lfdtui.glyphs`, whose colours become the ``grid--*`` component classes.

A cell is a block `scale` rows tall and twice that many columns wide (terminal cells are about
twice as tall as wide, so the block is about square), as large as the widget holds: two
columns and one row (glyph and a space) where the map just fits, more in a larger terminal
or browser window; one column when even that does not fit. The glyph is drawn near the
block's middle, in the role's style; in a block of two rows or more the cell is a tile
(a faint background, one column and one row of gap to the next) whose whole area takes the
role's style (the cursor is a solid highlight); walls fill their whole block, gap included,
so that they join up. A map larger than the widget is shown through a window that scrolls to keep
the focus cell (robot, cursor, highlighted cell) in view with a margin.
"""

from __future__ import annotations

from collections.abc import Sequence

from rich.segment import Segment
from rich.style import Style
from textual.strip import Strip
from textual.widget import Widget

from lfdtui.glyphs import ASCII, KIND_ROLE, PALETTE, ROLES, TILE_BACKGROUND, UNICODE, Glyphs
from lfdtui.world.grid import GridMap, direction

Cell = tuple[int, int]


def as_cell(cell: Sequence[int]) -> Cell:
    """A cell as a (row, col) tuple (from a logged ``[row, col]`` list, say)."""
    row, col = cell
    return (row, col)


__all__ = ["ASCII", "PALETTE", "ROLES", "UNICODE", "Glyphs", "GridView", "cell_kind"]
"""(The glyphs and the palette are re-exported from `lfdtui.glyphs`, their home.)"""


def cell_kind(grid_map: GridMap, cell: Cell) -> str:
    """'wall', 'free', 'preferred' or 'non_preferred' (through GridMap's public methods)."""
    try:
        state = grid_map.state(as_cell(cell))
    except ValueError:
        return "wall"
    return grid_map.kind(state)


def trail_marks(cells: list[Cell], glyphs: Glyphs, role: str) -> dict[Cell, tuple[str, str]]:
    """An arrow on each cell of a path, pointing the way the robot went from it."""
    marks = {}
    for a, b in zip(cells, cells[1:], strict=False):
        way = direction(a, b)
        if way is not None:
            marks[as_cell(a)] = (glyphs.arrow(way), role)
    return marks


def _css(style: str) -> str:
    """A rich style string ('bold reverse #rrggbb') as Textual CSS declarations."""
    words = style.split()
    colour = next((w for w in words if w.startswith("#")), None)
    flags = [w for w in words if not w.startswith("#")]
    out = []
    if colour:
        out.append(f"color: {colour};")
    if flags:
        out.append(f"text-style: {' '.join(flags)};")
    return " ".join(out)


class GridView(Widget):
    """A grid map with marks (overlays) on some cells."""

    COMPONENT_CLASSES = {f"grid--{role}" for role in ROLES} | {"grid--tile"}
    DEFAULT_CSS = (
        "GridView { width: 1fr; height: 1fr; }\n"
        f"GridView > .grid--tile {{ background: {TILE_BACKGROUND}; }}\n"
        + "\n".join(
            f"GridView > .grid--{role} {{ {_css(style)} }}" for role, style in PALETTE.items()
        )
    )

    def __init__(
        self,
        grid_map: GridMap,
        glyphs: Glyphs,
        *,
        id: str | None = None,
        classes: str | None = None,
    ):
        super().__init__(id=id, classes=classes)
        self.grid_map = grid_map
        self.glyphs = glyphs
        self.marks: dict[Cell, tuple[str, str]] = {}
        self.focus_cell: Cell | None = None
        self._origin = (0, 0)  # top-left map cell shown when the map is scrolled
        self._viewport_key: tuple | None = None
        self._layout = (2, 1, 0, 0)  # cell width, cell height, left pad, top pad
        rows = grid_map.shape[0]
        self._base = [
            [self._base_cell(r, c) for c in range(grid_map.shape[1])] for r in range(rows)
        ]

    # ------------------------------------------------------------------ content
    def _base_cell(self, r: int, c: int) -> tuple[str, str]:
        role = KIND_ROLE[cell_kind(self.grid_map, (r, c))]
        glyph = {
            "wall": self.glyphs.wall,
            "free": self.glyphs.free,
            "preferred": self.glyphs.preferred,
            "non_preferred": self.glyphs.non_preferred,
        }[role]
        return glyph, role

    def show(self, marks: dict[Cell, tuple[str, str]], focus: Cell | None = None) -> None:
        """Replace the marks ({cell: (glyph, role)}) and the cell to keep in view; redraw."""
        self.marks = {as_cell(cell): mark for cell, mark in marks.items()}
        self.focus_cell = as_cell(focus) if focus is not None else None
        self.refresh()

    def cell_at(self, cell: Cell) -> tuple[str, str]:
        """The (glyph, role) drawn at a map cell."""
        r, c = cell
        return self.marks.get((r, c), self._base[r][c])

    # ----------------------------------------------------------------- viewport
    def _viewport(self) -> tuple[int, int, int, int, int, int]:
        """(cell width, cell height, left pad, top pad, first row, first col), in terminal
        cells, for the current size and focus."""
        width, height = self.size.width, self.size.height
        key = (width, height, self.focus_cell)
        if key == self._viewport_key:
            return (*self._layout, *self._origin)
        rows, cols = self.grid_map.shape
        cell_h, cell_w = cell_size(rows, cols, width, height)
        row0, col0 = self._origin
        row0 = _follow(
            row0, rows, max(1, height // cell_h), self.focus_cell[0] if self.focus_cell else None
        )
        col0 = _follow(
            col0, cols, max(1, width // cell_w), self.focus_cell[1] if self.focus_cell else None
        )
        pad_left = max(0, (width - cols * cell_w) // 2)
        pad_top = max(0, (height - rows * cell_h) // 2)
        self._layout = (cell_w, cell_h, pad_left, pad_top)
        self._origin = (row0, col0)
        self._viewport_key = key
        return cell_w, cell_h, pad_left, pad_top, row0, col0

    def _cell_style(self, role: str, tiled: bool) -> Style:
        """The style of a cell of `role`; a tile (a large cell) also gets the tile background."""
        style = self.get_component_rich_style(f"grid--{role}")
        if tiled and role != "wall":
            style += Style(bgcolor=self.get_component_rich_style("grid--tile").bgcolor)
        return style

    @property
    def cell_size(self) -> tuple[int, int]:
        """(rows, columns) of the terminal that one map cell takes now."""
        cell_w, cell_h = self._viewport()[:2]
        return cell_h, cell_w

    @property
    def window(self) -> tuple[int, int, int, int]:
        """(first row, first col, rows shown, cols shown) of the map in view."""
        cell_w, cell_h, _, _, row0, col0 = self._viewport()
        rows, cols = self.grid_map.shape
        return (
            row0,
            col0,
            min(rows - row0, self.size.height // cell_h),
            min(cols - col0, self.size.width // cell_w),
        )

    def render_line(self, y: int) -> Strip:
        width = self.size.width
        cell_w, cell_h, pad_left, pad_top, row0, col0 = self._viewport()
        rows, cols = self.grid_map.shape
        blank = self.rich_style
        if y < pad_top:
            return Strip.blank(width, blank)
        r, line = divmod(y - pad_top, cell_h)
        r += row0
        if not 0 <= r < rows:
            return Strip.blank(width, blank)
        tiled = cell_h > 1  # a tile with a gap of one column and one row
        tile_w, tile_h = (cell_w - 1, cell_h - 1) if tiled else (cell_w, cell_h)
        glyph_line, glyph_col = (tile_h - 1) // 2, (tile_w - 1) // 2
        segments: list[Segment] = []
        if pad_left:
            segments.append(Segment(" " * pad_left, blank))
        used = pad_left
        styles: dict[str, Style] = {}
        for c in range(col0, cols):
            if used + cell_w > width:
                break
            glyph, role = self.cell_at((r, c))
            style = styles.get(role)
            if style is None:
                style = styles[role] = self._cell_style(role, tiled)
            if role == "wall" and cell_w > 1:  # walls join up: no gap between them
                segments.append(Segment(glyph * cell_w, style))
                used += cell_w
                continue
            if line >= tile_h:
                segments.append(Segment(" " * cell_w, blank))
                used += cell_w
                continue
            if line == glyph_line:
                text = " " * glyph_col + glyph + " " * (tile_w - glyph_col - 1)
            else:
                text = " " * tile_w
            segments.append(Segment(text, style))
            if tiled:
                segments.append(Segment(" ", blank))
            used += cell_w
        if used < width:
            segments.append(Segment(" " * (width - used), blank))
        return Strip(segments, width)


def cell_size(rows: int, cols: int, width: int, height: int) -> tuple[int, int]:
    """(rows, columns) of the terminal one cell of a `rows` x `cols` map takes in a
    `width` x `height` area: the largest block `scale` rows by 2 * `scale` columns with which
    the whole map fits, at least 1 by 2; 1 by 1 when the map is wider than half the area."""
    if cols * 2 > width:
        return 1, 1
    scale = max(1, min(height // max(1, rows), width // (2 * cols)))
    return scale, 2 * scale


def _follow(origin: int, total: int, shown: int, focus: int | None, margin: int = 2) -> int:
    """The first index of a window of `shown` over `total` that keeps `focus` in view."""
    if total <= shown:
        return 0
    margin = min(margin, max(0, (shown - 1) // 2))
    if focus is not None:
        if focus < origin + margin:
            origin = focus - margin
        elif focus > origin + shown - 1 - margin:
            origin = focus - shown + 1 + margin
    return max(0, min(origin, total - shown))
