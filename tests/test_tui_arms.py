"""The example study's conditions in a real terminal (tmux): a participant forced into the
`random` arm teaches one set, is shown the robot's trajectories from random start cells on the
explanation screen, and the log names the arm, checks and replays."""

from __future__ import annotations

import os
import sys

from helpers import Tmux, need_program
from lfdtui.store.integrity import verify_log
from lfdtui.store.log_reader import find_sessions, read_log
from lfdtui.store.session import replay
from lfdtui.study.config import load_study
from lfdtui.study.vocab import EventType, StepName

QUICK = """
[world]
map = "world.txt"
slip = 0.0
[practice]
map = "practice.txt"
[demonstrations]
per_set = 2
[protocol]
explanations_shown = 2
action_predictions = 2
goal_predictions = 2
[texts]
instructions = ["The only page of instructions."]
"""
"""A quick version of the example study: its [study] and [conditions] tables as shipped, a
7 x 2 map, two demonstrations per set, one page of instructions."""
WORLD = "#######\nN.....P\n"
"""The robot starts in the middle (the cursor's first cell): 3 moves right reach the
preferred goal."""


def example_study_text() -> str:
    """The shipped example study up to its [texts] table, drawn without animation, then
    `QUICK`."""
    text = load_study("adaptive-vs-random").text
    head = text[: text.index("[texts]")]
    name = 'name = "adaptive-vs-random"\n'
    assert name in head and "[conditions.random]" in head
    return head.replace(name, name + 'animation = "none"\n') + QUICK


def test_a_random_arm_session_shows_its_explanations_and_logs_them(tmp_path):
    (tmp_path / "study.toml").write_text(example_study_text(), encoding="utf-8")
    (tmp_path / "world.txt").write_text(WORLD, encoding="utf-8")
    (tmp_path / "practice.txt").write_text(".P\n", encoding="utf-8")
    command = (
        f"cd {tmp_path} && {sys.executable} -m lfdtui run --pilot --participant RA1 "
        f"--condition random --seed 1 --sessions sessions --study study.toml; sleep 30"
    )
    tmux = Tmux(need_program("tmux"), f"lfdtui-arms-{os.getpid()}")
    tmux.start(command, env=(f"PYTHONPATH={os.pathsep.join(sys.path)}",))
    try:
        tmux.wait_for("Explanatory statement")
        tmux.keys("Enter", "Enter", "Enter")
        tmux.consent_to_practice()
        tmux.wait_for("Choose a start cell")
        tmux.keys("Enter", "Right")
        tmux.wait_for("Practice feedback")
        tmux.keys("Enter")
        tmux.wait_for("Set 1 · demonstration 1 of 2")
        tmux.keys("Enter", "Right", "Right", "Right")
        tmux.wait_for("Set 1 · demonstration 2 of 2")
        tmux.keys("Enter", "Right", "Right", "Right")
        tmux.wait_for("Robot performance after set 1", timeout=90)
        tmux.keys("Enter")  # the random arm explains every set
        first = tmux.wait_for("Trajectory 1 of 2")
        tmux.keys("n")
        second = tmux.wait_for("Trajectory 2 of 2")
        tmux.keys("C-q")
        tmux.wait_for("Quit?")
        tmux.keys("y")
        tmux.wait_for("Resume it with: lfdtui resume")
    finally:
        tmux("kill-server")
    assert "What your robot learnt after set 1" in first
    assert "All shown. Enter: continue." in second
    path = find_sessions(tmp_path / "sessions", "RA1")[-1]
    log = read_log(path)
    assert log.header["condition"] == "random" and "explainer" not in log.header
    assert [c["name"] for c in log.header["study"]["conditions"]] == ["adaptive", "random", "none"]
    steps = [e["name"] for e in log.events if e["type"] == EventType.STEP]
    assert steps[steps.index(StepName.PERFORMANCE) + 1] == StepName.EXPLANATION
    (learned,) = [e for e in log.events if e["type"] == EventType.LEARNED]
    assert len(learned["explanations"]) == 2
    assert verify_log(path).problems == []  # the log checks
    assert replay(path).differences == []  # and replays in the random arm
