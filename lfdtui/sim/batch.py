"""Many simulated sessions at once, reproducibly, on the executor of `lfdtui.sim.executor`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from lfdtui.errors import LfdError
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


def plan_sessions(out: Path, participants: int, condition: str, seed: int) -> list[SimulatedSession]:
    """Participant ids sim-SEED-NNN, seeds seed+i, conditions reserved in the ledger first.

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
    return [SimulatedSession(p, condition, ledger.assign(p, condition), seed + i)
            for i, p in enumerate(ids)]


@dataclass(frozen=True)
class SessionTask:
    """Everything a worker needs to run one planned session (picklable)."""

    config: StudyConfig
    out: str
    item: SimulatedSession
    teacher: str
    pace: float
    population: object = None


def run_session_task(task: SessionTask) -> str:
    """Run one planned session in a worker; returns its log's path."""
    from lfdtui.sim.executor import pin_blas_threads
    from lfdtui.sim.teachers import run_simulated_session

    pin_blas_threads()
    item = task.item
    return str(run_simulated_session(task.config, Path(task.out), item.participant, item.mode,
                                     item.seed, task.teacher, pace=task.pace,
                                     population=task.population, assigned=item.condition))


def run_simulation(config: StudyConfig, out: Path, plan: list[SimulatedSession], teacher: str,
                   jobs: int = 1, pace: float = 0.0, population=None, scheduler: str | None = None,
                   on_done: Callable[[Path], None] | None = None) -> list[Path]:
    """Run every planned session on `jobs` local workers or the Dask cluster at `scheduler`;
    returns the log paths in plan order."""
    from lfdtui.sim.executor import open_executor

    tasks = [SessionTask(config, str(out), item, teacher, pace, population) for item in plan]
    paths: list[Path | None] = [None] * len(tasks)
    with open_executor(jobs, scheduler) as executor:
        for index, path in executor.run(run_session_task, tasks):
            paths[index] = Path(path)
            if on_done:
                on_done(Path(path))
    return [p for p in paths if p is not None]
