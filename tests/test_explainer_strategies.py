"""The random and none explainers on a hand-checked map: random shows the robot's own
trajectories from uniformly drawn distinct starts with the robot's labels, none shows nothing."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from helpers import make_world
from lfdtui.cli.common import explainer_name
from lfdtui.errors import LfdError
from lfdtui.explain import summarise_rollouts
from lfdtui.explain.registry import EXPLAINER_NAMES, EXPLAINERS, check_explainer
from lfdtui.study.config import default_study
from lfdtui.study.engine import StudyEngine

UP, DOWN, LEFT, RIGHT = range(4)
# ..N    states 0 1 2(N)     0 -> 1 -> 0 (loop); 3 bumps the border; 4 -> 1 -> 0 -> 1;
# ...           3 4 5        5 -> N (not demonstrated); 6 -> 7 -> P and 7 -> P succeed
# ..P           6 7 8(P)
HAND_POLICY = np.array([RIGHT, LEFT, UP, LEFT, UP, UP, RIGHT, RIGHT, UP])
TERMINALS = frozenset({8})


def by_t_u(rollouts):
    return rollouts.successful


@pytest.fixture(scope="module")
def hand():
    world = make_world("..N\n...\n..P")
    return world, summarise_rollouts(world, HAND_POLICY, TERMINALS)


def shown(name, hand, k, seed, summary=None):
    world, own = hand
    return EXPLAINERS[name].sample(
        world, HAND_POLICY, own if summary is None else summary, TERMINALS, k, seed, 99, by_t_u
    )


def test_the_hand_robot_succeeds_from_two_of_seven_starts(hand):
    _, summary = hand
    assert summary.starts.tolist() == [0, 1, 3, 4, 5, 6, 7]
    assert summary.successful.tolist() == [False] * 5 + [True] * 2


@pytest.mark.parametrize(
    "seed, expected",
    [
        (0, [(4, (4, 1, 0, 1), False), (7, (7, 8), True), (5, (5, 2), False)]),
        (1, [(4, (4, 1, 0, 1), False), (3, (3,), False), (6, (6, 7, 8), True)]),
        (4, [(4, (4, 1, 0, 1), False), (7, (7, 8), True), (6, (6, 7, 8), True)]),
    ],
)
def test_random_shows_the_robots_rollouts_from_drawn_starts(hand, seed, expected):
    """The starts are numpy's draw without replacement from the seed, in the order drawn."""
    sample = shown("random", hand, 3, seed)
    assert [(t.start, t.states, t.successful) for t in sample] == expected
    draw = np.random.default_rng(seed).choice(hand[1].starts, size=3, replace=False)
    assert [t.start for t in sample] == draw.tolist()


def test_random_is_reproducible_and_its_starts_are_distinct(hand):
    for seed in range(20):
        sample = shown("random", hand, 5, seed)
        assert sample == shown("random", hand, 5, seed)
        assert len({t.start for t in sample}) == 5


def test_random_shows_every_start_once_when_k_exceeds_them(hand):
    assert sorted(t.start for t in shown("random", hand, 10, 1)) == [0, 1, 3, 4, 5, 6, 7]


def test_random_keeps_neither_the_success_ratio_nor_adaptives_selection(hand):
    """Adaptive shows 3 failures of this robot (ceil(3 * 5/7) = 3); random with seed 4 shows two
    successes, and over seeds random's successes vary."""
    assert [t.successful for t in shown("adaptive", hand, 3, 4)] == [False] * 3
    assert [t.start for t in shown("adaptive", hand, 3, 4)] == [4, 5, 3]
    assert [t.start for t in shown("random", hand, 3, 4)] == [4, 7, 6]
    assert {sum(t.successful for t in shown("random", hand, 3, s)) for s in range(10)} == {0, 1, 2}


def test_random_labels_follow_the_summary_it_is_given(hand):
    """The study's performance definition decides the labels (here: every start successful)."""
    _, summary = hand
    everyone = dataclasses.replace(summary, successful=np.ones_like(summary.successful))
    sample = shown("random", hand, 3, 0, everyone)
    assert [t.start for t in sample] == [4, 7, 5]
    assert all(t.successful for t in sample)


def test_none_shows_nothing(hand):
    assert shown("none", hand, 3, 0) == []


def test_only_the_sham_is_simulation_only_and_only_it_has_fixed_settings():
    assert EXPLAINER_NAMES == ("adaptive", "random", "none", "sham")
    assert {name: spec.simulation_only for name, spec in EXPLAINERS.items()} == {
        "adaptive": False,
        "random": False,
        "none": False,
        "sham": True,
    }
    assert {name: dict(spec.settings) for name, spec in EXPLAINERS.items()} == {
        "adaptive": {},
        "random": {},
        "none": {},
        "sham": {"regions": 4, "drift": 0.25, "max_decoys": 20},
    }


@pytest.mark.parametrize("name", ["random", "none"])
def test_a_person_and_a_simulation_may_use_random_and_none(name):
    assert check_explainer(name, simulated=False) == name
    assert explainer_name(name) == name
    assert StudyEngine(default_study(), "ef", 1, explainer=name).explainer is EXPLAINERS[name]


def test_the_cli_names_every_explainer_when_one_is_unknown():
    with pytest.raises(LfdError, match="adaptive, random, none, sham"):
        explainer_name("placebo")
