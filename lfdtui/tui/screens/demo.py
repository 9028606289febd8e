"""The demonstration screen (and the practice, which is the same screen on the practice map).

First the participant picks the start cell with a cursor (arrow keys, Enter); then drives the
robot with the arrow keys (WASD and hjkl too). The side panel always shows the moves used
and the budget, whether the preferred goal is within the budget from this start (and, as the
study's display options say, which goal to aim for and the chance to arrive in time), the
demonstration number in the set and the set number.
"""

from __future__ import annotations

from rich.text import Text

from lfdtui.glyphs import PALETTE
from lfdtui.study.steps import DemoInfo
from lfdtui.study.vocab import DemoEndReason, EventType, StepName
from lfdtui.tui.keys import DIRECTION_KEYS, arrows
from lfdtui.tui.screens.base import ViewKey
from lfdtui.tui.screens.gridstep import GridStepView
from lfdtui.tui.widgets.grid import cell_kind, trail_marks
from lfdtui.tui.widgets.text import progress_bar
from lfdtui.world.grid import ACTION_DELTAS, ACTIONS

GOAL_WORDS = {"preferred": "preferred goal", "non_preferred": "non-preferred goal"}


def central_start(world) -> tuple[int, int]:
    """The free non-goal cell nearest the middle of the map (ties: row-major order)."""
    rows, cols = world.map.shape
    middle = ((rows - 1) / 2, (cols - 1) / 2)
    cells = [world.map.cell(int(s)) for s in world.start_states]
    return min(cells, key=lambda rc: (abs(rc[0] - middle[0]) + abs(rc[1] - middle[1]), rc))


