"""The study protocol as a pure state machine.

The engine takes participant events (``handle(type, data)``) and returns the records to log:
the event itself with what the engine derived from it (a move's slip outcome, a prediction's
correct answer), followed by any records the event caused (a demonstration's end, a learning
result, the next step). It never reads a clock, a terminal or a file: a terminal app, a
simulated participant, a resume and a replay all drive it through exactly this code, and the
same events from the same seed give the same records.

Steps, in the protocol's order:
statement -> consent -> demographics -> instructions (one step per page) -> practice
(a demonstration on the practice map, then feedback from the pre-defined policy) ->
repeat [demonstration x per_set -> performance -> explanation (a condition that explains
every set, e.g. EF) ->
initial predictions after set 1] -> when the task has ended (performance above threshold
after at least min_sets sets, or max sets) either the after_task choice (continue
voluntarily / finish) or, at max sets (unless allow_continue_after_max), straight on ->
final predictions -> explanation (a condition that explains at the end, e.g. NF) -> survey ->
debrief -> end. A condition that never explains has no explanation step.
"""

from __future__ import annotations

import dataclasses
import operator
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Protocol

import numpy as np

from lfdtui.explain import OUTCOMES, RolloutSummary, summarise_rollouts
from lfdtui.explain.registry import EXPLAINERS
from lfdtui.explain.sampling import sample_from_summary
from lfdtui.learn import LEARNER_SPECS, LearnResult, make_learner
from lfdtui.study.budget import BudgetTable
from lfdtui.study.config import BudgetRule, StudyConfig, SurveyItem
from lfdtui.study.inputs import (
    Abort,
    AfterTask,
    Consent,
    InvalidEvent,
    Move,
    PredictAction,
    PredictGoal,
    Resumed,
)
from lfdtui.study.performance import rates, success_masks
from lfdtui.study.practice import practice_policy
from lfdtui.study.schema import LOG_SCHEMA_VERSION, as_schema, learner_defaults
from lfdtui.study.steps import (
    AfterTaskInfo,
    DebriefInfo,
    DemoInfo,
    EndedInfo,
    ExplanationInfo,
    InstructionsInfo,
    ItemsInfo,
    PerformanceInfo,
    PracticeFeedbackInfo,
    PredictionInfo,
    Step,
    TextInfo,
)
from lfdtui.study.vocab import (
    ANYTIME_EVENTS,
    INPUT_EVENTS,
    SCALE,
    SCALE_TEXT,
    SCALE_WORDS,
    AfterTaskChoice,
    DemoEndReason,
    EventType,
    GoalAnswer,
    PredictionPhase,
    SessionEnd,
    StepName,
)
from lfdtui.world import ACTIONS, GridWorld, load_map, parse_map
from lfdtui.world.demos import Demonstration

GOAL_ANSWERS: tuple[GoalAnswer, ...] = tuple(GoalAnswer)
CERTAINTY = SCALE
SEED_STREAMS = {"move": 1, "predictions": 2, "explain": 3, "practice": 4}
EventData = dict[str, Any]
"""An input event's data, as the app, a teacher or a log gives it (checked by its handler)."""
Records = list[tuple[str, dict[str, Any]]]
"""The (type, data) records an event makes, to log in order."""


def stream_rng(seed: int, stream: str, index: int) -> np.random.Generator:
    """An independent generator for draw `index` of a named stream of the session seed.

    Each draw depends only on (seed, stream, index), never on what happened before, so a
    resumed or replayed session draws exactly what the original drew.
    """
    return np.random.default_rng(stream_seed(seed, stream, index))


def stream_uniform(seed: int, stream: str, index: int) -> float:
    """``float(stream_rng(seed, stream, index).random())``, the same bits, at half the cost
    (drawn once per move): PCG64's first 64-bit output as a double, its top 53 bits times
    2^-53, which is how NumPy's Generator.random() turns PCG64's output into a double."""
    bits = np.random.PCG64(stream_seed(seed, stream, index))
    return (int(bits.random_raw()) >> 11) * (1.0 / 9007199254740992.0)


def stream_seed(seed: int, stream: str, index: int) -> np.random.SeedSequence:
    """``SeedSequence([seed, SEED_STREAMS[stream], index])``, the same pool, given the uint32
    words NumPy would make of the three ints (each int's little-endian 32-bit words, at least
    one): converting them itself is most of SeedSequence's cost."""
    words = []
    for value in map(operator.index, (seed, SEED_STREAMS[stream], index)):
        if value < 0:
            raise ValueError(f"a seed must be a non-negative integer, not {value}")
        words.append(value & 0xFFFFFFFF)
        while value := value >> 32:
            words.append(value & 0xFFFFFFFF)
    return np.random.SeedSequence(np.array(words, dtype=np.uint32))


@dataclass
class DemoState:
    """The demonstration in progress: `start` is None while the participant picks a cell."""

    number: int  # demonstration attempts so far in this phase, 1-based
    start: int | None = None
    position: int | None = None
    states: list[int] = field(default_factory=list)
    actions: list[int] = field(default_factory=list)
    budget: Any = None  # lfdtui.study.budget.Budget once the start is chosen
    last_slip: str | None = None  # the direction the robot slipped on the last move

    @property
    def moves_used(self) -> int:
        return len(self.actions)


