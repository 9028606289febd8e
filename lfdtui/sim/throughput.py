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
from functools import lru_cache
from pathlib import Path

VARIANTS = ("before", "pinned", "after")


def _session_args(seed: int) -> tuple[str, str, int]:
    return f"sim-bench-{seed:05d}", ("ef", "nf")[seed % 2], seed


def _logged_session(args: tuple[int, str, bool]) -> int:
    """One session written to a log file, fsynced, cold fits (the old simulate path)."""
    seed, folder, pinned = args
    from lfdtui.sim.teachers import SimulatedClock, drive_session, participant_teacher
    from lfdtui.store.session import Session
    from lfdtui.study.config import load_study

    if pinned:
        from lfdtui.sim.executor import pin_blas_threads

        pin_blas_threads()
    participant, condition, seed = _session_args(seed)
    teacher, extra = participant_teacher("adaptive", seed, None)
    clock = SimulatedClock()
    session = Session.start(
        load_study(None),
        Path(folder),
        participant,
        condition,
        seed=seed,
        clock=clock,
        header_extra=extra,
        warm_start=False,
    )
    try:
        drive_session(session, teacher, clock=clock)
    finally:
        session.close()
    return len(session.engine.history)


@lru_cache(maxsize=1)
def _default_inputs():
    """The default study and population, loaded once per worker (as `power` hands them over)."""
    from lfdtui.sim.population import load_population
    from lfdtui.study.config import load_study

    return load_study(None), load_population(None)


def _memory_session(seed: int) -> tuple[int, float, float, float]:
    """One session the way `lfdtui power` runs it: (sets, learner seconds, session seconds,
    session CPU seconds of this worker process)."""
    from lfdtui.sim.executor import pin_blas_threads
    from lfdtui.sim.memory import simulate_in_memory
    from lfdtui.study.vocab import EventType

    pin_blas_threads()
    started, cpu_started = time.perf_counter(), time.process_time()
    participant, condition, seed = _session_args(seed)
    config, population = _default_inputs()
    log = simulate_in_memory(config, participant, condition, seed, "adaptive", population)
    learned = [e for e in log.events if e["type"] == EventType.LEARNED]
    return (
        len(learned),
        sum(e["fit_seconds"] for e in learned),
        time.perf_counter() - started,
        time.process_time() - cpu_started,
    )


def warm_up() -> None:
    """Import the simulation code, pin BLAS and build the default world in this worker."""
    from lfdtui.learn.kernels import compile_kernels
    from lfdtui.sim.executor import pin_blas_threads
    from lfdtui.study.engine import StudyEngine

    pin_blas_threads()
    compile_kernels()
    config, _ = _default_inputs()
    StudyEngine(config, "ef", 0, config.load_map().text, config.load_practice_map().text)


def measure(variant: str, sessions: int, workers: int = 2) -> dict:
    """{variant, sessions, sets, seconds, sessions_per_s, load_before, load_after}; the
    ``after`` variant also has ``learner_share``, the share of its sessions' time spent in
    the learner's fit and plan (what is left once everything around it is cheap), and
    ``cpu_per_session``, CPU seconds per session (less sensitive to the machine's load than
    wall time: ``1000 * cpu_per_session / workers`` is the time on idle cores)."""
    load_before = os.getloadavg()[0]
    started = time.perf_counter()
    extra = {}
    if variant == "after":
        from lfdtui.sim.executor import open_executor

        with open_executor(workers) as executor:
            executor.on_every_worker(warm_up)  # start-up and imports are not a session's cost
            started = time.perf_counter()
            results = [result for _, result in executor.run(_memory_session, range(sessions))]
        sets = sum(r[0] for r in results)
        extra["learner_share"] = sum(r[1] for r in results) / sum(r[2] for r in results)
        extra["cpu_per_session"] = sum(r[3] for r in results) / sessions
    else:
        with tempfile.TemporaryDirectory(prefix="lfdtui-bench-") as folder:
            args = [(seed, folder, variant == "pinned") for seed in range(sessions)]
            with ProcessPoolExecutor(max_workers=workers) as pool:
                sets = sum(pool.map(_logged_session, args))
    seconds = time.perf_counter() - started
    return {
        "variant": variant,
        "sessions": sessions,
        "sets": sets,
        "workers": workers,
        "seconds": seconds,
        "sessions_per_s": sessions / seconds,
        "load_before": load_before,
        "load_after": os.getloadavg()[0],
        **extra,
    }
