"""Key names of the app, in one place: the views, the help screen and the pilot use them.

Only keys that survive SSH, tmux and slow links are bound for the participant: arrows,
letters, digits, Enter and Space. Escape is detected by timeout (an arrow key can arrive as
a lone Escape over a slow link), so it only ever closes a dialog without doing anything.
"""

from __future__ import annotations

from lfdtui.study.vocab import SCALE
from lfdtui.world import ACTIONS

DIRECTION_KEYS: dict[str, str] = {
    "up": "up",
    "down": "down",
    "left": "left",
    "right": "right",
    "w": "up",
    "s": "down",
    "a": "left",
    "d": "right",
    "k": "up",
    "j": "down",
    "h": "left",
    "l": "right",
}
"""Key -> action: arrows, with WASD and hjkl (vi) as aliases."""

ACTION_KEY = {action: action for action in ACTIONS}
"""Action -> the key the pilot presses for it (the arrow key of the same name)."""

CERTAINTY_KEYS = {str(n): n for n in SCALE}
"""Digit key -> rating on a 7-point scale."""
CERTAINTY_KEY = {rating: key for key, rating in CERTAINTY_KEYS.items()}

GOAL_KEYS = {"p": "preferred", "n": "non_preferred", "x": "none"}
"""Goal-prediction answers: p = preferred goal, n = non-preferred goal, x = no goal."""
GOAL_KEY = {answer: key for key, answer in GOAL_KEYS.items()}

ENTER, SPACE = "enter", "space"
QUIT_KEYS = ("ctrl+q", "ctrl+c")
EXPERIMENTER_KEY = "ctrl+e"
"""Experimenter controls. ctrl+e passes through tmux (prefix ctrl+b) and screen (ctrl+a)."""
EXPERIMENTER_CHOICES = {"pause": "p", "abort": "a"}
"""The experimenter menu's keys."""
YES, NO = "y", "n"
"""A confirmation's keys (Escape also says no)."""
HELP_KEY = "question_mark"

SCROLL_KEYS = {
    "up": -1,
    "down": 1,
    "pageup": -10,
    "pagedown": 10,
    "k": -1,
    "j": 1,
    "home": None,
    "end": None,
}
"""Key -> rows a text scrolls by (None: to its start / end)."""

KEY_TEXTS = {
    "arrows": ("←↑↓→", "arrows"),
    "updown": ("↑↓", "up/down"),
    "leftright": ("←→", "left/right"),
    "left": ("←", "left"),
    "right": ("→", "right"),
}
"""How hints write some keys, {name: (unicode, ascii)}: a label "{arrows}" becomes "←↑↓→"."""


def key_text(label: str, ascii_only: bool) -> str:
    """A key label with its "{name}" fields written as this drawing writes them."""
    return label.format(**{name: texts[ascii_only] for name, texts in KEY_TEXTS.items()})


def arrows(ascii_only: bool) -> str:
    return key_text("{arrows}", ascii_only)