class StudyEngine:
    """One participant's session. Create, then feed `handle`; read `step` after each call."""

    def __init__(
        self,
        config: StudyConfig,
        condition: str,
        seed: int,
        map_text: str | None = None,
        practice_map_text: str | None = None,
        schema: int = LOG_SCHEMA_VERSION,
        warm_start: bool = False,
        kernel: str | None = None,
        explainer: str | None = None,
    ):
        self.arm = config.condition_spec(condition)  # when it explains, and with what
        self.config = config
        self.condition = condition
        self.seed = int(seed)
        # which trajectories an explanation shows: the condition's explainer, unless a
        # simulated pilot replaces it (e.g. sham)
        self.explainer = EXPLAINERS[explainer or self.arm.explainer]
        self.schema = schema  # the log schema whose records to produce (replaying old logs)
        self.world, self.budgets = world_and_budgets(
            map_text, config.map, config.slip, config.budget
        )
        self.practice_world, self.practice_budgets = world_and_budgets(
            practice_map_text, config.practice.map, config.slip, config.budget
        )
        self.learner = make_learner(config.learner, **_learner_kwargs(config, schema, kernel))
        # Start each fit from the last set's reward (simulated sessions: fewer iterations).
        self.warm_start = warm_start and LEARNER_SPECS[config.learner].warm_starts
        self.reward: np.ndarray | None = None
        self.moves_drawn = 0
        self.valid_demos: list[Demonstration] = []
        self.sets_done = 0
        self.history: list[dict[str, Any]] = []  # one learning summary per set
        self.policy: np.ndarray | None = None
        self.outcome: np.ndarray | None = None  # (S,) OUTCOMES index per state, -1 on goals
        self.demo: DemoState | None = None
        self.predictions: list[int] = []  # states of the prediction sub-task in progress
        self.prediction_index = 0
        self.prediction_phase: PredictionPhase | None = None
        self.explanations: list[dict[str, Any]] = []
        self.terminals: frozenset[int] = frozenset()  # T_u of the last learning
        self.instruction_page = 0
        self.task_ended = False
        self.end_reason: SessionEnd | None = None
        self._step_before_quit: Step | None = None
        self._learning_pending = False
        self.step: Step = Step(StepName.STATEMENT, TextInfo(config.texts.explanatory_statement))

    @property
    def expects(self) -> set[EventType]:
        """The event types valid now. A session that ended by quitting accepts only 'resumed'."""
        if self.step.name == StepName.ENDED:
            return {EventType.RESUMED} if self.end_reason == SessionEnd.QUIT else set()
        return set(FLOW[self.step.name].events) | ANYTIME_EVENTS

    def may_learn(self, event_type: str) -> bool:
        """Whether `event_type` now may complete a demonstration set, so that the learner runs
        (a view runs such events off its UI thread)."""
        return (
            event_type == EventType.MOVE
            and self.step.name == StepName.DEMONSTRATION
            and (len(self.valid_demos) + 1) % self.config.demos_per_set == 0
        )

    # ----------------------------------------------------------------- the one entry point
    def handle(self, event_type: str, data: EventData | None = None) -> Records:
        """Apply one input event; return the (type, data) records to log, in order.

        The first record is the event itself (with derived fields added); a change of step
        ends with a ``step`` record describing the new step. Raises InvalidEvent, changing
        nothing, when the event is not valid now. Equals `handle_input` followed by
        `finish_learning`.
        """
        records = self.handle_input(event_type, data)
        return records + self.finish_learning()

    @property
    def learning_pending(self) -> bool:
        """True between a `handle_input` that completed a set and its `finish_learning`."""
        return self._learning_pending

    def finish_learning(self) -> Records:
        """The slow part of an event that completed a set: learn, then the ``learned`` and
        ``step`` records ([] when nothing is pending). A session logs the records of
        `handle_input` first, so a kill while the robot learns loses no input."""
        if not self._learning_pending:
            return []
        self._learning_pending = False
        records: Records = []
        self._learn(records)
        records.append((EventType.STEP, self.step.logged()))
        return records

    def handle_input(self, event_type: str, data: EventData | None = None) -> Records:
        """`handle` up to, not including, any learning the event causes (then
        `learning_pending` is True and `finish_learning` must follow)."""
        if self._learning_pending:
            raise InvalidEvent(
                "the robot is still learning from the last set", hint="finish_learning() first"
            )
        data = dict(data or {})
        if event_type not in self.expects:
            expected = (
                ", ".join(sorted(FLOW[self.step.name].events)) or "nothing (the session has ended)"
            )
            raise InvalidEvent(
                f"{event_type!r} is not valid during step {self.step.name!r}",
                hint=f"expected: {expected}",
            )
        kind = EventType(event_type)  # (one of `expects`)
        handler = ANYTIME_HANDLERS.get(kind) or FLOW[self.step.name].events[kind]
        records: Records = []
        before = self.step
        handler(self, data, records)
        if self.step is not before and self.step.name != StepName.ENDED:
            records.append((EventType.STEP, self.step.logged()))
        return records

    # ------------------------------------------------------------------------ anytime
    def _on_abort(self, data: EventData, records: Records) -> None:
        records.append((EventType.ABORT, {"reason": Abort.of(data).reason}))
        self._end(SessionEnd.ABORTED, records)

    def _on_quit(self, data: EventData, records: Records) -> None:
        records.append((EventType.QUIT, {}))
        self._step_before_quit = self.step
        self._end(SessionEnd.QUIT, records)

    def _on_resumed(self, data: EventData, records: Records) -> None:
        records.append((EventType.RESUMED, Resumed.of(data).logged()))
        if self.step.name == StepName.ENDED:
            assert self._step_before_quit is not None, "only a quit session resumes"
            self.step, self._step_before_quit = self._step_before_quit, None
            self.end_reason = None

    def _on_note(self, data: EventData, records: Records) -> None:
        records.append((EventType.NOTE, {"text": str(data.get("text", ""))}))

    def _end(self, how: SessionEnd, records: Records) -> None:
        self.end_reason = how
        records.append(
            (
                EventType.END,
                {"how": how, "sets": self.sets_done, "valid_demonstrations": len(self.valid_demos)},
            )
        )
        self.step = Step(StepName.ENDED, EndedInfo(how))

    # ------------------------------------------------------------------ the preamble
    def _on_continue(self, data: EventData, records: Records) -> None:
        records.append((EventType.CONTINUE, {"step": self.step.name, **_shown_in_full(data)}))
        match self.step.name:
            case StepName.STATEMENT:
                self.step = Step(StepName.CONSENT, TextInfo(self.config.texts.consent))
            case StepName.INSTRUCTIONS:
                self.instruction_page += 1
                self._go_instructions()
            case StepName.PRACTICE_FEEDBACK:
                self._start_set(self.config.texts.to_task)
            case StepName.PERFORMANCE if self.arm.explains_every_set:
                self._go_explanation()
            case StepName.EXPLANATION if self.prediction_phase == PredictionPhase.FINAL_DONE:
                self._go_survey()
            case StepName.PERFORMANCE | StepName.EXPLANATION:
                self._after_set()
            case StepName.DEBRIEF:
                self._end(SessionEnd.COMPLETED, records)

    def _on_consent(self, data: EventData, records: Records) -> None:
        agree = Consent.of(data).agree
        records.append((EventType.CONSENT, {"agree": agree, **_shown_in_full(data)}))
        if agree:
            self.step = Step(
                StepName.DEMOGRAPHICS, ItemsInfo(_items(self.config.texts.demographics))
            )
        else:
            self._end(SessionEnd.DECLINED, records)

    def _on_demographics(self, data: EventData, records: Records) -> None:
        answers = _check_scale_answers(data.get("answers"), self.config.texts.demographics)
        records.append((EventType.DEMOGRAPHICS, {"answers": answers}))
        self.instruction_page = 0
        self._go_instructions()

    def _go_instructions(self) -> None:
        pages = self.config.texts.instructions
        if self.instruction_page < len(pages):
            self.step = Step(
                StepName.INSTRUCTIONS,
                InstructionsInfo(
                    self.instruction_page + 1, len(pages), pages[self.instruction_page]
                ),
            )
        else:
            self._start_demo(practice=True, number=1)

    # --------------------------------------------------------------- demonstrations
    def _start_set(self, transition: str = "") -> None:
        """A new demonstration set; `transition` is a line for the view to show as it begins."""
        self._start_demo(practice=False, number=1, transition=transition)

    def _start_demo(self, practice: bool, number: int, transition: str = "") -> None:
        self.demo = DemoState(number=number)
        self.step = Step(
            StepName.PRACTICE if practice else StepName.DEMONSTRATION,
            self._demo_info(practice, transition),
        )

    def _demo_info(self, practice: bool, transition: str) -> DemoInfo:
        assert self.demo is not None
        if practice:
            return DemoInfo(practice, self.demo.number, transition=transition)
        per_set = self.config.demos_per_set
        return DemoInfo(
            practice,
            self.demo.number,
            set=self.sets_done + 1,
            demo=len(self.valid_demos) % per_set + 1,
            per_set=per_set,
            valid_total=len(self.valid_demos),
            transition=transition,
        )

    def demo_world(self) -> tuple[GridWorld, BudgetTable]:
        """The world (and budget table) of the step now: the practice map's for the practice
        and its feedback, else the study's."""
        if self.step.name in (StepName.PRACTICE, StepName.PRACTICE_FEEDBACK):
            return self.practice_world, self.practice_budgets
        return self.world, self.budgets

    def _on_choose_start(self, data: EventData, records: Records) -> None:
        world, budgets = self.demo_world()
        assert self.demo is not None, "the step is a demonstration"
        if self.demo.start is not None:
            raise InvalidEvent(
                "the start is already chosen", hint="move, or restart the demonstration"
            )
        state = _cell_state(world, data.get("cell"), "cell")
        if world.is_goal[state]:
            raise InvalidEvent(
                f"{world.map.cell(state)} is a goal; a demonstration starts on a free cell"
            )
        budget = budgets.for_start(state)
        self.demo.start = self.demo.position = state
        self.demo.states = [state]
        records.append(
            (
                EventType.CHOOSE_START,
                {
                    "cell": list(world.map.cell(state)),
                    "budget": budget.moves,
                    "target": budget.target,
                    "preferred_within": budget.preferred_within,
                    "distance_preferred": budget.distance_preferred,
                    "distance_non_preferred": budget.distance_non_preferred,
                },
            )
        )
        self.demo.budget = budget

    def _on_move(self, data: EventData, records: Records) -> None:
        world, _ = self.demo_world()
        assert self.demo is not None, "the step is a demonstration"
        if self.demo.start is None:
            raise InvalidEvent("choose a start cell first")
        action_name = Move.of(data).action
        action = ACTIONS.index(action_name)
        u = stream_uniform(self.seed, "move", self.moves_drawn)
        self.moves_drawn += 1
        before = self.demo.position
        assert before is not None and self.demo.budget is not None  # (the start is chosen)
        actual, after = world.outcome(before, action, u)
        self.demo.actions.append(action)
        self.demo.states.append(after)
        self.demo.position = after
        self.demo.last_slip = ACTIONS[actual] if actual != action else None
        records.append(
            (
                EventType.MOVE,
                {
                    "action": action_name,
                    "actual": ACTIONS[actual],
                    "slipped": actual != action,
                    "u": u,
                    "from": list(world.map.cell(before)),
                    "to": list(world.map.cell(after)),
                    "moves_used": self.demo.moves_used,
                    "budget": self.demo.budget.moves,
                },
            )
        )
        if world.is_goal[after]:
            self._finish_demo(True, DemoEndReason.GOAL, records)
        elif self.demo.moves_used >= self.demo.budget.moves:
            self._finish_demo(False, DemoEndReason.BUDGET, records)

    def _on_restart_demo(self, data: EventData, records: Records) -> None:
        records.append((EventType.RESTART_DEMO, {}))
        assert self.demo is not None, "the step is a demonstration"
        if self.demo.start is not None:
            self._finish_demo(False, DemoEndReason.ABANDONED, records)

    def _on_interrupt_demo(self, data: EventData, records: Records) -> None:
        records.append((EventType.INTERRUPT_DEMO, {}))
        assert self.demo is not None, "the step is a demonstration"
        if self.demo.start is not None:
            self._finish_demo(False, DemoEndReason.INTERRUPTED, records)

    def _finish_demo(self, valid: bool, reason: DemoEndReason, records: Records) -> None:
        world, _ = self.demo_world()
        assert self.demo is not None and self.demo.budget is not None  # (started)
        practice = self.step.name == StepName.PRACTICE
        demo = Demonstration(tuple(self.demo.states), tuple(self.demo.actions))
        record = {
            "practice": practice,
            "valid": valid,
            "reason": reason,
            "attempt": self.demo.number,
            **demo.to_json(world),
            "target": self.demo.budget.target,
            "budget": self.demo.budget.moves,
            "goal": world.map.kind(demo.terminal) if valid else None,
        }
        if not practice:
            record["set"] = self.sets_done + 1
        records.append((EventType.DEMO_END, record))
        if practice:
            if valid:
                self._go_practice_feedback(records)
            else:
                # `handle` logs the fresh attempt's step record (the step object changed).
                self._start_demo(practice=True, number=self.demo.number + 1)
            return
        if valid:
            self.valid_demos.append(demo)
            if len(self.valid_demos) % self.config.demos_per_set == 0:
                self._learning_pending = True  # `finish_learning` learns, after logging
                return
        next_number = self.demo.number + 1
        # The step name stays 'demonstration', but the step object is new, so `handle` logs
        # one step record for the fresh attempt (appending one here too logged it twice).
        self._start_demo(practice=False, number=next_number)

    def _go_practice_feedback(self, records: Records) -> None:
        world = self.practice_world
        policy = practice_policy(world, self.config.practice.policy)
        terminals = frozenset(int(g) for g in world.map.goals)
        summary = summarise_rollouts(world, policy, terminals)
        sample = sample_from_summary(
            world,
            policy,
            summary,
            terminals,
            self.config.explanations_shown,
            _sub_seed(self.seed, "practice", 0),
        )
        self.step = Step(
            StepName.PRACTICE_FEEDBACK,
            PracticeFeedbackInfo(
                # the study's configured notice (texts.practice_notice), not a fixed text
                label=(
                    self.config.texts.practice_notice
                    or "Practice feedback from a pre-defined robot, not from your teaching."
                ),
                trajectories=tuple(t.to_json(world) for t in sample),
                performance=summary.performance,
            ),
        )

    # ------------------------------------------------------------------- learning
    def _learn(self, records: Records) -> None:
        if self.warm_start and self.reward is not None:
            result = self.learner.fit(self.world, self.valid_demos, initial_reward=self.reward)
        else:
            result = self.learner.fit(self.world, self.valid_demos)
        self.reward = result.reward
        self.sets_done += 1
        terminals = frozenset(d.terminal for d in self.valid_demos)
        summary = summarise_rollouts(self.world, result.policy, terminals)
        masks = success_masks(summary, self.budgets)
        performances = rates(masks)
        self.policy = result.policy
        outcome = np.full(self.world.n_states, -1)
        outcome[summary.starts] = summary.outcome
        self.outcome = outcome
        self.explanations = self._explain(result.policy, summary, masks, terminals)
        self.terminals = terminals
        definition = self.config.performance
        entry = {
            "set": self.sets_done,
            "demonstrations": len(self.valid_demos),
            "performance": performances[definition],
            "goal_reach_rate": summary.goal_reach_rate,
        }
        self.history.append(entry)
        reached = entry["performance"] > self.config.performance_threshold
        if (
            reached and self.sets_done >= self.config.min_sets
        ) or self.sets_done >= self.config.max_sets:
            self.task_ended = True
        records.append(
            (
                EventType.LEARNED,
                as_schema(
                    EventType.LEARNED,
                    {
                        **entry,
                        "performance_definition": definition,
                        "performances": performances,
                        "learner": result.learner,
                        "iterations": result.iterations,
                        "fit_seconds": result.fit_seconds + result.plan_seconds,
                        **learner_transparency(result),
                        "terminals": [list(self.world.map.cell(s)) for s in sorted(terminals)],
                        "policy": _grid(
                            self.world,
                            {
                                int(s): ACTIONS[int(result.policy[s])]
                                for s in self.world.start_states
                            },
                        ),
                        "outcome": _grid(
                            self.world,
                            {
                                int(s): OUTCOMES[int(o)]
                                for s, o in zip(summary.starts, summary.outcome, strict=True)
                            },
                        ),
                        "reward": [round(float(r), 10) for r in result.reward],
                        "explanations": self.explanations,
                        "threshold_reached": reached,
                        "task_ended": self.task_ended,
                    },
                    self.schema,
                ),
            )
        )
        self.step = Step(
            StepName.PERFORMANCE,
            PerformanceInfo(
                set=self.sets_done,
                history=tuple(self.history),
                threshold=self.config.performance_threshold,
                task_ended=self.task_ended,
                threshold_reached=reached,
                min_sets=self.config.min_sets,
                performance_definition=definition,
            ),
        )

    def _explain(
        self,
        policy: np.ndarray,
        summary: RolloutSummary,
        masks: dict[str, np.ndarray],
        terminals: frozenset[int],
    ) -> list[dict[str, Any]]:
        """The explainer's trajectories, successful as the configured performance definition
        says (T_u: as `lfdtui.explain` labels them)."""
        definition = self.config.performance
        sample = self.explainer.sample(
            self.world,
            policy,
            dataclasses.replace(summary, successful=masks[definition]),
            terminals,
            self.config.explanations_shown,
            _sub_seed(self.seed, "explain", self.sets_done),
            self.seed,
            lambda rollouts: success_masks(rollouts, self.budgets)[definition],
        )
        return [t.to_json(self.world) for t in sample]

    def _go_explanation(self) -> None:
        self.step = Step(
            StepName.EXPLANATION,
            ExplanationInfo(
                self.sets_done,
                tuple(self.explanations),
                final=self.prediction_phase == PredictionPhase.FINAL_DONE,
            ),
        )

    def _after_set(self) -> None:
        """After a set's performance (and explanation): initial predictions once, then decide."""
        if self.sets_done == 1 and self.prediction_phase is None:
            self._start_predictions(PredictionPhase.INITIAL)
        else:
            self._decide_next()

    def _decide_next(self, transition: str = "") -> None:
        """Next set while the task runs; once it has ended, the choice (or, at max sets, the
        end)."""
        if not self.task_ended:
            self._start_set(transition)
        elif self.sets_done < self.config.max_sets or self.config.allow_continue_after_max:
            self.step = Step(
                StepName.AFTER_TASK,
                AfterTaskInfo(self.sets_done, tuple(self.history), self.config.max_sets),
            )
        else:
            self._start_predictions(PredictionPhase.FINAL)

    def _on_after_task(self, data: EventData, records: Records) -> None:
        choice = AfterTask.of(data).choice
        records.append((EventType.AFTER_TASK, {"choice": choice, "set": self.sets_done}))
        if choice == AfterTaskChoice.CONTINUE:
            self._start_set()
        else:
            self._start_predictions(PredictionPhase.FINAL)

    # ----------------------------------------------------------------- predictions
    def _start_predictions(self, phase: PredictionPhase) -> None:
        self.prediction_phase = phase
        self._draw_predictions("action")

    def _draw_predictions(self, kind: str) -> None:
        """The cells of a prediction sub-task, by ``[protocol] prediction_cells``:
        ``independent`` draws afresh for each phase; ``same`` repeats the initial phase's
        draw in the final phase (the same stream index, so the same cells); ``stratified``
        draws goal-prediction cells one from each answer the robot's policy has (preferred,
        non-preferred, none), then the rest at random, in a random order."""
        n = self.config.action_predictions if kind == "action" else self.config.goal_predictions
        mode = self.config.prediction_cells
        assert self.prediction_phase is not None, "a prediction phase has begun"
        phase_offset = (
            0
            if mode == "same"
            else {PredictionPhase.INITIAL: 0, PredictionPhase.FINAL: 2}[self.prediction_phase]
        )
        rng = stream_rng(self.seed, "predictions", phase_offset + (0 if kind == "action" else 1))
        starts = self.world.start_states
        n = min(n, len(starts))
        if mode == "stratified" and kind == "goal":
            assert self.outcome is not None, "(after learning)"
            self.predictions = _stratified_draw(rng, starts, self.outcome[starts], n)
        else:
            self.predictions = [int(s) for s in rng.choice(starts, size=n, replace=False)]
        self.prediction_index = 0
        self._go_prediction(kind)

    def _go_prediction(self, kind: str) -> None:
        assert self.prediction_phase is not None, "a prediction phase has begun"
        state = self.predictions[self.prediction_index]
        name = StepName.ACTION_PREDICTION if kind == "action" else StepName.GOAL_PREDICTION
        self.step = Step(
            name,
            PredictionInfo(
                self.prediction_phase,
                self.prediction_index + 1,
                len(self.predictions),
                list(self.world.map.cell(state)),
                tuple(list(self.world.map.cell(s)) for s in self.predictions),
            ),
        )

    def _prediction_answer(self, data: EventData, kind: str, records: Records) -> None:
        state = self.predictions[self.prediction_index]
        assert self.policy is not None and self.outcome is not None, "(after learning)"
        if kind == "action":
            prediction = PredictAction.of(data)
            answer, certainty = prediction.action, prediction.certainty
            correct = ACTIONS[int(self.policy[state])]
        else:
            guess = PredictGoal.of(data)
            answer, certainty = guess.goal, guess.certainty
            correct = OUTCOMES[int(self.outcome[state])]
        event = EventType.PREDICT_ACTION if kind == "action" else EventType.PREDICT_GOAL
        records.append(
            (
                event,
                {
                    "phase": self.prediction_phase,
                    "index": self.prediction_index + 1,
                    "cell": list(self.world.map.cell(state)),
                    kind: answer,
                    "certainty": certainty,
                    "correct_answer": correct,
                    "correct": answer == correct,
                },
            )
        )
        self.prediction_index += 1
        if self.prediction_index < len(self.predictions):
            self._go_prediction(kind)
        elif kind == "action":
            self._draw_predictions("goal")
        elif self.prediction_phase == PredictionPhase.INITIAL:
            self.prediction_phase = PredictionPhase.INITIAL_DONE
            self._decide_next(self.config.texts.after_predictions)
        else:
            self.prediction_phase = PredictionPhase.FINAL_DONE
            if self.arm.explains_at_end:
                self._go_explanation()
            else:
                self._go_survey()

    def _on_predict_action(self, data: EventData, records: Records) -> None:
        self._prediction_answer(data, "action", records)

    def _on_predict_goal(self, data: EventData, records: Records) -> None:
        self._prediction_answer(data, "goal", records)

    # ------------------------------------------------------------- survey, debrief
    def _go_survey(self) -> None:
        self.step = Step(StepName.SURVEY, ItemsInfo(_items(self.config.texts.survey)))

    def _on_survey(self, data: EventData, records: Records) -> None:
        answers = _check_scale_answers(data.get("answers"), self.config.texts.survey)
        feedback = data.get("feedback", "")
        if not isinstance(feedback, str):
            raise InvalidEvent("feedback must be text")
        records.append((EventType.SURVEY, {"answers": answers, "feedback": feedback}))
        completion = completion_of(self.config)
        if completion:  # schema 2: what the participant is given to confirm taking part
            records.append((EventType.COMPLETION, completion))
        self.step = Step(StepName.DEBRIEF, DebriefInfo(self.config.texts.debrief, **completion))


