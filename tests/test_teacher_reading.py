"""The adaptive teacher reads what the explanations show: it re-teaches where the shown
robot contradicts its demonstrations, explores shown failures away from them, and trusts
explanations less when they contradict it or did not help. The null teacher reads nothing."""

from __future__ import annotations

import numpy as np
import pytest

from lfdtui.sim.models import AdaptiveTeacher, NullTeacher
from lfdtui.study.config import default_study
from lfdtui.study.engine import StudyEngine
from lfdtui.study.steps import PerformanceInfo, Step
from lfdtui.study.vocab import StepName


@pytest.fixture()
def engine():
    return StudyEngine(default_study(), "ef", 1)


def taught(engine, teacher, cells, goal="preferred"):
    """Pretend the teacher demonstrated through `cells` toward `goal`."""
    world = engine.world
    distance = teacher._distance(world, goal)
    for cell in cells:
        state = world.map.state(cell)
        teacher.demonstrated[state] = int(
            np.argmin(
                np.where(
                    distance[world.next_state[state]] < 0, 99, distance[world.next_state[state]]
                )
            )
        )
        teacher.demo_goal[state] = goal


def shown(cells, successful, end_reason="goal"):
    return {
        "start": list(cells[0]),
        "states": [list(c) for c in cells],
        "successful": successful,
        "end_reason": end_reason,
    }


def make_teacher():
    return AdaptiveTeacher(np.random.default_rng(0), {"uptake": 1.0})


def test_a_failure_far_from_its_demonstrations_is_explored(engine):
    teacher = make_teacher()
    taught(engine, teacher, [(4, 10), (3, 10)])
    far = [(8, 2), (8, 3), (8, 4)]  # near the non-preferred goal, nothing taught there
    teacher._see_trajectories(engine, [shown(far, False, "loop")])
    assert teacher.lessons == [engine.world.map.state((8, 2))]
    assert teacher.strikes == 0 and teacher.trust == 1.0


def test_a_robot_moving_away_where_it_was_taught_is_retaught_first(engine):
    """(4, 10) was taught toward the preferred goal at (3, 10); the shown robot goes down."""
    teacher = make_teacher()
    taught(engine, teacher, [(4, 10)])
    wrong = [(4, 10), (5, 10), (6, 10)]
    far = [(8, 2), (8, 3), (8, 4)]
    teacher._see_trajectories(engine, [shown(far, False, "loop"), shown(wrong, False, "stuck")])
    assert teacher.lessons == [engine.world.map.state((4, 10))]
    assert teacher.strikes == 1 and teacher.trust == 0.5


def test_a_robot_moving_away_beside_where_it_was_taught_is_a_contradiction(engine):
    """(5, 10) is next to (4, 10), taught toward the preferred goal at (3, 10); a robot that
    goes down from there does not do what it was taught beside it. Two moves away is not
    judged."""
    teacher = make_teacher()
    taught(engine, teacher, [(4, 10)])
    teacher._see_trajectories(engine, [shown([(6, 10), (6, 9)], True)])
    assert teacher.strikes == 0
    teacher._see_trajectories(engine, [shown([(5, 10), (6, 10)], True)])
    assert teacher.lessons == [engine.world.map.state((5, 10))]
    assert teacher.strikes == 1


def test_each_strike_halves_the_trust(engine):
    teacher = make_teacher()
    assert [teacher.trust for teacher.strikes in range(4)] == [1.0, 0.5, 0.25, 0.125]


def test_a_failure_beside_its_demonstrations_is_retaught_not_explored(engine):
    """A failure passing next to a taught cell is re-taught, and then nothing is explored;
    one two moves away is explored with the other far one."""
    teacher = make_teacher()
    taught(engine, teacher, [(4, 10)])
    state = engine.world.map.state
    far = shown([(8, 2), (8, 3), (8, 4)], False, "loop")
    two_away = shown([(6, 10), (6, 9), (6, 8)], False, "stuck")
    next_to = shown([(5, 10), (6, 10)], False, "stuck")
    teacher._see_trajectories(engine, [far, two_away])
    assert teacher.lessons == [state((8, 2)), state((6, 10))]
    teacher._see_trajectories(engine, [far, next_to])
    assert teacher.lessons == [state((5, 10))]


def test_successful_trajectories_that_agree_teach_nothing(engine):
    teacher = make_teacher()
    taught(engine, teacher, [(4, 10)])
    right = [(4, 10), (3, 10)]
    teacher._see_trajectories(engine, [shown(right, True)])
    assert teacher.lessons == [] and teacher.strikes == 0


def test_following_a_lesson_that_did_not_raise_performance_is_a_strike(engine):
    teacher = make_teacher()
    teacher._followed, teacher._performance_before = True, 0.4
    teacher.last_performance = 0.4
    teacher._observed_step = None
    engine.step = Step(
        StepName.PERFORMANCE,
        PerformanceInfo(
            set=1,
            history=({"performance": 0.4},),
            threshold=0.8,
            task_ended=False,
            threshold_reached=False,
            min_sets=1,
            performance_definition="t_u",
        ),
    )
    teacher._observe(engine)
    assert teacher.strikes == 1 and not teacher._followed


def test_the_null_teacher_takes_in_nothing(engine):
    teacher = NullTeacher(np.random.default_rng(0))
    teacher._see_trajectories(engine, [shown([(8, 2), (8, 3)], False, "loop")])
    assert teacher.seen_move == {} and not teacher.seen_any


def inputs(log):
    """The participant's events of a simulated log, without the condition's own steps."""
    kinds = ("choose_start", "move", "predict_action", "predict_goal")
    return [
        {k: e.get(k) for k in ("type", "cell", "action", "goal", "certainty")}
        for e in log.events
        if e["type"] in kinds
    ]


@pytest.mark.parametrize("explainer", ["adaptive", "sham"])
def test_the_null_teacher_gives_the_same_inputs_in_both_conditions(tmp_path, explainer):
    from helpers import SMALL_STUDY
    from lfdtui.sim.memory import simulate_in_memory
    from lfdtui.study.config import load_study

    path = tmp_path / "small.toml"
    path.write_text(SMALL_STUDY, encoding="utf-8")
    config = load_study(path)
    ef = simulate_in_memory(config, "sim-a", "ef", 31, "null", None, explainer)
    nf = simulate_in_memory(config, "sim-a", "nf", 31, "null", None, explainer)
    assert any(e["type"] == "explanation" or e.get("name") == "explanation" for e in ef.events)
    assert inputs(ef) == inputs(nf) and len(inputs(ef)) > 20
