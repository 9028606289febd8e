"""The documentation's measured tables cannot go stale: the cheap pilot table is exactly what
its command prints today, and every measured table names its command and the commit it came
from. The tables live in the documentation site's pages (docs/), each between markers."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from lfdtui.analysis.pilot import pilot_markdown, pilot_rows
from lfdtui.sim.population import load_population
from lfdtui.study.config import default_study

DOCS = Path(__file__).resolve().parent.parent / "docs"
TABLES = {
    "pilot": "guide/piloting.md",
    "calibration": "paper/calibration.md",
    "power": "paper/power.md",
    "adaptive-vs-random": "../README.md",
}
"""Each measured table -> the page that holds it (relative to docs/; the README holds one)."""


def block(name: str) -> str:
    """The text between ``<!-- table NAME: begin -->`` and ``<!-- table NAME: end -->`` of
    the table's page."""
    match = re.search(
        rf"<!-- table {name}: begin -->\n(.*?)<!-- table {name}: end -->",
        (DOCS / TABLES[name]).read_text(encoding="utf-8"),
        re.S,
    )
    assert match, f"docs/{TABLES[name]} has no {name} table markers"
    return match.group(1)


@pytest.mark.parametrize("name", TABLES)
def test_every_measured_table_names_its_command_and_commit(name):
    text = block(name)
    assert re.search(r"`(lfdtui|python -m lfdtui) [^`]+`", text), name
    assert re.search(r"commit `[0-9a-f]{7,40}`", text), name


def test_the_pilot_table_is_what_its_command_prints():
    text = block("pilot")
    command = re.search(r"`lfdtui population pilot default --n (\d+) --seed (\d+)`", text)
    assert command, "the pilot table names its command"
    n, seed = int(command.group(1)), int(command.group(2))
    table = "\n".join(line for line in text.splitlines() if line.startswith("|"))
    assert table == pilot_markdown(pilot_rows(default_study(), load_population(None), n, seed))