@lru_cache(maxsize=8)
def world_and_budgets(
    map_text: str | None, map_name: str, slip: float, budget: BudgetRule
) -> tuple[GridWorld, BudgetTable]:
    """The grid world of a map (its logged text, else the named map) and its budget table,
    built once per process for each map: many sessions in one worker share them (both are
    read-only once built)."""
    grid = parse_map(map_text, f"{map_name} (logged)") if map_text else load_map(map_name)
    world = GridWorld(grid, slip)
    return world, BudgetTable(world, budget)


def completion_of(config: StudyConfig) -> dict[str, str]:
    """The study's ``[completion]`` as logged: ``{"code": ..., "redirect_url": ...}`` with
    only the keys it sets ({} when it sets none)."""
    out = {"code": config.completion_code, "redirect_url": config.completion_url}
    return {key: value for key, value in out.items() if value}


def _shown_in_full(data: EventData) -> dict[str, bool]:
    """The view's report that every line of the step's text was on screen (schema 2): logged
    as given when it is a boolean; events without it (simulated teachers, schema-1 logs) log
    nothing."""
    shown = data.get("shown_in_full")
    if shown is None:
        return {}
    if not isinstance(shown, bool):
        raise InvalidEvent("'shown_in_full' must be true or false")
    return {"shown_in_full": shown}


