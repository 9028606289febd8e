"""Many simulated sessions at once, reproducibly, on the executor of `lfdtui.sim.executor`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lfdtui.errors import LfdError
from lfdtui.store.folder_trust import check_folder_writable
from lfdtui.store.ledger import Ledger
from lfdtui.store.log_reader import find_sessions
from lfdtui.study.config import StudyConfig
from lfdtui.study.vocab import ASSIGNMENT_RULES, CONDITIONS, DEFAULT_BLOCK_SIZE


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


def participant_ids(participants: int, seed: int) -> list[str]:
    """The run's participant ids: sim-SEED-000, sim-SEED-001, ..."""
    return [f"sim-{seed}-{i:03d}" for i in range(participants)]


def plan_sessions(
    out: Path,
    participants: int,
    condition: str,
    seed: int,
    teacher: str | None = None,
    rule: str = ASSIGNMENT_RULES[0],
    block_size: int = DEFAULT_BLOCK_SIZE,
    batch: str | None = None,
    conditions: tuple[str, ...] = CONDITIONS,
) -> list[SimulatedSession]:
    """Participant ids sim-SEED-NNN, seeds `session_seeds`, conditions reserved in the ledger
        first (by the study's assignment `rule`, blocks of `block_size`, over the study's
    `conditions`); the sessions still to run
        (a run killed part-way is finished by the same command again).

        Each participant is assigned through the ledger (`Ledger.assign`, the study's one
        balancing rule, under its lock), in participant order, before any session runs: the
        sessions are logged with mode ``auto`` like a human's, the conditions do not depend on the
        number of workers, and several `simulate` commands into one folder at once stay balanced.
        A participant whose log is here already (simulated logs are written whole, at the end) is
        done; one reserved by the killed run keeps its condition. The reservations name `batch`
        (a held `BatchReservation`), so those of a run killed before its sessions started are
        ghosts, counted nowhere. A log of another seed or
        `teacher` under the same id is refused.
    """
    ids = participant_ids(participants, seed)
    seeds = session_seeds(seed, participants)
    done = {p for p, s in zip(ids, seeds, strict=True) if _simulated_already(out, p, s, teacher)}
    check_folder_writable(out)  # a read-only or full folder: refused before the ledger is written
    ledger = Ledger(out)
    plan = []
    for p, session_seed in zip(ids, seeds, strict=True):
        if p in done:
            continue
        for partial in out.glob(f".{p}_*.jsonl.part"):  # the killed run's, never a log
            partial.unlink()
        # a participant the killed run reserved keeps its condition and slot (Ledger.assign)
        given = ledger.assign(
            p, condition, rule=rule, block_size=block_size, batch=batch, conditions=conditions
        )
        plan.append(SimulatedSession(p, condition, given, session_seed))
    return plan


def _simulated_already(out: Path, participant: str, seed: int, teacher: str | None) -> bool:
    """Whether `participant` has its simulated log (of this seed and teacher) in `out`."""
    from lfdtui.store.log_reader import read_header

    logs = find_sessions(out, participant)
    if not logs:
        return False
    header = read_header(logs[-1]) or {}
    named = header["teacher"].get("name") if isinstance(header.get("teacher"), dict) else None
    if header.get("seed") != seed or (teacher is not None and named != teacher):
        raise LfdError(
            f"participant {participant} already has a session here from another "
            f"run (teacher {named}, session seed {header.get('seed')})",
            where=str(out),
            hint="use another --seed or another --out folder",
        )
    return True


@dataclass(frozen=True)
class SessionTask:
    """Everything a worker needs to run one planned session (picklable)."""

    config: StudyConfig
    out: str
    item: SimulatedSession
    teacher: str
    pace: float
    population: object = None
    explainer: str | None = None


def run_session_task(task: SessionTask) -> str:
    """Run one planned session in a worker; returns its log's path."""
    from lfdtui.sim.executor import pin_blas_threads
    from lfdtui.sim.teachers import run_simulated_session

    pin_blas_threads()
    item = task.item
    return str(
        run_simulated_session(
            task.config,
            Path(task.out),
            item.participant,
            item.mode,
            item.seed,
            task.teacher,
            pace=task.pace,
            population=task.population,
            assigned=item.condition,
            explainer=task.explainer,
        )
    )


def run_simulation(
    config: StudyConfig,
    out: Path,
    plan: list[SimulatedSession],
    teacher: str,
    jobs: int = 1,
    pace: float = 0.0,
    population=None,
    scheduler: str | None = None,
    on_done: Callable[[Path], None] | None = None,
    explainer: str | None = None,
) -> list[Path]:
    """Run every planned session on `jobs` local workers or the Dask cluster at `scheduler`,
    explained by `explainer` (None: each condition's own); returns the log paths in plan order."""
    from lfdtui.sim.executor import open_executor

    tasks = [
        SessionTask(config, str(out), item, teacher, pace, population, explainer) for item in plan
    ]
    paths: list[Path | None] = [None] * len(tasks)
    with open_executor(jobs, scheduler) as executor:
        for index, path in executor.run(run_session_task, tasks):
            paths[index] = Path(path)
            if on_done:
                on_done(Path(path))
    return [p for p in paths if p is not None]
