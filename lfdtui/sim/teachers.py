"""Simulated participants behind one plug-in interface.

A teacher looks at the engine's current step and returns the next event, exactly as a person
at the keyboard would produce it through the app. `run_simulated_session` drives a whole
session through `Session`, so simulated logs are ordinary session logs.
"""

from __future__ import annotations

import importlib
import time
from pathlib import Path
from typing import Protocol

import numpy as np

from lfdtui.errors import SimulationError
from lfdtui.sim.driving import greedy_action
from lfdtui.store.session import Session
from lfdtui.study.config import StudyConfig
from lfdtui.study.engine import GOAL_ANSWERS, StudyEngine
from lfdtui.study.steps import ItemsInfo
from lfdtui.study.vocab import SCALE, EventType, SessionEnd, StepName
from lfdtui.world import ACTIONS


class Teacher(Protocol):
    """Produces the participant's next event for the step the engine is in."""

    name: str

    def act(self, engine: StudyEngine) -> tuple[str, dict]: ...

    def seconds(self, event_type: str) -> float:
        """Simulated seconds the participant takes before producing `event_type`."""
        ...


class BasicTeacher:
    """A scripted participant: consents, starts demonstrations at random free cells, drives
    along a shortest path toward the goal the budget rule asks for (re-planning after every
    slip), answers predictions and surveys at random, finishes as soon as it may."""

    name = "basic"

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self._distance_cache: dict[tuple[int, str], np.ndarray] = {}

    def act(self, engine: StudyEngine) -> tuple[str, dict]:
        step = engine.step
        name = step.name
        if name == StepName.CONSENT:
            return EventType.CONSENT, {"agree": True}
        if name in (StepName.DEMOGRAPHICS, StepName.SURVEY):
            assert isinstance(step.info, ItemsInfo)
            answers = {
                item["id"]: int(self.rng.integers(SCALE.start, SCALE.stop))
                for item in step.info.items
            }
            return name, (
                {"answers": answers, "feedback": ""}
                if name == StepName.SURVEY
                else {"answers": answers}
            )
        if name in (StepName.PRACTICE, StepName.DEMONSTRATION):
            return self.demonstrate(engine)
        if name == StepName.ACTION_PREDICTION:
            return EventType.PREDICT_ACTION, {
                "action": ACTIONS[int(self.rng.integers(4))],
                "certainty": int(self.rng.integers(SCALE.start, SCALE.stop)),
            }
        if name == StepName.GOAL_PREDICTION:
            return EventType.PREDICT_GOAL, {
                "goal": GOAL_ANSWERS[int(self.rng.integers(3))],
                "certainty": int(self.rng.integers(SCALE.start, SCALE.stop)),
            }
        if name == StepName.AFTER_TASK:
            return EventType.AFTER_TASK, {"choice": "finish"}
        return EventType.CONTINUE, {}

    def seconds(self, event_type: str) -> float:
        """A scripted clicker: one simulated second per event."""
        return 1.0

    def choose_start(self, engine: StudyEngine, world, budgets) -> int:
        """A random free non-goal start."""
        return int(self.rng.choice(world.start_states))

    def demonstrate(self, engine: StudyEngine) -> tuple[str, dict]:
        world, budgets = engine.demo_world()
        demo = engine.demo
        assert demo is not None, "the step is a demonstration"
        if demo.start is None:
            start = self.choose_start(engine, world, budgets)
            return EventType.CHOOSE_START, {"cell": list(world.map.cell(start))}
        return EventType.MOVE, {"action": ACTIONS[self.next_move(world, demo)]}

    def next_move(self, world, demo) -> int:
        """The key to press: along a shortest path to the budget rule's target goal."""
        return greedy_action(world, demo.position, self._distance(world, demo.budget.target))

    def _distance(self, world, target: str) -> np.ndarray:
        key = (id(world), target)
        if key not in self._distance_cache:
            goals = {
                "preferred": world.map.preferred,
                "non_preferred": world.map.non_preferred,
                "any": world.map.goals,
            }[target]
            self._distance_cache[key] = world.distances_to(list(goals))
        return self._distance_cache[key]


