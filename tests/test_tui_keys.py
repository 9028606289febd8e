"""The key tables of the step views: each key declared once (`StepView.KEYS`), and the guide's
key table naming exactly keys that the screens declare."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from lfdtui.tui.app import VIEWS
from lfdtui.tui.keys import EXPERIMENTER_KEY, HELP_KEY, QUIT_KEYS
from lfdtui.tui.screens.base import StepView
from lfdtui.tui.screens.demo import DemoView
from lfdtui.tui.screens.forms import ScaleFormView
from lfdtui.tui.screens.predict import PredictionView
from lfdtui.tui.screens.steps import (
    AfterTaskView,
    ConsentView,
    EndedView,
    InstructionsView,
    PerformanceView,
    TextView,
)
from lfdtui.tui.screens.trajectories import TrajectoryView

KEYS_PAGE = Path(__file__).resolve().parent.parent / "docs" / "guide" / "sessions.md"
"""The guide's page on running sessions, which holds the key table."""
GLOBAL_KEYS = (HELP_KEY, *QUIT_KEYS, EXPERIMENTER_KEY)

KEY_TABLE_ROWS: dict[str, tuple[type[StepView], ...]] = {
    "text screens": (TextView, InstructionsView, PerformanceView, ConsentView),
    "consent": (ConsentView,),
    "scales (demographics, survey)": (ScaleFormView,),
    "demonstration": (DemoView,),
    "explanation": (TrajectoryView,),
    "action prediction": (PredictionView,),
    "goal prediction": (PredictionView,),
    "after the task": (AfterTaskView,),
    "end of the session": (EndedView,),
    "everywhere": (),
}
"""Each row of the guide's key table -> the views whose keys it documents."""

WORDS = {
    "Enter": "enter",
    "Space": "space",
    "PgUp": "pageup",
    "PgDn": "pagedown",
    "Home": "home",
    "End": "end",
    "?": "question_mark",
    "←": "left",
    "→": "right",
    "↑": "up",
    "↓": "down",
}
"""How the guide writes a key -> its Textual name."""


def readme_rows() -> dict[str, str]:
    text = KEYS_PAGE.read_text(encoding="utf-8")
    table = text[text.index("| where | keys |") :].split("\n\n")[0]
    rows = {}
    for line in table.splitlines()[2:]:
        where, keys = line.strip("|").split("|", 1)
        rows[where.strip()] = keys
    return rows


def named_keys(row: str) -> set[str]:
    """The keys a key-table row names in backticks (an event or log field named there is not
    a key, and is left out)."""
    keys = set()
    for token in re.findall(r"`([^`]+)`", row):
        if token in ("continue", "consent", "shown_in_full: true"):
            continue
        if all(ch in "←→↑↓" for ch in token):
            keys |= {WORDS[ch] for ch in token}
        else:
            keys.add(WORDS.get(token, token))
    return keys


def test_the_documented_key_table_has_a_row_for_every_step_view():
    rows = readme_rows()
    assert set(rows) == set(KEY_TABLE_ROWS)
    documented = {view for views in KEY_TABLE_ROWS.values() for view in views}
    assert documented == {view for view in VIEWS if view.KEYS}


@pytest.mark.parametrize("where", sorted(KEY_TABLE_ROWS))
def test_every_key_the_readme_names_is_declared_by_its_screens(where):
    declared = {key for view in KEY_TABLE_ROWS[where] for row in view.KEYS for key in row.keys}
    if where == "everywhere":
        declared = set(GLOBAL_KEYS)
    named = named_keys(readme_rows()[where])
    assert named and named <= declared, (
        f"{where}: the key table names undeclared {named - declared}"
    )


@pytest.mark.parametrize(
    "view",
    sorted({v for vs in KEY_TABLE_ROWS.values() for v in vs}, key=lambda v: v.__name__),
    ids=lambda v: v.__name__,
)
def test_every_documented_key_of_a_screen_is_in_the_readme(view):
    rows = readme_rows()
    named = set().union(
        *(named_keys(rows[where]) for where, views in KEY_TABLE_ROWS.items() if view in views)
    )
    for row in view.KEYS:
        if row.keys and (row.hint or row.help):
            assert named & set(row.keys), (
                f"{view.__name__}: {row.id} ({row.keys}) not in the key table"
            )


def test_the_global_keys_are_all_in_the_readme():
    assert named_keys(readme_rows()["everywhere"]) == set(GLOBAL_KEYS)


@pytest.mark.parametrize("view", [v for v in VIEWS if v.KEYS], ids=lambda v: v.__name__)
def test_every_row_of_a_key_table_has_its_handler_its_conditions_and_its_own_id(view):
    for row in view.KEYS:
        if row.keys:
            assert callable(getattr(view, f"do_{row.id}", None)), f"{view.__name__}.do_{row.id}"
        for condition in (row.when, row.bar_when):
            if condition:
                assert hasattr(view, condition.lstrip("!")), f"{view.__name__}.{condition}"
    ids = [row.id for row in view.KEYS]
    assert len(ids) == len(set(ids))
