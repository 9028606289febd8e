"""Teacher models: simulated participants that behave like people, not random clickers.

Every model sees only what a participant sees: the map, its own demonstrations and slips,
the robot's performance after each set, and the explanatory trajectories when the condition
shows them. None reads the robot's policy.

Common behaviour (`ModelTeacher`):

- **Driving**: a noisy-rational (Boltzmann) choice of key: P(a) ∝ exp(-beta * E[d(s')]),
  where E[d(s')] is the expected shortest-path distance to the goal the budget rule asks
  for after pressing `a` under the slip. It re-plans after every slip (the choice depends
  only on where the robot is now). `beta` = 3 picks the best key about 90% of the time.
- **Predictions** from a mental model that improves with what the teacher has seen: for a
  cell on an explanatory trajectory it has seen, the robot's move and end there (most recent
  set first); else the move it demonstrated there itself; else the move of the nearest cell
  it knows; with no knowledge, a move toward the nearest goal. After every set each
  remembered trajectory cell is forgotten with probability `memory_decay`. Each answer is a
  lapse (a random answer) with probability `lapse_initial` / `lapse_final` (by prediction
  phase). Certainty: the participant's own `certainty_mean` plus `certainty_knowledge` per
  knowledge level (seen 3, demonstrated 2, inferred 1, guess 0; centred on 1.5), plus
  Gaussian noise (sd `certainty_noise`), rounded and clipped to 1-7.
- **Response times** (`seconds`): a lognormal draw (log-sd `rt_sigma`) around the
  participant's median for the sub-task (`rt_move`, `rt_action_prediction`, ...); a guessed
  prediction takes up to `rt_uncertainty` longer. They drive a simulated clock, so a simulated
  log's ``t_mono`` is the population's response-time model, never a computer's speed.
- **Survey**: Q1 (satisfaction) and Q3 (teaching) follow the last performance; Q2
  (understanding) is higher for a teacher that has seen trajectories; Q4 (mental demand)
  centres on 4; all with noise, clipped to 1-7. It finishes when it may.

Start choice is what distinguishes the models:

- `ironing` (the NF participant who "irons out a path"): its first start is, with probability
  `prefer_preferred`, a start from which the preferred goal is within budget (the goal the
  instructions put first), else any start; then it demonstrates from the same region again —
  a start within `home_radius` moves (Manhattan) of its first start — exploring a random
  start with probability `explore`; after `give_up_after` invalid demonstrations in a row
  it starts afresh, its next start chosen as its first one was.
- `adaptive` (the EF participant who learns "it's not going to learn from one side") reads
  what the explanations show. After each explanation it draws up lessons: a cell on or next
  to its demonstrations where a shown trajectory moves away from the goal it demonstrated
  there (a robot that does not generalise what it was taught), or the start of a shown
  failure that passes on or next to its demonstrations, is re-taught;
  only when there is nothing to re-teach does it explore the starts of the shown failures
  elsewhere. Each start takes the next lesson with probability `uptake` times its trust,
  0.5 ** strikes, where a strike is an explanation contradicting its demonstrations or a
  set that followed a lesson without raising performance; otherwise it irons. It never
  reads the condition: without explanations (condition NF, before the final one) it behaves
  exactly like `ironing`, and shown a sham explainer's decoy trajectories it reads them the
  same way.
- `null` sees every explanation and ignores it (starts and predictions alike), so it behaves
  identically in EF and NF: a power run with it measures the analysis's false-positive rate.

Parameters come from a population (`lfdtui.sim.population`): each participant draws its own.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence

import numpy as np

from lfdtui.explain import OUTCOMES
from lfdtui.sim.teachers import BasicTeacher
from lfdtui.study.engine import StudyEngine
from lfdtui.study.steps import ExplanationInfo, ItemsInfo, PerformanceInfo, PredictionInfo, Step
from lfdtui.study.vocab import StepName
from lfdtui.world import ACTIONS

FIXED_PARAMETERS = {
    "beta": 3.0,
    "explore": 0.05,
    "home_radius": 3,
    "prefer_preferred": 0.7,
    "uptake": 1.0,
    "memory_decay": 0.0,
    "lapse_initial": 0.1,
    "lapse_final": 0.1,
    "certainty_mean": 4.5,
    "certainty_knowledge": 1.0,
    "certainty_noise": 0.8,
    "rt_read": 8.0,
    "rt_choose_start": 3.0,
    "rt_move": 0.5,
    "rt_explanation": 20.0,
    "rt_action_prediction": 6.0,
    "rt_goal_prediction": 5.0,
    "rt_survey": 25.0,
    "rt_sigma": 0.35,
    "rt_uncertainty": 0.5,
    "give_up_after": 5,
}
"""A teacher's parameters without a population (every one the same; a population overrides)."""