TEACHER_MODELS: dict[str, tuple[str, bool]] = {
    "basic": ("lfdtui.sim.teachers:BasicTeacher", False),
    "ironing": ("lfdtui.sim.models:IroningTeacher", True),
    "adaptive": ("lfdtui.sim.models:AdaptiveTeacher", True),
    "null": ("lfdtui.sim.models:NullTeacher", True),
}
"""The teacher registry: name -> (its class as ``module:attribute``, whether it draws its
parameters from a population). Plain data, so that this module need not import
`lfdtui.sim.models`, whose model teachers build on `BasicTeacher` here."""


def teachers() -> dict[str, type]:
    """Every teacher model by name, in `TEACHER_MODELS` order."""
    classes = {}
    for name, (where, _) in TEACHER_MODELS.items():
        module, attribute = where.split(":")
        classes[name] = getattr(importlib.import_module(module), attribute)
    return classes


def uses_population(name: str) -> bool:
    """Whether teacher `name` takes its parameters from a population (the model teachers)."""
    return TEACHER_MODELS[name][1]


TEACHER_STREAM, TIME_STREAM = 99, 98
"""Seed streams of a simulated participant's choices and of its response times."""


def make_teacher(name: str, seed: int, parameters: dict | None = None) -> Teacher:
    """Teacher `name` for the session seeded `seed` (choices and response times drawn from
    their own streams of it); `parameters` are a population draw (model teachers only)."""
    TEACHERS = teachers()
    if name not in TEACHERS:
        raise ValueError(f"unknown teacher {name!r}; choose one of {', '.join(TEACHERS)}")
    rng = np.random.default_rng([seed, TEACHER_STREAM])
    if not uses_population(name):
        return TEACHERS[name](rng)
    return TEACHERS[name](rng, parameters, np.random.default_rng([seed, TIME_STREAM]))


class SimulatedClock:
    """Seconds since the session started, advanced by the teacher's response times."""

    def __init__(self, start: float = 0.0):
        self.now = start

    def __call__(self) -> float:
        return self.now


def drive_session(
    session,
    teacher: Teacher,
    pace: float = 0.0,
    max_events: int = 100_000,
    clock: SimulatedClock | None = None,
) -> None:
    """Let `teacher` act until the session ends; `pace` real seconds between events; `clock`
    (the session log's clock) advances by the teacher's response time before each event."""
    for _ in range(max_events):
        if session.step.name == StepName.ENDED:
            return
        event_type, data = teacher.act(session.engine)
        if clock is not None:
            clock.now += teacher.seconds(event_type)
        session.submit(event_type, data)
        if pace:
            time.sleep(pace)
    raise SimulationError(
        f"simulated session {session.participant} (seed {session.engine.seed}, teacher "
        f"{teacher.name}) did not end in {max_events} events, stopped at step "
        f"{session.step.name!r}",
        hint="its teacher model cannot finish this study: see "
        "its parameters in the session header, and the population (lfdtui population show)",
    )


def simulation_header(
    teacher_name: str, population, parameters: dict | None, explainer: str | None = None
) -> dict:
    """The header keys of a simulated session: ``simulated``, ``explainer`` (the name in
    `lfdtui.explain.registry` of one replacing the condition's; the session names the
    condition's otherwise), ``explainer_settings`` (its fixed values, if any) and
    ``teacher`` (its name, the population's name and SHA-256, the participant's drawn
    parameters)."""
    from lfdtui.explain.registry import EXPLAINERS

    settings = dict(EXPLAINERS[explainer].settings) if explainer is not None else {}
    return {
        "simulated": True,
        **({"explainer": explainer} if explainer is not None else {}),
        **({"explainer_settings": settings} if settings else {}),
        "teacher": {
            "name": teacher_name,
            "population": population.name if population is not None else None,
            "population_sha256": population.sha256 if population is not None else None,
            "parameters": parameters,
        },
    }