def _learner_kwargs(config: StudyConfig, schema: int, kernel: str | None = None) -> dict[str, Any]:
    """The learner's settings, plus the study's ``world.discount`` when the learner plans with
    a discount (MaxEnt IRL does; behavioural cloning has none). Without this the configured
    discount was silently ignored and the learner's own default (0.9) used. A log of an
    older `schema` replays with the settings its lfdtui fitted with (`learner_defaults`).
    `kernel` (``numpy`` or ``compiled``) replaces a kernel the study leaves to ``auto``: how
    the session's use (a participant waiting, a batch) or its log's fits say to run it."""
    kwargs = dict(config.learner_settings)
    spec = LEARNER_SPECS.get(config.learner)
    if spec is not None and spec.plans_with_discount:
        kwargs.setdefault("discount", config.discount)
    if (
        kernel is not None
        and spec is not None
        and "kernel" in spec.settings
        and kwargs.get("kernel", "auto") == "auto"
    ):
        kwargs["kernel"] = kernel
    return {**learner_defaults(config.learner, schema), **kwargs}


def _stratified_draw(
    rng: np.random.Generator, starts: np.ndarray, answers: np.ndarray, n: int
) -> list[int]:
    """n of `starts` (M,): one at random per distinct answer in `answers` (M,) (in OUTCOMES
    order, while n allows), the rest at random from the others; then shuffled."""
    chosen: list[int] = []
    for answer in range(len(OUTCOMES)):
        group = starts[answers == answer]
        if len(group) and len(chosen) < n:
            chosen.append(int(rng.choice(group)))
    rest = np.setdiff1d(starts, chosen)
    chosen += [int(s) for s in rng.choice(rest, size=n - len(chosen), replace=False)]
    return [chosen[i] for i in rng.permutation(len(chosen))]


