"""The grid world drawn as characters, line by line (`render_line` -> `Strip`), no widget per cell.

Every cell kind differs by its glyph, not by colour alone (colour is lost with ``NO_COLOR``,
``TERM=dumb`` and often over SSH); colours come from the ``grid--*`` component classes in
``app.tcss`` (a colour-blind-safe palette: blue and green goals, orange robot).

A cell is two columns wide when the map fits the widget (glyph and a space; walls are a solid
block), else one column. A map larger than the widget is shown through a window that scrolls
to keep the focus cell (robot, cursor, highlighted cell) in view with a margin.
"""

from __future__ import annotations

from dataclasses import dataclass

from rich.segment import Segment
from rich.style import Style
from textual.strip import Strip
from textual.widget import Widget

from lfdtui.world.grid import GridMap

Cell = tuple[int, int]


@dataclass(frozen=True)
class Glyphs:
    """The characters of every cell kind (each one column wide)."""

    wall: str
    free: str
    preferred: str
    non_preferred: str
    robot: str
    cursor: str
    target: str
    start: str
    fail: str
    arrows: tuple[str, str, str, str]  # up, down, left, right (the ACTIONS order)
    separator: str                     # between the parts of a title or status line
    shapes: dict                       # role -> how a text names that glyph ("pentagon")

    def arrow(self, action: str) -> str:
        return self.arrows[("up", "down", "left", "right").index(action)]

    def look(self, role: str, colour: bool) -> str:
        """How a text describes the glyph of `role`: 'a blue pentagon (⬟)', 'the letter P'."""
        glyph = {"preferred": self.preferred, "non-preferred": self.non_preferred}[role]
        shape = self.shapes[role]
        if shape == "letter":
            return f"the letter {glyph}" + (f", in {COLOUR_NAMES[role]}" if colour else "")
        return f"a {COLOUR_NAMES[role] + ' ' if colour else ''}{shape} ({glyph})"


UNICODE = Glyphs(wall="█", free="·", preferred="⬟", non_preferred="★", robot="●", cursor="◇",
                 target="?", start="○", fail="✗", arrows=("↑", "↓", "←", "→"), separator="·",
                 shapes={"preferred": "pentagon", "non-preferred": "star"})
ASCII = Glyphs(wall="#", free=".", preferred="P", non_preferred="N", robot="@", cursor="+",
               target="?", start="o", fail="X", arrows=("^", "v", "<", ">"), separator="-",
               shapes={"preferred": "letter", "non-preferred": "letter"})


def glyphs_for(ascii_only: bool) -> Glyphs:
    return ASCII if ascii_only else UNICODE


ROLES = ("wall", "free", "preferred", "non-preferred", "robot", "trail", "previous", "cursor",
         "target", "path-ok", "path-bad", "start")
"""Cell roles; each has a ``grid--ROLE`` component class for its style."""

PALETTE = {
    "wall": "#8a8a8a",
    "free": "#6c6c6c",
    "preferred": "bold #3a86ff",       # blue (bright blue in 16 colours)
    "non-preferred": "bold #1a9850",   # green (green in 16 colours)
    "robot": "bold #e69f00",           # orange
    "trail": "#e69f00",
    "previous": "#8a6d2b",
    "cursor": "bold reverse #f0e442",  # yellow, reversed
    "target": "bold reverse #f0e442",
    "path-ok": "bold #f0e442",         # yellow
    "path-bad": "bold #d55e00",        # vermillion
    "start": "bold #cc79a7",           # reddish purple
}
"""Rich style of each role: the Okabe-Ito colour-blind-safe colours; every role also has its
own glyph, so nothing depends on colour."""
COLOUR_NAMES = {"preferred": "blue", "non-preferred": "green"}
"""The colours of PALETTE as a text names them (only when colours are shown)."""

def cell_kind(grid_map: GridMap, cell: Cell) -> str:
    """'wall', 'free', 'preferred' or 'non_preferred' (through GridMap's public methods)."""
    try:
        state = grid_map.state(tuple(cell))
    except ValueError:
        return "wall"
    return grid_map.kind(state)


KIND_ROLE = {"wall": "wall", "free": "free", "preferred": "preferred",
             "non_preferred": "non-preferred"}


