"""What the participant is shown of the budget rule and of the choice after the task, under
the default study (the paper's: no target hint, no chance line, the choice after either
ending) and with the display options switched on."""

from __future__ import annotations

import pytest

from helpers import SMALL_STUDY
from lfdtui.store.log_reader import read_log
from lfdtui.study.config import study_from_text
from lfdtui.study.vocab import StepName
from lfdtui.tui.pilot import press_key
from test_tui_screens import screen_at, screen_text

SHOWN = SMALL_STUDY.replace("[study]\n", "[study]\nshow_target_hint = true\nshow_chance = true\n")


def budget_lines(text: str) -> list[str]:
    return [
        line.strip()
        for line in text.splitlines()
        if "within budget" in line or "Aim for" in line or "Chance to arrive" in line
    ]


async def test_by_default_the_screen_names_no_target_and_no_chance(small_config, tmp_path):
    assert not small_config.show_target_hint and not small_config.show_chance
    async with screen_at(small_config, tmp_path, StepName.DEMONSTRATION) as (app, session, pilot):
        target = session.engine.budgets.for_start(
            session.engine.world.map.state(app.study_screen.view.cursor)
        ).target
        answer = "yes" if target == "preferred" else "no"
        assert budget_lines(screen_text(app)) == [f"Preferred goal ⬟ within budget: {answer}"]
        await press_key(pilot, app, "enter")  # start: the driving panel
        assert budget_lines(screen_text(app)) == [f"Preferred goal ⬟ within budget: {answer}"]
        logged = read_log(session.path).header["study"]
        assert (logged["show_target_hint"], logged["show_chance"]) == (False, False)


@pytest.mark.parametrize("hint, chance", [(True, True), (True, False), (False, True)])
async def test_the_display_options_add_their_lines(tmp_path, hint, chance):
    text = SMALL_STUDY.replace(
        "[study]\n",
        f"[study]\nshow_target_hint = {str(hint).lower()}\nshow_chance = {str(chance).lower()}\n",
    )
    config = study_from_text(text)
    async with screen_at(config, tmp_path, StepName.DEMONSTRATION) as (app, session, pilot):
        engine = session.engine
        state = engine.world.map.state(app.study_screen.view.cursor)
        budget = engine.budgets.for_start(state)
        goal = "preferred goal ⬟" if budget.target == "preferred" else "non-preferred goal ★"
        expected = [
            f"Preferred goal ⬟ within budget: {'yes' if budget.target == 'preferred' else 'no'}"
        ]
        if hint:
            expected.append(f"Aim for: {goal}")
        if chance:
            expected.append(f"Chance to arrive in time: {engine.budgets.chance[state]:.0%}")
        assert budget_lines(screen_text(app)) == expected


def test_the_instructions_follow_the_display_options():
    default, shown = study_from_text(SMALL_STUDY), study_from_text(SHOWN)
    for config, says in (
        (
            default,
            "the screen shows the action budget for the cell you picked "
            "and whether the preferred goal is within that budget.",
        ),
        (
            shown,
            "the screen shows the action budget for the cell you picked, "
            "whether the preferred goal is within that budget, which goal "
            "to aim for and your chance of reaching the right goal in time "
            "if you drive well.",
        ),
    ):
        rule_page = next(p for p in config.texts.instructions if "The rule to teach" in p)
        assert "Go to the PREFERRED goal if it can be reached within the budget." in rule_page
        assert "Otherwise, go to the NON-PREFERRED goal." in rule_page
        assert says in rule_page


async def test_after_max_sets_the_choice_says_what_each_answer_does(small_config, tmp_path):
    """SMALL_STUDY: max_sets = min_sets = 2; the choice comes after set 2 whatever the
    performance, and continuing starts set 3."""
    assert small_config.allow_continue_after_max
    async with screen_at(small_config, tmp_path, StepName.AFTER_TASK) as (app, session, pilot):
        assert session.step.info.set == small_config.max_sets
        text = screen_text(app)
        assert (
            "c  Continue teaching: 2 more demonstrations, then the robot learns again and "
            "you choose again"
        ) in text
        assert (
            "f  Finish teaching: the robot stays as it is now, and you go on to the final "
            "predictions"
        ) in text
        await press_key(pilot, app, "c")
        await press_key(pilot, app, "enter")
        assert session.step.name == StepName.DEMONSTRATION and session.step.info.set == 3


def test_the_instructions_say_when_the_choice_comes():
    continuing = study_from_text(SMALL_STUDY)
    ending = study_from_text(
        SMALL_STUDY.replace("[protocol]\n", "[protocol]\nallow_continue_after_max = false\n")
    )
    assert any(
        "after 2 sets. Either way, you may then choose to keep teaching or to finish." in page
        for page in continuing.texts.instructions
    )
    assert any(
        "If it ends because of the robot's performance, you may then choose to keep "
        "teaching or to finish; after 2 sets teaching is over." in page
        for page in ending.texts.instructions
    )