def learner_transparency(result: LearnResult) -> dict[str, Any]:
    """What a ``learned`` record says about the fit itself: the effective settings, whether
    the optimiser converged, its final objective and largest gradient component (None for a
    learner without an optimiser, e.g. behavioural cloning)."""
    info = result.info
    return {
        "learner_settings": info.get("settings", {}),
        "converged": info.get("converged"),
        "objective": info.get("objective"),
        "gradient_norm": info.get("gradient_norm"),
    }


def _sub_seed(seed: int, stream: str, index: int) -> int:
    return int(stream_rng(seed, stream, index).integers(2**63 - 1))


def _grid(world: GridWorld, values: dict[int, Any]) -> list[list[Any]]:
    """rows x cols list with values[state] per cell, None elsewhere."""
    rows, cols = world.map.shape
    out: list[list[Any]] = [[None] * cols for _ in range(rows)]
    for state, value in values.items():
        r, c = world.map.cell(state)
        out[r][c] = value
    return out


def _items(items: Iterable[SurveyItem]) -> tuple[dict[str, Any], ...]:
    return tuple(
        {"id": i.id, "text": i.text, "low": i.low, "high": i.high, "reverse": i.reverse}
        for i in items
    )


def _check_scale_answers(answers: object, items: Sequence[SurveyItem]) -> dict[str, int]:
    if not isinstance(answers, dict):
        raise InvalidEvent(f"'answers' must map each item id to a rating {SCALE_TEXT}")
    ids = [i.id for i in items]
    missing = [i for i in ids if i not in answers]
    extra = [k for k in answers if k not in ids]
    if missing or extra:
        raise InvalidEvent(
            f"answers must cover exactly the items {ids}",
            hint=f"missing {missing}, unknown {extra}",
        )
    for key in ids:
        value = answers[key]
        if not isinstance(value, int) or isinstance(value, bool) or value not in CERTAINTY:
            raise InvalidEvent(
                f"answer {key!r} must be an integer from {SCALE_WORDS}, got {value!r}"
            )
    return {k: answers[k] for k in ids}


