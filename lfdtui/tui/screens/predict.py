"""Action prediction and goal prediction: one highlighted cell at a time, with progress.

Action prediction: an arrow key says which way the robot would move from the highlighted
cell; goal prediction: p / n / x say where the robot would end if it started there and moved
without slipping (preferred goal, non-preferred goal, no goal). Then a digit 1-7 rates the
certainty and sends the answer; the answer can be changed until then.
"""

from __future__ import annotations

from rich.text import Text

from lfdtui.glyphs import PALETTE
from lfdtui.study.steps import PredictionInfo
from lfdtui.study.vocab import SCALE_TEXT, PredictionPhase, StepName
from lfdtui.tui.keys import CERTAINTY_KEYS, DIRECTION_KEYS, GOAL_KEYS, arrows
from lfdtui.tui.screens.base import ViewKey
from lfdtui.tui.screens.gridstep import GridStepView

PHASES = {
    PredictionPhase.INITIAL: "after your first set",
    PredictionPhase.FINAL: "at the end of teaching",
}


class PredictionView(GridStepView[PredictionInfo]):
    STEPS = (StepName.ACTION_PREDICTION, StepName.GOAL_PREDICTION)
    KEYS = (
        ViewKey(
            "direction",
            tuple(DIRECTION_KEYS),
            "{arrows}",
            "direction",
            "the robot's move from the highlighted cell",
            when="asks_action",
        ),
        ViewKey(
            "goal",
            tuple(GOAL_KEYS),
            "p/n/x",
            "where it ends",
            "it ends at the preferred goal / non-preferred goal / no goal",
            help_label="p / n / x",
            when="!asks_action",
        ),
        ViewKey(
            "certainty",
            tuple(CERTAINTY_KEYS),
            SCALE_TEXT,
            "certainty, sends the answer",
            "how certain you are (1 not at all, 7 completely); sends the answer",
        ),
    )

    def __init__(self, step, records=None, scene=None):
        super().__init__(step, records, scene)
        self.answer: str | None = None

    @property
    def kind(self) -> str:
        return "action" if self.step.name == StepName.ACTION_PREDICTION else "goal"

    @property
    def asks_action(self) -> bool:
        return self.kind == "action"

    def legend_roles(self) -> tuple[str, ...]:
        return (
            ("preferred", "non_preferred", "target", "wall")
            if self.kind == "action"
            else ("target", "wall")
        )

    def update_step(self, step, records):
        self.answer = None
        for record in records:
            if record["type"] == "predict_" + self.kind:
                self.say(f"Answer {record['index']} recorded.")
        super().update_step(step, records)

    def refresh_view(self) -> None:
        glyphs = self.host.glyphs
        row, col = self.step.info.cell
        cell = (row, col)
        glyph = glyphs.target
        if self.kind == "action" and self.answer:
            glyph = glyphs.arrow(self.answer)
        self.draw({cell: (glyph, "target")}, cell)

    def status_text(self) -> Text:
        glyphs = self.host.glyphs
        info = self.step.info
        text = Text()
        name = "Action prediction" if self.kind == "action" else "Goal prediction"
        text.append(f"{name} {info.index} of {info.count}\n", style="bold")
        text.append(f"({PHASES.get(info.phase, info.phase)})\n\n")
        text.append("The highlighted cell ")
        text.append(glyphs.target, style=PALETTE["target"])
        if self.kind == "action":
            text.append(": which way would the robot move from it?\n")
            text.append(f"Press an arrow key ({arrows(self.host.ascii_only)}).\n\n")
            text.append("Your answer: ")
            text.append(
                f"{glyphs.arrow(self.answer)} {self.answer}" if self.answer else "none yet",
                style="bold",
            )
        else:
            text.append(
                ": if the robot started there and moved without slipping, where would it end?\n"
            )
            text.append("p", style="bold reverse")
            text.append(" preferred goal ")
            text.append(glyphs.preferred, style=PALETTE["preferred"])
            text.append("\n")
            text.append("n", style="bold reverse")
            text.append(" non-preferred goal ")
            text.append(glyphs.non_preferred, style=PALETTE["non_preferred"])
            text.append("\n")
            text.append("x", style="bold reverse")
            text.append(" no goal\n\n")
            text.append("Your answer: ")
            words = {
                "preferred": "preferred goal",
                "non_preferred": "non-preferred goal",
                "none": "no goal",
            }
            text.append(words.get(self.answer or "", "none yet"), style="bold")
        text.append("\n\n")
        if self.answer:
            text.append(f"How certain are you? Press {SCALE_TEXT}:\n", style="bold")
            text.append("1 = not at all certain\n7 = completely certain\n")
        else:
            text.append(f"Then rate how certain you are, {SCALE_TEXT}.\n", style="italic")
        return text

    def title(self) -> str:
        info = self.step.info
        name = "Action prediction" if self.kind == "action" else "Goal prediction"
        return f"{name}{self.host.sep}{info.index} of {info.count}"

    def _answer(self, answer: str) -> None:
        self.answer = answer
        self.refresh_view()

    def do_direction(self, key: str) -> None:
        self._answer(DIRECTION_KEYS[key])

    def do_goal(self, key: str) -> None:
        self._answer(GOAL_KEYS[key])

    def do_certainty(self, key: str) -> None:
        if self.answer is None:
            first = "an arrow key" if self.kind == "action" else "p, n or x"
            self.say(f"First answer the question with {first}; then rate your certainty.", "warn")
            return
        self.submit(
            "predict_" + self.kind, {self.kind: self.answer, "certainty": CERTAINTY_KEYS[key]}
        )