def legend(glyphs: Glyphs) -> list[tuple[str, str, str]]:
    """(glyph, role, meaning) of every glyph the app draws on a grid."""
    return [
        (glyphs.preferred, "preferred", "preferred goal"),
        (glyphs.non_preferred, "non-preferred", "non-preferred goal"),
        (glyphs.wall, "wall", "wall"),
        (glyphs.free, "free", "free cell"),
        (glyphs.robot, "robot", "the robot"),
        ("".join(glyphs.arrows), "trail", "the way the robot went"),
        (glyphs.cursor, "cursor", "cursor (choose a start)"),
        (glyphs.target, "target", "the cell asked about"),
        (glyphs.start, "start", "start of an example path"),
        (glyphs.fail, "path-bad", "an unsuccessful path ends"),
    ]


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

    COMPONENT_CLASSES = {f"grid--{role}" for role in ROLES}
    DEFAULT_CSS = "GridView { width: 1fr; height: 1fr; }\n" + "\n".join(
        f"GridView > .grid--{role} {{ {_css(style)} }}" for role, style in PALETTE.items())

    def __init__(self, grid_map: GridMap, glyphs: Glyphs, *, id: str | None = None,
                 classes: str | None = None):
        super().__init__(id=id, classes=classes)
        self.grid_map = grid_map
        self.glyphs = glyphs
        self.marks: dict[Cell, tuple[str, str]] = {}
        self.focus_cell: Cell | None = None
        self._origin = (0, 0)            # top-left map cell shown when the map is scrolled
        self._viewport_key: tuple | None = None
        self._layout = (2, 0, 0)          # cell width, left padding, top padding
        rows = grid_map.shape[0]
        self._base = [[self._base_cell(r, c) for c in range(grid_map.shape[1])] for r in range(rows)]

    # ------------------------------------------------------------------ content
    def _base_cell(self, r: int, c: int) -> tuple[str, str]:
        role = KIND_ROLE[cell_kind(self.grid_map, (r, c))]
        glyph = {"wall": self.glyphs.wall, "free": self.glyphs.free,
                 "preferred": self.glyphs.preferred,
                 "non-preferred": self.glyphs.non_preferred}[role]
        return glyph, role

    def show(self, marks: dict[Cell, tuple[str, str]], focus: Cell | None = None) -> None:
        """Replace the marks ({cell: (glyph, role)}) and the cell to keep in view; redraw."""
        self.marks = {tuple(cell): mark for cell, mark in marks.items()}
        self.focus_cell = tuple(focus) if focus is not None else None
        self.refresh()

    def cell_at(self, cell: Cell) -> tuple[str, str]:
        """The (glyph, role) drawn at a map cell."""
        r, c = cell
        return self.marks.get((r, c), self._base[r][c])

    def plain_lines(self) -> list[str]:
        """The whole map as drawn, one character per cell, without styles or scrolling."""
        rows, cols = self.grid_map.shape
        return ["".join(self.cell_at((r, c))[0] for c in range(cols)) for r in range(rows)]

    # ----------------------------------------------------------------- viewport
    def _viewport(self) -> tuple[int, int, int, int, int]:
        """(cell width, left pad, top pad, first row, first col) for the current size and focus."""
        width, height = self.size.width, self.size.height
        key = (width, height, self.focus_cell)
        if key == self._viewport_key:
            return (*self._layout, *self._origin)
        rows, cols = self.grid_map.shape
        cell_w = 2 if cols * 2 <= width else 1
        row0, col0 = self._origin
        row0 = _follow(row0, rows, height, self.focus_cell[0] if self.focus_cell else None)
        col0 = _follow(col0, cols, max(1, width // cell_w),
                       self.focus_cell[1] if self.focus_cell else None)
        pad_left = max(0, (width - cols * cell_w) // 2)
        pad_top = max(0, (height - rows) // 2)
        self._layout = (cell_w, pad_left, pad_top)
        self._origin = (row0, col0)
        self._viewport_key = key
        return cell_w, pad_left, pad_top, row0, col0

    @property
    def window(self) -> tuple[int, int, int, int]:
        """(first row, first col, rows shown, cols shown) of the map in view."""
        cell_w, _, _, row0, col0 = self._viewport()
        rows, cols = self.grid_map.shape
        return (row0, col0, min(rows - row0, self.size.height),
                min(cols - col0, self.size.width // cell_w))

    def render_line(self, y: int) -> Strip:
        width = self.size.width
        cell_w, pad_left, pad_top, row0, col0 = self._viewport()
        r = y - pad_top + row0
        rows, cols = self.grid_map.shape
        blank = self.rich_style
        if not 0 <= r < rows or y < pad_top:
            return Strip.blank(width, blank)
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
                style = styles[role] = self.get_component_rich_style(f"grid--{role}")
            text = glyph * 2 if (cell_w == 2 and role == "wall") else glyph.ljust(cell_w)
            segments.append(Segment(text, style))
            used += cell_w
        if used < width:
            segments.append(Segment(" " * (width - used), blank))
        return Strip(segments, width)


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
