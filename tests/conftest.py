"""Fixtures the tests share (the helper functions and classes are in helpers.py), and the
signal dispositions every child process of the tests starts with."""

from __future__ import annotations

from pathlib import Path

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


children_start_with_default_signals()  # before any test starts a child


UNIT_MODULES = frozenset(
    {
        "test_analysis_aliases.py",
        "test_analysis_distributions.py",
        "test_analysis_drawing.py",
        "test_analysis_metrics.py",
        "test_analysis_stats.py",
        "test_assignment.py",
        "test_budget.py",
        "test_calibration.py",
        "test_declared_dependencies.py",
        "test_dynamics.py",
        "test_explain.py",
        "test_explainers.py",
        "test_figures.py",
        "test_fuzz_parsers.py",
        "test_layers.py",
        "test_learners.py",
        "test_maps.py",
        "test_paper_stats.py",
        "test_private_apis.py",
        "test_properties.py",
        "test_session_log.py",
        "test_study_config.py",
        "test_summary_golden.py",
        "test_teacher_reading.py",
        "test_tui_keys.py",
    }
)
"""The modules of the `unit` tier (`pytest -m unit`): pure logic, in this process only -- no
child process, no Textual app run, no whole session but a short one in memory. A module
belongs whole or not at all, so a test that needs a process lives in another module."""


@pytest.hookimpl(tryfirst=True)  # before `-m` deselects by marker
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark the tests of `UNIT_MODULES` `unit`; then put the modules with a test marked `slow`
    first, each module's tests still together and in their order. Under xdist (`--dist
    loadfile --no-loadscope-reorder`, pyproject.toml) a module is one unit of work, handed out
    in this order: the longest start at once rather than last, with the rest of the suite
    spread over the other workers meanwhile."""
    missing = UNIT_MODULES - {path.name for path in Path(__file__).parent.glob("test_*.py")}
    if missing:
        raise pytest.UsageError(f"conftest.py: UNIT_MODULES names no such file: {sorted(missing)}")
    for item in items:
        if item.path.name in UNIT_MODULES:
            item.add_marker(pytest.mark.unit)
    slow = {item.path for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.path not in slow)  # stable: the order within is kept


@pytest.fixture(scope="session")
def default_world() -> GridWorld:
    return GridWorld(load_map("default"), slip=0.2)


@pytest.fixture(scope="module")
def small_config():
    return study_from_text(SMALL_STUDY)
