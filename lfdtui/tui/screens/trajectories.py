"""Explanatory trajectories, one at a time on the grid: the explanation step, and the practice
feedback (the same screen, from a pre-defined robot, clearly labelled as not the
participant's robot).

Animation follows the study's ``animation`` setting: ``full`` draws a trajectory move by move
and then goes on to the next one; ``reduced`` draws it in a few large steps; ``none`` draws
each trajectory at once and the participant steps through them. Space pauses, s steps one
move, n / p go to the next / previous trajectory, r replays the current one, Enter goes on
once every trajectory has been seen. A trajectory counts as seen once it has been drawn to
its end (played, stepped through, or drawn at once); going past one that is still playing
does not count, and the automatic advance only ever goes to one not yet seen.
"""

from __future__ import annotations

from rich.text import Text

from lfdtui.glyphs import PALETTE
from lfdtui.study.steps import ExplanationInfo, PracticeFeedbackInfo
from lfdtui.study.vocab import EventType, PerformanceDefinition, StepName
from lfdtui.tui.screens.base import ViewKey
from lfdtui.tui.screens.gridstep import GridStepView
from lfdtui.tui.widgets.grid import cell_kind, trail_marks

FRAME_SECONDS = {"full": 0.3, "reduced": 0.3}
FRAMES_REDUCED = 4
HOLD_SECONDS = 1.5


GOAL_ENDINGS: dict[str, tuple[str, str]] = {
    PerformanceDefinition.T_U: (", a goal you demonstrated", ", which was never demonstrated"),
    PerformanceDefinition.ANY_GOAL: ("", ""),
    PerformanceDefinition.RULE_TARGET: (
        ", the goal the rule asks for from its start",
        ", but from its start the rule asks for the other goal",
    ),
}
"""How a goal ending reads when successful / not, per ``[protocol] performance``."""


def end_text(
    trajectory: dict, grid_map, practice: bool = False, definition: str = PerformanceDefinition.T_U
) -> str:
    """Why a trajectory ended, in words, as the performance `definition` in force judges it."""
    last = tuple(trajectory["states"][-1])
    kind = cell_kind(grid_map, last)
    reason = trajectory["end_reason"]
    if reason == "goal":
        goal = "the preferred goal" if kind == "preferred" else "the non-preferred goal"
        if practice:
            return f"it reaches {goal}"
        good, bad = GOAL_ENDINGS[definition]
        return f"it reaches {goal}{good if trajectory['successful'] else bad}"
    return {
        "loop": "it goes round in a loop and never reaches a goal",
        "stuck": "it gets stuck against a wall and never reaches a goal",
        "step_limit": "it wanders without reaching a goal",
    }.get(reason, reason)


