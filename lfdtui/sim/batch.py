"""Many simulated sessions at once, reproducibly, on the executor of `lfdtui.sim.executor`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from lfdtui.errors import LfdError
from lfdtui.explain.registry import DEFAULT_EXPLAINER
from lfdtui.study.config import StudyConfig
from lfdtui.study.ledger import Ledger
from lfdtui.study.log import check_folder_writable, find_sessions


@dataclass(frozen=True)
class SimulatedSession:
    """One session to simulate: participant id, requested mode (ef/nf/auto), the condition
    the ledger reserved for it, and its seed."""

    participant: str
    mode: str
    condition: str
    seed: int


def session_seeds(seed: int | list[int], participants: int) -> list[int]:
    """The session seeds of a run: 63-bit draws of ``SeedSequence(seed).spawn(participants)``,
    so runs of different seeds share no participant (and no seed is another's in the other
    condition), and a longer run of one seed begins with the shorter run's participants."""
    children = np.random.SeedSequence(seed).spawn(participants)
    return [int(c.generate_state(1, np.uint64)[0] >> np.uint64(1)) for c in children]


def plan_sessions(out: Path, participants: int, condition: str, seed: int) -> list[SimulatedSession]:
    """Participant ids sim-SEED-NNN, seeds `session_seeds`, conditions reserved in the ledger
    first.

    Each participant is assigned through the ledger (`Ledger.assign`, the study's one
    balancing rule, under its lock), in participant order, before any session runs: the
    sessions are logged with mode ``auto`` like a human's, the conditions do not depend on the
    number of workers, and several `simulate` commands into one folder at once stay balanced.
    """
    ids = [f"sim-{seed}-{i:03d}" for i in range(participants)]
    taken = [p for p in ids if find_sessions(out, p)]
    if taken:
        raise LfdError(f"participant {taken[0]} already has a session here", where=str(out),
                       hint="use another --seed or another --out folder")
    check_folder_writable(out)  # a read-only or full folder: refused before the ledger is written
    ledger = Ledger(out)
    return [SimulatedSession(p, condition, ledger.assign(p, condition), s)
            for p, s in zip(ids, session_seeds(seed, participants))]


@dataclass(frozen=True)
class SessionTask:
    """Everything a worker needs to run one planned session (picklable)."""

    config: StudyConfig
    out: str
    item: SimulatedSession
    teacher: str
    pace: float
    population: object = None
    explainer: str = DEFAULT_EXPLAINER


def run_session_task(task: SessionTask) -> str:
    """Run one planned session in a worker; returns its log's path."""
    from lfdtui.sim.executor import pin_blas_threads
    from lfdtui.sim.teachers import run_simulated_session

    pin_blas_threads()
    item = task.item
    return str(run_simulated_session(task.config, Path(task.out), item.participant, item.mode,
                                     item.seed, task.teacher, pace=task.pace,
                                     population=task.population, assigned=item.condition,
                                     explainer=task.explainer))


def run_simulation(config: StudyConfig, out: Path, plan: list[SimulatedSession], teacher: str,
                   jobs: int = 1, pace: float = 0.0, population=None, scheduler: str | None = None,
                   on_done: Callable[[Path], None] | None = None,
                   explainer: str = DEFAULT_EXPLAINER) -> list[Path]:
    """Run every planned session on `jobs` local workers or the Dask cluster at `scheduler`,
    explained by `explainer`; returns the log paths in plan order."""
    from lfdtui.sim.executor import open_executor

    tasks = [SessionTask(config, str(out), item, teacher, pace, population, explainer)
             for item in plan]
    paths: list[Path | None] = [None] * len(tasks)
    with open_executor(jobs, scheduler) as executor:
        for index, path in executor.run(run_session_task, tasks):
            paths[index] = Path(path)
            if on_done:
                on_done(Path(path))
    return [p for p in paths if p is not None]
