"""Fixtures the tests share (the helper functions and classes are in helpers.py), and the
signal dispositions every child process of the tests starts with."""

from __future__ import annotations

import pytest

from helpers import SMALL_STUDY, children_start_with_default_signals
from lfdtui.study.config import study_from_text
from lfdtui.world import GridWorld, load_map


def pytest_configure(config):
    """Compile the learner's loops once before any test (a fresh checkout has no cache yet:
    the compiler's seconds would otherwise land inside whichever test fits first, e.g. one
    that waits for a screen in a real terminal). Under xdist the controller does it and the
    workers load the cache."""
    if not hasattr(config, "workerinput"):
        from lfdtui.learn.kernels import compile_kernels

        compile_kernels()

children_start_with_default_signals()   # before any test starts a child


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The modules with a test marked `slow` first, each module's tests still together and in
    their order. Under xdist (`--dist loadfile --no-loadscope-reorder`, pyproject.toml) a
    module is one unit of work, handed out in this order: the longest start at once rather
    than last, with the rest of the suite spread over the other workers meanwhile."""
    slow = {item.path for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.path not in slow)   # stable: the order within is kept


@pytest.fixture(scope="session")
def default_world() -> GridWorld:
    return GridWorld(load_map("default"), slip=0.2)


@pytest.fixture(scope="module")
def small_config():
    return study_from_text(SMALL_STUDY)