RESPONSE_TIME = {
    "choose_start": "rt_choose_start",
    "move": "rt_move",
    "predict_action": "rt_action_prediction",
    "predict_goal": "rt_goal_prediction",
    "survey": "rt_survey",
    "demographics": "rt_survey",
}
"""Which response-time parameter times each event (others: rt_read; see `seconds`)."""


def choice_cdf(p: np.ndarray) -> list[float]:
    """The cumulative sum `Generator.choice(len(p), p=p)` searches, normalised as it does."""
    cdf = np.cumsum(p)
    cdf /= cdf[-1]
    return cdf.tolist()


def draw_from_cdf(rng: np.random.Generator, cdf: list[float]) -> int:
    """The index `rng.choice(len(p), p=p)` draws when `cdf` is `choice_cdf(p)`: the same one
    uniform draw and the same search, without its argument checks (a simulated move is drawn
    about a thousand times per session, where those checks were half the draw's cost)."""
    return bisect.bisect_right(cdf, rng.random())


class ModelTeacher(BasicTeacher):
    """Shared behaviour of the model teachers; subclasses choose the starts."""

    name = "model"
    uses_feedback = False

    def __init__(
        self,
        rng: np.random.Generator,
        parameters: dict | None = None,
        time_rng: np.random.Generator | None = None,
    ):
        super().__init__(rng)
        self.parameters = {**FIXED_PARAMETERS, **(parameters or {})}
        p = self.parameters
        self.prefer_preferred = p["prefer_preferred"]
        self.beta = p["beta"]
        self.explore = p["explore"]
        self.home_radius = int(p["home_radius"])
        self.time_rng = time_rng or np.random.default_rng(0)
        self.home: int | None = None
        self.demonstrated: dict[int, int] = {}  # state -> last action demonstrated there
        self.demo_goal: dict[int, str] = {}  # state -> goal kind its demonstration reached
        self.seen_move: dict[int, int] = {}  # state -> robot's next state, from explanations
        self.seen_end: dict[int, str] = {}  # state -> outcome of the trajectory through it
        self.last_explanation: Sequence[dict] = ()
        self.seen_any = False
        self.last_performance = 0.0
        self.last_level = 3
        self._observed_step: Step | None = None
        self._remembered = 0
        self._move_cdfs: dict[tuple[int, str, int], list[float]] = {}
        self._valid_before: int | None = None  # valid demonstrations at the last study start
        self._failures = 0  # invalid study demonstrations in a row

    # -------------------------------------------------------------------- observing
    def act(self, engine: StudyEngine) -> tuple[str, dict]:
        self._observe(engine)
        return self.act_on_step(engine) or super().act(engine)

    def _observe(self, engine: StudyEngine) -> None:
        self._remember_demonstrations(engine)
        step = engine.step
        if step is self._observed_step:
            return
        self._observed_step = step
        if step.name == StepName.EXPLANATION:
            assert isinstance(step.info, ExplanationInfo)
            self._see_trajectories(engine, step.info.trajectories)
        elif step.name == StepName.PERFORMANCE:
            assert isinstance(step.info, PerformanceInfo)
            self.last_performance = step.info.history[-1]["performance"]
            self._forget()

    def _forget(self) -> None:
        """Each remembered cell of a seen trajectory is forgotten with p = memory_decay."""
        decay = self.parameters["memory_decay"]
        if not decay or not self.seen_end:
            return
        for state in sorted(self.seen_end):
            if self.rng.random() < decay:
                self.seen_end.pop(state)
                self.seen_move.pop(state, None)

    def _see_trajectories(self, engine: StudyEngine, trajectories: Sequence[dict]) -> None:
        world = engine.world
        self.last_explanation = trajectories
        self.seen_any = True
        for trajectory in trajectories:
            states = [world.map.state(tuple(c)) for c in trajectory["states"]]
            end = world.map.kind(states[-1]) if trajectory["end_reason"] == "goal" else "none"
            for here, there in zip(states, states[1:], strict=False):
                self.seen_move[here] = there
                self.seen_end[here] = end
            self.seen_end[states[-1]] = end

    def _remember_demonstrations(self, engine: StudyEngine) -> None:
        """Take in the teacher's own valid demonstrations since the last look."""
        for demo in engine.valid_demos[self._remembered :]:
            kind = engine.world.map.kind(demo.terminal)
            for state, action in zip(demo.states, demo.actions, strict=False):
                self.demonstrated[state] = action
                self.demo_goal[state] = kind
        self._remembered = len(engine.valid_demos)

    # --------------------------------------------------------------- demonstrating
    def next_move(self, world, demo) -> int:
        """A Boltzmann choice over keys by expected distance to the target after the move
        (its distribution worked out once per cell and target: it depends on nothing else)."""
        key = (id(world), demo.budget.target, demo.position)
        if key not in self._move_cdfs:
            self._move_cdfs[key] = choice_cdf(self._key_probabilities(world, *key[1:]))
        return draw_from_cdf(self.rng, self._move_cdfs[key])

    def _key_probabilities(self, world, target: str, position: int) -> np.ndarray:
        """(A,) probability of pressing each key at `position` on the way to `target`."""
        distance = self._distance(world, target).astype(float)
        expected = (world.probabilities[position] * distance[world.successors[position]]).sum(
            axis=1
        )  # (A,)
        weights = np.exp(-self.beta * (expected - expected.min()))
        return weights / weights.sum()

    def choose_start(self, engine: StudyEngine, world, budgets) -> int:
        starts = world.start_states
        if world is not engine.world:  # the practice map: anywhere
            return int(self.rng.choice(starts))
        if self._failed_in_a_row(engine) >= self.parameters["give_up_after"]:
            self._failures, self.home = 0, None  # afresh: a first start again
        if self.home is None and self.rng.random() < self.prefer_preferred:
            towards_preferred = starts[budgets.targets_preferred[starts]]
            starts = towards_preferred if len(towards_preferred) else starts
        start = self.study_start(engine, world, starts)
        if self.home is None:
            self.home = start
        return start

    def _failed_in_a_row(self, engine: StudyEngine) -> int:
        """Invalid study demonstrations since the last valid one (asked once per start)."""
        valid = len(engine.valid_demos)
        if self._valid_before is not None:
            self._failures = 0 if valid > self._valid_before else self._failures + 1
        self._valid_before = valid
        return self._failures

    def study_start(self, engine: StudyEngine, world, starts: np.ndarray) -> int:
        return self._ironing_start(world, starts)

    def _ironing_start(self, world, starts: np.ndarray) -> int:
        if self.home is None or self.rng.random() < self.explore:
            return int(self.rng.choice(starts))
        cells = world.map.cells
        near = starts[np.abs(cells[starts] - cells[self.home]).sum(axis=1) <= self.home_radius]
        return int(self.rng.choice(near if len(near) else starts))

    # ----------------------------------------------------------------- predicting
    def _predict_move(self, world, state: int) -> tuple[int, int]:
        """(action index, knowledge level 3 seen .. 0 guess)."""
        if state in self.seen_move:
            return _action_between(world, state, self.seen_move[state]), 3
        if state in self.demonstrated:
            return self.demonstrated[state], 2
        known = {
            **self.demonstrated,
            **{s: _action_between(world, s, t) for s, t in self.seen_move.items()},
        }
        if known:
            cells = world.map.cells
            keys = np.array(sorted(known))
            nearest = int(keys[np.argmin(np.abs(cells[keys] - cells[state]).sum(axis=1))])
            return known[nearest], 1
        distance = self._distance(world, "any").astype(float)
        distance[distance < 0] = np.inf
        return int(np.argmin(distance[world.next_state[state]])), 0

    def _predict_goal(self, world, state: int) -> tuple[str, int]:
        if state in self.seen_end:
            return self.seen_end[state], 3
        if state in self.demo_goal:
            return self.demo_goal[state], 2
        if self.demo_goal:
            cells = world.map.cells
            keys = np.array(sorted(self.demo_goal))
            nearest = int(keys[np.argmin(np.abs(cells[keys] - cells[state]).sum(axis=1))])
            return self.demo_goal[nearest], 1
        return "preferred", 0

    def _certainty(self, level: int) -> int:
        """The participant's own level, a small knowledge effect (centred), answer noise."""
        p = self.parameters
        mean = p["certainty_mean"] + p["certainty_knowledge"] * (level - 1.5)
        return int(np.clip(round(mean + self.rng.normal(0, p["certainty_noise"])), 1, 7))

    def _lapse(self, step) -> bool:
        phase = step.info.phase
        return self.rng.random() < self.parameters[f"lapse_{phase}"]

    def seconds(self, event_type: str) -> float:
        """Simulated seconds the participant takes before `event_type` (a lognormal draw
        around its own median for the sub-task; a guessed prediction takes longer)."""
        p = self.parameters
        median = p[RESPONSE_TIME.get(event_type, "rt_read")]
        if event_type in ("predict_action", "predict_goal"):
            median *= 1 + p["rt_uncertainty"] * (3 - self.last_level) / 3
        return float(median * np.exp(self.time_rng.normal(0.0, p["rt_sigma"])))

    def act_on_step(self, engine: StudyEngine) -> tuple[str, dict] | None:
        step = engine.step
        world = engine.world
        if step.name == StepName.ACTION_PREDICTION:
            assert isinstance(step.info, PredictionInfo)
            state = world.map.state(tuple(step.info.cell))
            action, level = self._predict_move(world, state)
            if self._lapse(step):
                action, level = int(self.rng.integers(len(ACTIONS))), 0
            self.last_level = level
            return "predict_action", {
                "action": ACTIONS[action],
                "certainty": self._certainty(level),
            }
        if step.name == StepName.GOAL_PREDICTION:
            assert isinstance(step.info, PredictionInfo)
            state = world.map.state(tuple(step.info.cell))
            goal, level = self._predict_goal(world, state)
            if self._lapse(step):
                goal, level = OUTCOMES[int(self.rng.integers(len(OUTCOMES)))], 0
            self.last_level = level
            return "predict_goal", {"goal": goal, "certainty": self._certainty(level)}
        if step.name == StepName.SURVEY:
            assert isinstance(step.info, ItemsInfo)
            return "survey", {"answers": self._survey(step.info.items), "feedback": ""}
        return None

    def _survey(self, items: Sequence[dict]) -> dict:
        p = self.last_performance
        means = {
            "Q1": 1 + 6 * p,
            "Q2": 3.5 + (1.5 if self.seen_any else 0.0),
            "Q3": 1.5 + 5 * p,
            "Q4": 4.0,
        }
        return {
            item["id"]: int(
                np.clip(round(means.get(item["id"], 4.0) + self.rng.normal(0, 1)), 1, 7)
            )
            for item in items
        }