def _cell_state(world: GridWorld, cell: object, key: str) -> int:
    if (
        not isinstance(cell, (list, tuple))
        or len(cell) != 2
        or not all(isinstance(v, int) and not isinstance(v, bool) for v in cell)
    ):
        raise InvalidEvent(f"{key!r} must be a [row, col] pair")
    try:
        return world.map.state(tuple(cell))
    except ValueError as exc:
        raise InvalidEvent(str(exc)) from None


Handler = Callable[["StudyEngine", EventData, Records], None]
"""An event's handler: (engine, event data, records to append to)."""


@dataclass(frozen=True)
class StepRule:
    """A step's place in the protocol: the input events it accepts, each with its handler,
    and the steps that may follow it (a resume may also re-enter the step it stopped in)."""

    events: Mapping[EventType, Handler]
    next: frozenset[StepName]


_DEMO_EVENTS: Mapping[EventType, Handler] = {
    EventType.CHOOSE_START: StudyEngine._on_choose_start,
    EventType.MOVE: StudyEngine._on_move,
    EventType.RESTART_DEMO: StudyEngine._on_restart_demo,
    EventType.INTERRUPT_DEMO: StudyEngine._on_interrupt_demo,
}
_CONTINUE: Mapping[EventType, Handler] = {EventType.CONTINUE: StudyEngine._on_continue}


