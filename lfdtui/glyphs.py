"""How the grid world looks, as plain data: the glyph of every cell kind, the colour of every
role, the legend. The app (`lfdtui.tui`) and the command line (`lfdtui.cli.render`) both draw
from here; nothing in it imports Textual or Rich.

Every cell kind differs by its glyph, not by colour alone (colour is lost with ``NO_COLOR``,
``TERM=dumb`` and often over SSH). The colours are the Okabe-Ito colour-blind-safe palette
(blue and green goals, orange robot).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Glyphs:
    """The characters of every cell kind and mark (each one column wide)."""

    wall: str
    free: str
    preferred: str
    non_preferred: str
    robot: str
    cursor: str
    target: str
    start: str
    fail: str  # a path (or a rollout) ends at no goal
    arrows: tuple[str, str, str, str]  # up, down, left, right (the ACTIONS order)
    separator: str  # between the parts of a title or status line
    shapes: dict  # role -> how a text names that glyph ("pentagon")
    to_preferred: str  # outcome: the rollout from a cell ends at the preferred goal
    to_non_preferred: str  # ... at the non-preferred goal (no goal: `fail`)
    bar: tuple[str, str]  # a progress bar's filled and empty cell
    pointer: str  # the selected item of a list
    spinner: str  # the frames of the 'robot is learning' spinner

    def arrow(self, action: str) -> str:
        return self.arrows[("up", "down", "left", "right").index(action)]

    def look(self, role: str, colour: bool) -> str:
        """How a text describes the glyph of `role`: 'a blue pentagon (⬟)', 'the letter P'."""
        glyph = {"preferred": self.preferred, "non_preferred": self.non_preferred}[role]
        shape = self.shapes[role]
        if shape == "letter":
            return f"the letter {glyph}" + (f", in {COLOUR_NAMES[role]}" if colour else "")
        return f"a {COLOUR_NAMES[role] + ' ' if colour else ''}{shape} ({glyph})"


UNICODE = Glyphs(
    wall="█",
    free="·",
    preferred="⬟",
    non_preferred="★",
    robot="●",
    cursor="◇",
    target="?",
    start="○",
    fail="✗",
    arrows=("↑", "↓", "←", "→"),
    separator="·",
    shapes={"preferred": "pentagon", "non_preferred": "star"},
    to_preferred="⬠",
    to_non_preferred="☆",
    bar=("█", "░"),
    pointer="▶",
    spinner="⠋⠙⠹⠸⠼⠴⠦⠧⠇⠏",
)
ASCII = Glyphs(
    wall="#",
    free=".",
    preferred="P",
    non_preferred="N",
    robot="@",
    cursor="+",
    target="?",
    start="o",
    fail="X",
    arrows=("^", "v", "<", ">"),
    separator="-",
    shapes={"preferred": "letter", "non_preferred": "letter"},
    to_preferred="p",
    to_non_preferred="n",
    bar=("#", "."),
    pointer=">",
    spinner="|/-\\",
)


def glyphs_for(ascii_only: bool) -> Glyphs:
    return ASCII if ascii_only else UNICODE


ROLES = (
    "wall",
    "free",
    "preferred",
    "non_preferred",
    "robot",
    "trail",
    "previous",
    "cursor",
    "target",
    "path-ok",
    "path-bad",
    "start",
)
"""Cell roles; the app has a ``grid--ROLE`` component class for each one's style."""

PALETTE = {
    "wall": "#8a8a8a",
    "free": "#6c6c6c",
    "preferred": "bold #3a86ff",  # blue (bright blue in 16 colours)
    "non_preferred": "bold #1a9850",  # green (green in 16 colours)
    "robot": "bold #e69f00",  # orange
    "trail": "#e69f00",
    "previous": "#8a6d2b",
    "cursor": "bold reverse #f0e442",  # yellow, reversed
    "target": "bold reverse #f0e442",
    "path-ok": "bold #f0e442",  # yellow
    "path-bad": "bold #d55e00",  # vermillion
    "start": "bold #cc79a7",  # reddish purple
}
"""Rich style of each role: the Okabe-Ito colour-blind-safe colours; every role also has its
own glyph, so nothing depends on colour."""
TILE_BACKGROUND = "#303030"
"""The background of a map cell drawn as a tile (a cell several characters large)."""
COLOUR_NAMES = {"preferred": "blue", "non_preferred": "green"}
"""The colours of PALETTE as a text names them (only when colours are shown)."""

KIND_ROLE = {
    "wall": "wall",
    "free": "free",
    "preferred": "preferred",
    "non_preferred": "non_preferred",
}
"""A map cell's kind (`GridMap.kind`, or 'wall') -> its role (a goal's role is spelt as its
kind and as the outcome it names; `role_text` writes it for a reader)."""
OUTCOME_ROLE = {"preferred": "preferred", "non_preferred": "non_preferred", "none": "path-bad"}
"""Where a rollout ends ('preferred', 'non_preferred', 'none') -> the role whose colour it takes."""


def role_text(role: str) -> str:
    """A role as a reader reads it: "non_preferred" -> "non-preferred"."""
    return role.replace("_", "-")


def legend(glyphs: Glyphs) -> list[tuple[str, str, str]]:
    """(glyph, role, meaning) of every glyph the app draws on a grid."""
    return [
        (glyphs.preferred, "preferred", f"{role_text('preferred')} goal"),
        (glyphs.non_preferred, "non_preferred", f"{role_text('non_preferred')} goal"),
        (glyphs.wall, "wall", "wall"),
        (glyphs.free, "free", "free cell"),
        (glyphs.robot, "robot", "the robot"),
        ("".join(glyphs.arrows), "trail", "the way the robot went"),
        (glyphs.cursor, "cursor", "cursor (choose a start)"),
        (glyphs.target, "target", "the cell asked about"),
        (glyphs.start, "start", "start of an example path"),
        (glyphs.fail, "path-bad", "an unsuccessful path ends"),
    ]
