"""Fixtures the tests share; the helper functions and classes are in helpers.py."""

from __future__ import annotations

import pytest

from helpers import SMALL_STUDY
from lfdtui.study.config import study_from_text
from lfdtui.world import GridWorld, load_map


@pytest.fixture(scope="session")
def default_world() -> GridWorld:
    return GridWorld(load_map("default"), slip=0.2)


@pytest.fixture(scope="module")
def small_config():
    return study_from_text(SMALL_STUDY)