class DemoView(GridStepView[DemoInfo]):
    STEPS = (StepName.PRACTICE, StepName.DEMONSTRATION)
    LEGEND = ("preferred", "non_preferred", "robot", "trail", "cursor", "wall")
    KEYS = (
        ViewKey(
            "arrow",
            tuple(DIRECTION_KEYS),
            "{arrows}",
            lambda view: "move the cursor" if view.choosing else "drive the robot",
            "move the cursor; after the start: drive the robot",
            help_label="{arrows} / WASD / hjkl",
        ),
        ViewKey(
            "start",
            ("enter",),
            "Enter",
            "start here",
            "start the demonstration from the cursor's cell",
            bar_when="choosing",
        ),
        ViewKey(
            "restart",
            ("r",),
            "r",
            "restart this demonstration",
            "give up this demonstration and start again (it does not count)",
            bar_when="!choosing",
        ),
    )

    def __init__(self, step, records=None, scene=None):
        super().__init__(step, records, scene)
        self.world, self.budgets = scene.world, scene.budgets
        self.cursor: tuple[int, int] = central_start(self.world)
        self.previous: list[tuple[int, int]] = []  # the last finished attempt's cells

    def on_mount(self) -> None:
        transition = self.step.info.transition
        if transition:
            self.say(transition)
        super().on_mount()

    # ----------------------------------------------------------------- state
    @property
    def demo(self):
        return self.scene.demo

    @property
    def practice(self) -> bool:
        return self.step.name == StepName.PRACTICE

    @property
    def choosing(self) -> bool:
        return self.demo is None or self.demo.start is None

    def title(self) -> str:
        info = self.step.info
        if self.practice:
            return f"PRACTICE{self.host.sep}this demonstration does not count"
        return f"Demonstration {info.demo} of {info.per_set}{self.host.sep}set {info.set}"

    # ----------------------------------------------------------------- drawing
    def refresh_view(self) -> None:
        glyphs = self.host.glyphs
        demo = self.demo
        if self.choosing:
            marks = trail_marks(self.previous, glyphs, "previous")
            marks[self.cursor] = (glyphs.cursor, "cursor")
            self.draw(marks, self.cursor)
        else:
            cells = [self.world.map.cell(s) for s in demo.states]
            marks = trail_marks(cells, glyphs, "trail")
            position = self.world.map.cell(demo.position)
            marks[position] = (glyphs.robot, "robot")
            self.draw(marks, position)

    def _header_text(self, valid_now: int = 0) -> Text:
        """The side panel's first lines: practice or the set and demonstration, with the
        valid demonstrations so far (plus `valid_now`, one that just ended)."""
        info = self.step.info
        text = Text()
        if self.practice:
            text.append(" PRACTICE ", style="bold reverse")
            text.append(" (does not count)\n")
            text.append(f"Attempt {info.attempt}\n")
        else:
            text.append(f"Set {info.set}", style="bold")
            text.append(f"{self.host.sep}demonstration {info.demo} of {info.per_set}\n")
            assert info.valid_total is not None, "a set's demonstration counts the valid ones"
            text.append(f"Valid demonstrations so far: {info.valid_total + valid_now}\n")
        text.append("\n")
        return text

    def status_text(self) -> Text:
        glyphs = self.host.glyphs
        text = self._header_text()
        if self.choosing:
            text.append("Choose a start cell:\n", style="bold")
            text.append("move ")
            text.append(glyphs.cursor, style=PALETTE["cursor"])
            text.append(f" with {arrows(self.host.ascii_only)}, press Enter.\n\n")
            text.append_text(self._preview())
        else:
            budget = self.demo.budget
            used = self.demo.moves_used
            text.append(f"Moves used: {used} / {budget.moves}\n", style="bold")
            text.append_text(progress_bar(used, budget.moves, 24, glyphs, PALETTE["robot"]))
            text.append("\n")
            text.append_text(self._budget_lines(budget, self.demo.start))
        return text

    def _budget_lines(self, budget, start: int) -> Text:
        glyphs = self.host.glyphs
        text = Text()
        # "Within budget" as the participant is told the rule: the budget is for the
        # preferred goal exactly when it targets it (the engine's `preferred_within` is the
        # rule's distance test, False also when the other goal cannot be reached at all).
        text.append("Preferred goal ")
        text.append(glyphs.preferred, style=PALETTE["preferred"])
        text.append(" within budget: ")
        text.append("yes" if budget.target == "preferred" else "no", style="bold")
        config = self.host.config
        if config.show_target_hint:
            text.append("\nAim for: ")
            if budget.target == "preferred":
                text.append(f"preferred goal {glyphs.preferred}", style=PALETTE["preferred"])
            else:
                text.append(
                    f"non-preferred goal {glyphs.non_preferred}", style=PALETTE["non_preferred"]
                )
        if config.show_chance:
            chance = float(self.budgets.chance[start])
            text.append(f"\nChance to arrive in time: {chance:.0%}")
        text.append("\n")
        return text

    def _preview(self) -> Text:
        """What starting at the cursor would mean (read from the engine's budget table)."""
        r, c = self.cursor
        grid = self.world.map
        kind = cell_kind(grid, (r, c))
        text = Text()
        if kind == "wall":
            text.append("The cursor is on a wall.\n")
        elif kind != "free":
            text.append("The cursor is on a goal: start on a free cell.\n")
        else:
            state = grid.state((r, c))
            budget = self.budgets.for_start(state)
            text.append("If you start here:\n", style="bold")
            text.append(f"Budget: {budget.moves} moves\n")
            text.append_text(self._budget_lines(budget, state))
        return text

    def show_finished(self, records: list[dict]) -> None:
        """The demonstration just ended (and the robot may learn, or another screen comes
        next, or its budget ran out): draw the robot where it ended, the moves used and the
        outcome, over the step that is still shown (the step itself is not changed)."""
        end = next(r for r in records if r["type"] == EventType.DEMO_END)
        glyphs = self.host.glyphs
        cells = [tuple(cell) for cell in end["states"]]
        marks = trail_marks(cells, glyphs, "trail")
        marks[cells[-1]] = (glyphs.robot, "robot")
        moves = next((r for r in reversed(records) if r["type"] == EventType.MOVE), None)
        if moves is not None:
            self.say(self._move_message(moves))
        message, kind = self._end_message(end, self.step, finished=True)
        text = self._header_text(valid_now=int(bool(end["valid"])))
        text.append(f"Moves used: {len(end['actions'])} / {end['budget']}\n\n", style="bold")
        text.append(message + "\n", style="bold" if kind == "info" else "bold italic")
        self.draw(marks, cells[-1], text)

    # ----------------------------------------------------------------- records
    def update_step(self, step, records):
        for record in records:
            kind = record["type"]
            if kind == EventType.MOVE:
                self.say(self._move_message(record))
            elif kind == EventType.CHOOSE_START:
                self.cursor = tuple(record["cell"])
                self.say(
                    f"Go! You have {record['budget']} moves. Drive the robot with "
                    f"{arrows(self.host.ascii_only)}."
                )
                self.previous = []
            elif kind == EventType.DEMO_END:
                self.previous = [tuple(cell) for cell in record["states"]]
                self.cursor = tuple(record["states"][0])
                self.say(*self._end_message(record, step))
        super().update_step(step, records)

    def _move_message(self, record) -> str:
        pressed = record["action"]
        if record["slipped"]:
            message = f"The robot slipped {record['actual']} (you pressed {pressed})."
            if record["from"] == record["to"]:
                message += " It bumped into a wall and stayed where it was."
            return message
        if record["from"] == record["to"]:
            return f"You pressed {pressed}: the robot bumped into a wall and stayed where it was."
        return f"You pressed {pressed}: the robot moved {pressed}."

    def _end_message(self, record, step, finished: bool = False) -> tuple[str, str]:
        """The outcome in words; `finished`: this step's view shows the last demonstration of
        the practice or of a set, so `step` is still the demonstration that just ended."""
        if record["valid"]:
            goal = GOAL_WORDS.get(record.get("goal") or "", "goal")
            if record.get("practice"):
                return f"The robot reached the {goal}: a valid demonstration.", "info"
            per_set = self.host.config.demos_per_set
            if finished:
                return (
                    f"The robot reached the {goal}: this demonstration counts ({per_set} of "
                    f"{per_set} in this set). The set is complete.",
                    "info",
                )
            done = step.info.demo - 1 if step.name == StepName.DEMONSTRATION else 0
            return (
                f"The robot reached the {goal}: this demonstration counts "
                f"({done} of {per_set} in this set). "
                "Choose the next start.",
                "info",
            )
        reason = record["reason"]
        if reason == DemoEndReason.BUDGET:
            return (
                f"The budget of {record['budget']} moves ran out before the robot reached a "
                "goal: this demonstration does not count. Choose a new start.",
                "warn",
            )
        if reason == DemoEndReason.ABANDONED:
            return "You restarted: that demonstration does not count. Choose a new start.", "warn"
        return (
            "The demonstration in progress was interrupted and does not count. Choose a new start.",
            "warn",
        )

    # -------------------------------------------------------------------- keys
    def do_arrow(self, key: str) -> None:
        """Move the cursor (choosing a start), else drive the robot."""
        action = DIRECTION_KEYS[key]
        if not self.choosing:
            self.submit(EventType.MOVE, {"action": action})
            return
        dr, dc = ACTION_DELTAS[ACTIONS.index(action)]
        rows, cols = self.world.map.shape
        self.cursor = (
            min(max(self.cursor[0] + dr, 0), rows - 1),
            min(max(self.cursor[1] + dc, 0), cols - 1),
        )
        self.refresh_view()

    def do_start(self, key: str) -> None:
        """Start from the cursor's cell (while driving: say how to drive)."""
        if not self.choosing:
            self.say(
                f"Drive the robot with {arrows(self.host.ascii_only)}; "
                "r starts this demonstration again."
            )
            return
        kind = cell_kind(self.world.map, self.cursor)
        if kind == "free":
            self.submit(EventType.CHOOSE_START, {"cell": list(self.cursor)})
        else:
            what = "a wall" if kind == "wall" else "a goal"
            self.say(
                f"That cell is {what}: a demonstration starts on a free cell. "
                f"Move {self.host.glyphs.cursor} with {arrows(self.host.ascii_only)}.",
                "warn",
            )

    def do_restart(self, key: str) -> None:
        """Give up this demonstration (asks first once the robot has started)."""
        if self.choosing:
            self.submit(EventType.RESTART_DEMO)
            return

        def restart(sure: bool | None) -> None:
            if sure:
                self.submit(EventType.RESTART_DEMO)

        self.host.confirm(
            "Give up this demonstration and start again?\n\nIt will not count.",
            restart,
            yes="yes, start again",
            no="no, keep going",
        )