class TrajectoryView(GridStepView[ExplanationInfo | PracticeFeedbackInfo]):
    STEPS = (StepName.EXPLANATION, StepName.PRACTICE_FEEDBACK)
    LEGEND = ("preferred", "non_preferred", "start", "trail", "path-bad", "wall")
    KEYS = (
        ViewKey(
            "next",
            ("n", "right"),
            "n/p",
            "next/prev",
            "the next trajectory",
            help_label="n or {right}",
        ),
        ViewKey("previous", ("p", "left"), "p or {left}", help="the previous trajectory"),
        ViewKey("pause", ("space",), "space", "pause", "pause or resume the animation"),
        ViewKey("step", ("s",), "s", "step", "one move forward (pauses)"),
        ViewKey("replay", ("r",), "r", "replay", "replay the current trajectory from its start"),
        ViewKey(
            "continue",
            ("enter",),
            "Enter",
            "go on",
            "continue, once every trajectory has been seen to its end",
        ),
    )

    def __init__(self, step, records=None, scene=None):
        super().__init__(step, records, scene)
        self.grid_map = scene.world.map
        self.trajectories: list[dict] = list(step.info.trajectories)
        self.index = 0
        self.frame = 0  # moves drawn of the current trajectory
        self.paused = False
        self.seen: set[int] = set()  # trajectories drawn to their end at least once
        self._warned = False  # the "look at all first" message is showing
        self._timer = None
        self._mounted = False
        self.animation = self.host.animation

    @property
    def practice(self) -> bool:
        return self.step.name == StepName.PRACTICE_FEEDBACK

    def on_mount(self) -> None:
        self._mounted = True
        self._show(0)

    def on_unmount(self) -> None:
        self._stop_timer()

    # ---------------------------------------------------------------- animation
    @property
    def current(self) -> dict | None:
        return self.trajectories[self.index] if self.trajectories else None

    @property
    def moves(self) -> int:
        return len(self.current["states"]) - 1 if self.current else 0

    def _show(self, index: int) -> None:
        self.index = index
        self.frame = self.moves if self.animation == "none" else 0
        self._schedule()
        self.refresh_view()

    def _next_unseen(self) -> int | None:
        """The first trajectory not yet seen after the current one (wrapping round), or None."""
        count = len(self.trajectories)
        for offset in range(1, count + 1):
            index = (self.index + offset) % count
            if index not in self.seen:
                return index
        return None

    def _stop_timer(self) -> None:
        if self._timer is not None:
            self._timer.stop()
            self._timer = None

    def _schedule(self) -> None:
        self._stop_timer()
        if self.animation == "none" or self.paused or not self.trajectories:
            return
        if self.frame < self.moves:
            self._timer = self.set_timer(FRAME_SECONDS[self.animation], self._tick)
        elif self._next_unseen() is not None:
            self._timer = self.set_timer(HOLD_SECONDS, self._next_auto)

    def _tick(self) -> None:
        self._timer = None
        step = 1 if self.animation == "full" else max(1, -(-self.moves // FRAMES_REDUCED))
        self.frame = min(self.moves, self.frame + step)
        self._schedule()
        self.refresh_view()

    def _next_auto(self) -> None:
        self._timer = None
        following = self._next_unseen()
        if not self.paused and following is not None:
            self._show(following)

    # ------------------------------------------------------------------ drawing
    def refresh_view(self) -> None:
        if not self._mounted:
            return
        glyphs = self.host.glyphs
        trajectory = self.current
        if trajectory is not None and self.frame >= self.moves:
            self.seen.add(self.index)
        if self._warned and len(self.seen) == len(self.trajectories):
            self._warned = False
            self.say("")
        if trajectory is None:
            self.draw({}, None)
        else:
            cells = [tuple(c) for c in trajectory["states"][: self.frame + 1]]
            role = "path-ok" if trajectory["successful"] else "path-bad"
            marks = trail_marks(cells, glyphs, role)
            marks[cells[0]] = (glyphs.start, "start")
            end = cells[-1]
            if self.frame < self.moves:
                if self.frame > 0:
                    marks[end] = (glyphs.robot, "robot")
            elif trajectory["end_reason"] == "goal":
                marks.pop(end, None)  # the goal's own glyph shows where it ended
            else:
                marks[end] = (glyphs.fail, "path-bad")
            self.draw(marks, cells[-1])

    def status_text(self) -> Text:
        glyphs = self.host.glyphs
        text = Text()
        info = self.step.info
        if isinstance(info, PracticeFeedbackInfo):  # (self.practice)
            text.append(" PRACTICE FEEDBACK ", style="bold reverse")
            text.append(" not your robot\n", style="bold")
            text.append(info.label or "From a pre-defined robot, not from your teaching.")
            text.append("\n\n")
        else:
            final = info.final
            text.append(
                "What your robot learnt" + ("" if final else f" after set {info.set}"), style="bold"
            )
            text.append("\n\n")
        if not self.trajectories:
            text.append("There are no example trajectories to show.\n")
            return text
        trajectory = self.current
        assert trajectory is not None
        text.append(f"Trajectory {self.index + 1} of {len(self.trajectories)}\n", style="bold")
        if trajectory["successful"]:
            text.append("SUCCESSFUL", style=PALETTE["path-ok"])
        else:
            text.append("UNSUCCESSFUL", style=PALETTE["path-bad"])
        ending = end_text(trajectory, self.grid_map, self.practice, self.host.config.performance)
        text.append(f": from {glyphs.start} {ending}.\n")
        state = (
            "paused"
            if self.paused
            else "shown"
            if self.frame >= self.moves or self.animation == "none"
            else "playing"
        )
        text.append(f"move {self.frame} of {self.moves}{self.host.sep}{state}\n")
        left = len(self.trajectories) - len(self.seen)
        if left:
            text.append(f"\n{left} not seen to the end yet (n: next).\n", style="italic")
        else:
            text.append("\nAll shown. Enter: continue.\n", style="italic")
        return text

    def title(self) -> str:
        if self.practice:
            return f"Practice feedback{self.host.sep}not your robot"
        return "What the robot learnt"

    # --------------------------------------------------------------------- keys
    def do_next(self, key: str) -> None:
        if self.index + 1 < len(self.trajectories):
            self._show(self.index + 1)
        elif (unseen := self._next_unseen()) is not None:
            self._show(unseen)

    def do_previous(self, key: str) -> None:
        if self.index > 0:
            self._show(self.index - 1)

    def do_replay(self, key: str) -> None:
        """Play the current trajectory again from its start (also when paused)."""
        self.paused = False
        self._show(self.index)

    def do_pause(self, key: str) -> None:
        self.paused = not self.paused
        self._schedule()
        self.refresh_view()

    def do_step(self, key: str) -> None:
        self.paused = True
        if self.frame < self.moves:
            self.frame += 1
        self._schedule()
        self.refresh_view()

    def do_continue(self, key: str) -> None:
        unseen = [i + 1 for i in range(len(self.trajectories)) if i not in self.seen]
        if unseen:
            self._warned = True
            self.say(
                f"Please watch every trajectory to its end first (not yet: "
                f"{', '.join(map(str, unseen))}; n: next).",
                "warn",
            )
        else:
            self.submit(EventType.CONTINUE)
