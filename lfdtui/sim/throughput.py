"""Simulated sessions per second on this machine (`lfdtui bench --throughput N`).

The same N default-study sessions (adaptive teacher, default population, seeds 0..N-1,
conditions alternating) are run three ways on `workers` processes, in one command so the
ratios compare like with like under the same machine load:

* ``before``: how `simulate --jobs` ran before — a ProcessPoolExecutor, each worker's BLAS
  pools as wide as the machine, every fit from zero, every log line fsynced to disk;
* ``pinned``: the same with BLAS pinned to one thread per worker (threadpoolctl);
* ``after``: how `lfdtui power` runs — Dask LocalCluster workers, BLAS pinned, warm-started
  fits, the world built once per worker, summaries only (the log in memory, no fsync).
"""

from __future__ import annotations

import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

VARIANTS = ("before", "pinned", "after")


def _session_args(seed: int) -> tuple[str, str, int]:
    return f"sim-bench-{seed:05d}", ("ef", "nf")[seed % 2], seed


def _logged_session(args: tuple[int, str, bool]) -> int:
    """One session written to a log file, fsynced, cold fits (the old simulate path)."""
    seed, folder, pinned = args
    from lfdtui.sim.teachers import SimulatedClock, drive_session, participant_teacher
    from lfdtui.study.config import load_study
    from lfdtui.study.session import Session

    if pinned:
        from lfdtui.sim.executor import pin_blas_threads

        pin_blas_threads()
    participant, condition, seed = _session_args(seed)
    teacher, extra = participant_teacher("adaptive", seed, None)
    clock = SimulatedClock()
    session = Session.start(load_study(None), Path(folder), participant, condition, seed=seed,
                            clock=clock, header_extra=extra, warm_start=False)
    try:
        drive_session(session, teacher, clock=clock)
    finally:
        session.close()
    return len(session.engine.history)


def _memory_session(seed: int) -> int:
    """One session the way `lfdtui power` runs it."""
    from lfdtui.sim.executor import pin_blas_threads
    from lfdtui.sim.memory import simulate_in_memory
    from lfdtui.study.config import load_study

    pin_blas_threads()
    participant, condition, seed = _session_args(seed)
    log = simulate_in_memory(load_study(None), participant, condition, seed, "adaptive", None)
    return sum(1 for e in log.events if e["type"] == "learned")


def warm_up() -> None:
    """Import the simulation code, pin BLAS and build the default world in this worker."""
    from lfdtui.sim.executor import pin_blas_threads
    from lfdtui.study.config import load_study
    from lfdtui.study.engine import StudyEngine

    pin_blas_threads()
    config = load_study(None)
    StudyEngine(config, "ef", 0, config.load_map().text, config.load_practice_map().text)


def measure(variant: str, sessions: int, workers: int = 2) -> dict:
    """{variant, sessions, sets, seconds, sessions_per_s, load_before, load_after}."""
    load_before = os.getloadavg()[0]
    started = time.perf_counter()
    if variant == "after":
        from lfdtui.sim.executor import open_executor

        with open_executor(workers) as executor:
            executor.on_every_worker(warm_up)  # start-up and imports are not a session's cost
            started = time.perf_counter()
            sets = sum(result for _, result in executor.run(_memory_session, range(sessions)))
    else:
        with tempfile.TemporaryDirectory(prefix="lfdtui-bench-") as folder:
            args = [(seed, folder, variant == "pinned") for seed in range(sessions)]
            with ProcessPoolExecutor(max_workers=workers) as pool:
                sets = sum(pool.map(_logged_session, args))
    seconds = time.perf_counter() - started
    return {"variant": variant, "sessions": sessions, "sets": sets, "workers": workers,
            "seconds": seconds, "sessions_per_s": sessions / seconds,
            "load_before": load_before, "load_after": os.getloadavg()[0]}
