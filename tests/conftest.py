"""Shared helpers for the learning-core tests: tiny maps from text, demonstrations from cells."""

from __future__ import annotations

import pytest

from lfdtui.study.config import study_from_text
from lfdtui.world import ACTIONS, Demonstration, GridWorld, load_map, parse_map
from lfdtui.world.demos import check_demonstration


def make_world(text: str, slip: float = 0.2, source: str = "test.txt") -> GridWorld:
    """A GridWorld from map text (leading/trailing blank lines and indentation removed)."""
    lines = [line.strip() for line in text.strip("\n").splitlines()]
    return GridWorld(parse_map("\n".join(lines) + "\n", source=source), slip=slip)


def make_demo(world: GridWorld, cells: list[tuple[int, int]], actions: str | list[str]) -> Demonstration:
    """A checked demonstration from its (row, col) cells and action names (or initials u/d/l/r)."""
    if isinstance(actions, str):
        initials = {name[0]: name for name in ACTIONS}
        actions = [initials[ch] for ch in actions]
    demo = Demonstration(tuple(world.map.state(c) for c in cells),
                         tuple(ACTIONS.index(a) for a in actions))
    check_demonstration(world, demo, "test demo")
    return demo


@pytest.fixture(scope="session")
def default_world() -> GridWorld:
    return GridWorld(load_map("default"), slip=0.2)


SMALL_STUDY = """
[study]
animation = "none"
[demonstrations]
per_set = 2
[protocol]
max_sets = 2
min_sets = 2
"""
"""A quick study for app tests: two demonstrations per set, two sets, no animation."""


@pytest.fixture(scope="module")
def small_config():
    return study_from_text(SMALL_STUDY)
