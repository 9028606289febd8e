"""The explainer registry and the sham control: the same counts and labels as the adaptive
explainer, trajectories of a decoy robot, refused for a person's session."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lfdtui.errors import LfdError
from lfdtui.explain import category_counts, summarise_rollouts
from lfdtui.explain.registry import EXPLAINERS, check_explainer
from lfdtui.explain.sham import MAX_DECOYS, decoy_policy
from lfdtui.sim.driving import greedy_action
from lfdtui.store.session import Session
from lfdtui.study.config import default_study
from lfdtui.study.engine import StudyEngine


def toward_nearest_goal(world) -> np.ndarray:
    """(S,) a robot that takes a shortest path to the nearest goal from everywhere."""
    distance = world.distances_to(list(world.map.goals))
    return np.array([greedy_action(world, s, distance) for s in range(world.n_states)])


def by_t_u(rollouts):
    return rollouts.successful


@pytest.fixture(scope="module")
def robot(default_world):
    policy = toward_nearest_goal(default_world)
    terminals = frozenset(int(g) for g in default_world.map.preferred)
    return policy, terminals, summarise_rollouts(default_world, policy, terminals)


def test_the_robot_of_the_fixture_fails_from_some_starts(default_world, robot):
    _, _, summary = robot
    assert 0 < summary.successful.sum() < len(summary.starts)


@pytest.mark.parametrize("seed", [1, 2, 3, 40])
def test_sham_shows_the_adaptive_counts_and_labels(default_world, robot, seed):
    policy, terminals, summary = robot
    args = (default_world, policy, summary, terminals, 5, seed, 1000 + seed, by_t_u)
    real = EXPLAINERS["adaptive"].sample(*args)
    sham = EXPLAINERS["sham"].sample(*args)
    assert [t.successful for t in sham] == [t.successful for t in real]
    assert len(sham) == 5


def test_sham_trajectories_are_the_decoys_not_the_robots(default_world, robot):
    """Every shown sham trajectory follows the participant's first decoy with enough
    successes and failures for the counts, labelled by the decoy's own rollout; at least one
    of them leaves the robot's policy."""
    policy, terminals, summary = robot
    sham = EXPLAINERS["sham"].sample(default_world, policy, summary, terminals, 5, 7, 99, by_t_u)
    good, bad = category_counts(int(summary.successful.sum()), int((~summary.successful).sum()), 5)
    for attempt in range(MAX_DECOYS):
        decoy = decoy_policy(default_world, np.random.default_rng([99, attempt]))
        decoy_rollouts = summarise_rollouts(default_world, decoy, terminals)
        if decoy_rollouts.successful.sum() >= good and (~decoy_rollouts.successful).sum() >= bad:
            break
    label = dict(
        zip(decoy_rollouts.starts.tolist(), decoy_rollouts.successful.tolist(), strict=True)
    )
    moves = default_world.next_state
    for t in sham:
        assert t.successful == label[t.start]
        assert all(moves[a, decoy[a]] == b for a, b in zip(t.states, t.states[1:], strict=False))
    assert any(
        moves[a, policy[a]] != b for t in sham for a, b in zip(t.states, t.states[1:], strict=False)
    )


def test_sham_is_reproducible_and_does_not_read_the_policy(default_world, robot):
    policy, terminals, summary = robot
    other = np.zeros_like(policy)
    first = EXPLAINERS["sham"].sample(default_world, policy, summary, terminals, 5, 3, 11, by_t_u)
    again = EXPLAINERS["sham"].sample(default_world, other, summary, terminals, 5, 3, 11, by_t_u)
    assert first == again


def test_the_engine_names_its_explainer_and_refuses_an_unknown_one():
    config = default_study()
    assert StudyEngine(config, "ef", 1).explainer is EXPLAINERS["adaptive"]
    assert StudyEngine(config, "ef", 1, explainer="sham").explainer is EXPLAINERS["sham"]
    with pytest.raises(KeyError):
        StudyEngine(config, "ef", 1, explainer="placebo")


def test_a_simulation_only_explainer_is_refused_for_a_person():
    assert check_explainer("sham", simulated=True) == "sham"
    assert check_explainer("adaptive", simulated=False) == "adaptive"
    with pytest.raises(ValueError, match="simulated participants only"):
        check_explainer("sham", simulated=False)
    with pytest.raises(ValueError, match="unknown explainer 'placebo'"):
        check_explainer("placebo", simulated=True)


def test_a_persons_session_with_the_sham_is_refused_before_anything_is_written(tmp_path):
    with pytest.raises(LfdError, match="simulated participants only"):
        Session.start(default_study(), tmp_path, "P01", "ef", seed=1, explainer="sham")
    assert list(tmp_path.iterdir()) == []


def test_adaptive_labels_follow_the_summary_it_is_given(default_world, robot):
    """The study's performance definition decides the labels (here: every start successful)."""
    policy, terminals, summary = robot
    everyone = dataclasses.replace(summary, successful=np.ones_like(summary.successful))
    shown = EXPLAINERS["adaptive"].sample(
        default_world, policy, everyone, terminals, 5, 1, 1, by_t_u
    )
    assert len(shown) == 5 and all(t.successful for t in shown)