def _rule(events: Mapping[EventType, Handler], *next_steps: StepName) -> StepRule:
    return StepRule(events, frozenset(next_steps))


FLOW: dict[StepName, StepRule] = {
    StepName.STATEMENT: _rule(_CONTINUE, StepName.CONSENT),
    StepName.CONSENT: _rule({EventType.CONSENT: StudyEngine._on_consent}, StepName.DEMOGRAPHICS),
    StepName.DEMOGRAPHICS: _rule(
        {EventType.DEMOGRAPHICS: StudyEngine._on_demographics},
        StepName.INSTRUCTIONS,
        StepName.PRACTICE,
    ),
    StepName.INSTRUCTIONS: _rule(_CONTINUE, StepName.INSTRUCTIONS, StepName.PRACTICE),
    StepName.PRACTICE: _rule(_DEMO_EVENTS, StepName.PRACTICE, StepName.PRACTICE_FEEDBACK),
    StepName.PRACTICE_FEEDBACK: _rule(_CONTINUE, StepName.DEMONSTRATION),
    StepName.DEMONSTRATION: _rule(_DEMO_EVENTS, StepName.DEMONSTRATION, StepName.PERFORMANCE),
    StepName.PERFORMANCE: _rule(
        _CONTINUE,
        StepName.EXPLANATION,
        StepName.ACTION_PREDICTION,
        StepName.DEMONSTRATION,
        StepName.AFTER_TASK,
    ),
    StepName.EXPLANATION: _rule(
        _CONTINUE,
        StepName.ACTION_PREDICTION,
        StepName.DEMONSTRATION,
        StepName.AFTER_TASK,
        StepName.SURVEY,
    ),
    StepName.ACTION_PREDICTION: _rule(
        {EventType.PREDICT_ACTION: StudyEngine._on_predict_action},
        StepName.ACTION_PREDICTION,
        StepName.GOAL_PREDICTION,
    ),
    StepName.GOAL_PREDICTION: _rule(
        {EventType.PREDICT_GOAL: StudyEngine._on_predict_goal},
        StepName.GOAL_PREDICTION,
        StepName.ACTION_PREDICTION,
        StepName.DEMONSTRATION,
        StepName.AFTER_TASK,
        StepName.EXPLANATION,
        StepName.SURVEY,
    ),
    StepName.AFTER_TASK: _rule(
        {EventType.AFTER_TASK: StudyEngine._on_after_task},
        StepName.DEMONSTRATION,
        StepName.ACTION_PREDICTION,
    ),
    StepName.SURVEY: _rule({EventType.SURVEY: StudyEngine._on_survey}, StepName.DEBRIEF),
    StepName.DEBRIEF: _rule(_CONTINUE),
    StepName.ENDED: _rule({}),
}
"""The protocol's flow, written once: per step, the events it accepts with their handlers, and
the steps that may follow it. The engine dispatches by it and `check_protocol` checks logs by it."""
ANYTIME_HANDLERS: Mapping[EventType, Handler] = {
    EventType.ABORT: StudyEngine._on_abort,
    EventType.QUIT: StudyEngine._on_quit,
    EventType.RESUMED: StudyEngine._on_resumed,
    EventType.NOTE: StudyEngine._on_note,
}
"""The handlers of `ANYTIME_EVENTS`."""
STEP_EVENTS: dict[StepName, frozenset[EventType]] = {
    name: frozenset(rule.events) for name, rule in FLOW.items()
}
"""Per step, the input events it accepts (read from `FLOW`)."""