def participant_teacher(
    teacher_name: str,
    seed: int,
    population,
    explainer: str | None = None,
    person_seed: int | None = None,
) -> tuple[Teacher, dict]:
    """The teacher of one simulated participant and its header keys (`simulation_header`): a
    model teacher draws its parameters from `population` (the default population when None)
    by `person_seed` (default `seed`: a within participant's blocks share the person's
    parameters, each block with its own `seed`)."""
    parameters = None
    if uses_population(teacher_name):
        if population is None:
            from lfdtui.sim.population import load_population

            population = load_population(None)
        parameters = population.draw(seed if person_seed is None else person_seed)
    else:
        population = None
    teacher = make_teacher(teacher_name, seed, parameters)
    return teacher, simulation_header(teacher_name, population, parameters, explainer)


def run_simulated_session(
    config: StudyConfig,
    sessions_dir: Path,
    participant: str,
    condition: str,
    seed: int,
    teacher_name: str = "basic",
    pace: float = 0.0,
    population=None,
    assigned: str | None = None,
    explainer: str | None = None,
) -> Path:
    """Drive one whole session with a simulated teacher; returns the log's path.

    `condition` is one of the study's conditions or auto; `assigned` is the condition the
    ledger already reserved for it (a batch reserves before running), so the ledger is not
    asked again; `explainer` replaces the condition's explainer (`lfdtui.explain.registry`;
    sham: simulation only; None: the condition's).
    Unpaced, the log is written once at the end (its seed rebuilds it: no fsync per event); a
    paced one line by line, for `lfdtui monitor` to watch.
    """
    teacher, extra = participant_teacher(teacher_name, seed, population, explainer)
    clock = SimulatedClock()
    session = Session.start(
        config,
        sessions_dir,
        participant,
        condition,
        seed=seed,
        clock=clock,
        header_extra=extra,
        assigned=assigned,
        warm_start=True,
        write_once=pace == 0,
        explainer=explainer,
    )
    try:
        drive_session(session, teacher, pace, clock=clock)
    finally:
        session.close()
    return session.path


def block_seeds(seed: int, count: int) -> list[int]:
    """The session seeds of a within participant's `count` blocks (63-bit): block 1 plays
    `seed` itself, as a between participant of that seed would; block k > 1 a child seed."""
    children = np.random.SeedSequence([seed, count]).spawn(count)
    return [seed, *(int(c.generate_state(1, np.uint64)[0] >> np.uint64(1)) for c in children[1:])]


def run_simulated_participant(
    config: StudyConfig,
    sessions_dir: Path,
    participant: str,
    seed: int,
    teacher_name: str = "basic",
    pace: float = 0.0,
    population=None,
    explainer: str | None = None,
) -> list[Path]:
    """A simulated participant of a within design doing every block in the order the ledger
    gives at block 1 (`lfdtui.store.blocks`), one person (the population's parameters drawn
    by `seed`) with a session seed per block (`block_seeds`); the logs' paths, block by block.
    A block already logged (a run killed part-way) is not run again."""
    from lfdtui.store.blocks import block_state
    from lfdtui.study.design import design_of
    from lfdtui.study.steps import EndedInfo

    paths = []
    for block, block_seed in enumerate(block_seeds(seed, design_of(config).count), start=1):
        state = block_state(sessions_dir, participant, config)
        if state.latest >= block:
            continue
        teacher, extra = participant_teacher(
            teacher_name, block_seed, population, explainer, person_seed=seed
        )
        clock = SimulatedClock()
        session = Session.start(
            config,
            sessions_dir,
            participant,
            "auto",
            seed=block_seed,
            clock=clock,
            header_extra=extra,
            warm_start=True,
            write_once=pace == 0,
            explainer=explainer,
            block=block,
        )
        try:
            drive_session(session, teacher, pace, clock=clock)
        finally:
            session.close()
        paths.append(session.path)
        info = session.engine.step.info
        if not isinstance(info, EndedInfo) or info.how != SessionEnd.COMPLETED:
            break  # a block that did not complete ends the participant's part
    return paths