def _action_between(world, here: int, there: int) -> int:
    """The action whose noise-free move goes from `here` to `there` (first match)."""
    moves = world.next_state[here]
    hits = np.flatnonzero(moves == there)
    return int(hits[0]) if len(hits) else 0


class IroningTeacher(ModelTeacher):
    """Demonstrates from the same region again; never uses the explanations."""

    name = "ironing"


class AdaptiveTeacher(ModelTeacher):
    """Reads the shown explanations to choose its next starts; like `ironing` without them.

    After each explanation it draws up lessons from what the trajectories show (see the
    module docstring): a cell on or next to its demonstrations where the robot moves away
    from the goal the teacher demonstrated there, or the start of a shown failure passing on or next
    to its demonstrations, is re-taught; only when there is none, the starts of the shown failures
    elsewhere are explored. Each demonstration takes the next lesson with probability ``uptake *
    trust``, trust = 0.5 ** strikes: an explanation contradicting its demonstrations, or a set
    that followed a lesson without raising performance, is a strike.
    """

    name = "adaptive"
    uses_feedback = True

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.lessons: list[int] = []  # cells to start from next, first first
        self.strikes = 0  # explanations that proved misleading
        self._followed = False  # a lesson was taken since the last performance
        self._performance_before = 0.0

    @property
    def trust(self) -> float:
        """0.5 ** strikes: each explanation that contradicted the teacher's demonstrations,
        and each set that followed one without raising performance, halves it."""
        return 0.5**self.strikes

    def _observe(self, engine: StudyEngine) -> None:
        step_before = self._observed_step
        super()._observe(engine)
        if engine.step is not step_before and engine.step.name == StepName.PERFORMANCE:
            if self._followed and self.last_performance <= self._performance_before:
                self.strikes += 1  # following the explanation did not help
            self._followed, self._performance_before = False, self.last_performance

    def _see_trajectories(self, engine: StudyEngine, trajectories: Sequence[dict]) -> None:
        world = engine.world
        reteach: list[int] = []
        explore: list[int] = []
        contradicted = False
        for trajectory in trajectories:
            states = [world.map.state(tuple(c)) for c in trajectory["states"]]
            wrong = self._wrong_moves(world, states)
            if wrong:
                reteach.append(wrong[0])
                contradicted = True
            elif not trajectory["successful"]:
                (reteach if self._near_demonstrations(world, states) else explore).append(states[0])
        super()._see_trajectories(engine, trajectories)
        self.strikes += contradicted  # the robot shown does not do what it was taught
        self.lessons = reteach or explore  # failing where it taught comes first

    def _near_demonstrations(self, world, states: list[int]) -> bool:
        """Whether a trajectory passes on or next to a cell the teacher demonstrated."""
        if not self.demonstrated:
            return False
        cells = world.map.cells
        taught, shown = cells[sorted(self.demonstrated)], cells[states]
        return bool(np.abs(taught[:, None, :] - shown[None, :, :]).sum(axis=2).min() <= 1)

    def _wrong_moves(self, world, states: list[int]) -> list[int]:
        """Cells of a shown trajectory on or next to a demonstrated cell where the robot moved
        farther from the goal the teacher demonstrated there (at the nearest such cell): a
        robot that does not do, where it was taught or beside it, what it was taught."""
        if not self.demonstrated:
            return []
        cells = world.map.cells
        taught = np.array(sorted(self.demonstrated))
        wrong = []
        for here, there in zip(states, states[1:], strict=False):
            away = np.abs(cells[taught] - cells[here]).sum(axis=1)
            if away.min() > 1:
                continue
            distance = self._distance(world, self.demo_goal[int(taught[away.argmin()])])
            if distance[there] > distance[here] or distance[there] < 0:
                wrong.append(here)
        return wrong

    def study_start(self, engine: StudyEngine, world, starts: np.ndarray) -> int:
        if not self.lessons or self.rng.random() >= self.parameters["uptake"] * self.trust:
            return self._ironing_start(world, starts)
        cell = self.lessons.pop(0)
        self._followed = True
        cells = world.map.cells
        distance = np.abs(cells[starts] - cells[cell]).sum(axis=1)
        return int(self.rng.choice(starts[distance == distance.min()]))


class NullTeacher(ModelTeacher):
    """Sees the explanations and ignores them: the same in EF and NF (for false positives)."""

    name = "null"

    def _see_trajectories(self, engine: StudyEngine, trajectories: Sequence[dict]) -> None:
        """Shown, not taken in: neither its starts nor its predictions change."""