class LoggedEvents(Protocol):
    """What `check_protocol` reads of a log (the store's `SessionLog` is one)."""

    events: list[dict[str, Any]]

    def line_of(self, index: int) -> int:
        """The file line of event `index`."""
        ...


def check_protocol(log: LoggedEvents) -> list[str]:
    """Order problems in a parsed session log: steps out of order, inputs in the wrong step.

    Cheap (no learning is recomputed); `lfdtui replay --verify` checks everything else.
    """
    problems = []
    current: StepName | None = None
    ended, resuming = None, False
    for index, event in enumerate(log.events):
        kind, where = event.get("type"), f"line {log.line_of(index)}"
        if ended and kind != EventType.RESUMED:
            problems.append(f"{where}: {kind!r} after the session ended ({ended})")
            break
        if kind == EventType.STEP:
            name = event.get("name")
            if not isinstance(name, str) or name not in FLOW:
                problems.append(f"{where}: unknown step {name!r}")
                continue  # keep the last known step
            if current is None:
                if name != StepName.STATEMENT:
                    problems.append(
                        f"{where}: the first step is {name!r}, not {StepName.STATEMENT!r}"
                    )
            elif name not in FLOW[current].next and not (resuming and name == current):
                problems.append(f"{where}: step {name!r} cannot follow {current!r}")
            current, resuming = StepName(name), False
        elif kind == EventType.END:
            ended = event.get("how")
        elif kind == EventType.RESUMED:
            ended, resuming = None, True
        elif kind in INPUT_EVENTS and kind not in ANYTIME_EVENTS:
            if current is None or kind not in FLOW[current].events:
                problems.append(f"{where}: {kind!r} is not valid during step {current!r}")
    return problems
