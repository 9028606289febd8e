"""`lfdtui bench --targets`: the speed and memory targets, each against a baseline measured in
the same run (absolute times vary several-fold between machines; the ratios travel).

Rows (work: baseline, target ratio):
  * `analyze` of a simulated 26-participant study, whole process: a plain `json.loads` of every
    log line, whole process (<= 15x); `log check` of the same logs is reported beside it.
  * the MaxEnt fit on the 48 x 48 open grid (the bench scenario): the plain sparse NumPy
    reference of `lfdtui.learn.reference` (the reference's time / the fit's >= 15, perf >= 0.95).
  * the fit at 128 x 128: the 48 x 48 fit (<= 5x); its peak memory (tracemalloc, <= 32 MiB)
    and performance (>= 0.95); beside it, not judged, its work per objective evaluation
    (T x S x A), evaluations and seconds per evaluation, each as a ratio to the fit at 48, and
    the performance of its reward planned with the discount scaled to the map's width
    (`scaled_discount`). Every fit is timed once untraced, then run again under
    tracemalloc for its peak. Both fit rows again as schema-2 logs were fitted (plain L-BFGS,
    NumPy kernel: the figures before this schema's defaults).
  * `lfdtui run` from start to its first screen in an 80x24 tmux pane: `python -c "import
    textual.app"`, whole process (<= 2x); best of 3 each. Twice: as the environment starts
    both, and with a bytecode cache both wrote on an untimed first run (PYTHONPYCACHEPREFIX in
    the scratch folder): under PYTHONDONTWRITEBYTECODE a source tree's modules are compiled at
    every start while textual's installed bytecode is read. Each row also gives the baseline
    started and watched in tmux as `lfdtui run` is (``baseline_in_tmux_seconds``, not judged).
    Without tmux the rows say so.
  * `simulate`'s sessions, each log written to a file (`run_simulated_session`: the ledger,
    the session lock, the log written once at the end), CPU seconds per session: the same
    sessions on the power path (`simulate_in_memory`: the log in memory), in this process
    (<= 2x); beside it, not judged, the same sessions written line by line (an fsync and a
    ledger write per event, as simulate wrote them before), CPU and wall seconds.
"""

from __future__ import annotations

import importlib.util
import itertools
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from lfdtui.cli.learn_cmd import demo_terminals
from lfdtui.explain.rollout import summarise_rollouts
from lfdtui.learn.maxent import MaxEntIRL
from lfdtui.learn.planning import greedy_policy, value_iteration
from lfdtui.learn.reference import ReferenceMaxEnt
from lfdtui.sim.bench_scenario import DEMONSTRATIONS, bench_demonstrations, open_grid
from lfdtui.world.dynamics import GridWorld

STUDY_PARTICIPANTS = 26
PARSE_EVERY_LINE = (
    "import json, pathlib, sys\n"
    "for path in sorted(pathlib.Path(sys.argv[1]).rglob('*.jsonl')):\n"
    "    for line in path.read_bytes().splitlines():\n"
    "        json.loads(line)\n"
)


def _process_seconds(command: list[str], env: dict | None = None) -> float:
    """Wall seconds of a whole process (exit status ignored: `log check` exits 1 on notes)."""
    start = time.perf_counter()
    subprocess.run(
        command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, check=False
    )
    return time.perf_counter() - start


def _lfdtui(*args: str) -> list[str]:
    return [sys.executable, "-m", "lfdtui", *args]


def _row(
    work: str,
    seconds: float,
    baseline: str,
    baseline_seconds: float,
    target: str,
    met: bool,
    **extra: Any,
) -> dict[str, Any]:
    return {
        "work": work,
        "seconds": seconds,
        "baseline": baseline,
        "baseline_seconds": baseline_seconds,
        "ratio": seconds / baseline_seconds if baseline_seconds else float("nan"),
        "target": target,
        "met": bool(met),
        **extra,
    }


def analysis_rows(folder: Path | None) -> list[dict[str, Any]]:
    """The analyze row (and log check beside it) on `folder`, or on a fresh simulated study."""
    with tempfile.TemporaryDirectory(prefix="lfdtui-bench-") as scratch:
        if folder is None:
            folder = Path(scratch) / "study"
            subprocess.run(
                _lfdtui(
                    "simulate",
                    "--participants",
                    str(STUDY_PARTICIPANTS),
                    "--seed",
                    "1",
                    "--out",
                    str(folder),
                    "--jobs",
                    "2",
                ),
                stdout=subprocess.DEVNULL,
                check=True,
            )
        logs = sorted(str(p) for p in folder.rglob("*.jsonl"))
        lines = sum(Path(p).read_bytes().count(b"\n") for p in logs)
        size = sum(Path(p).stat().st_size for p in logs)
        parse = _process_seconds([sys.executable, "-c", PARSE_EVERY_LINE, str(folder)])
        check = _process_seconds(_lfdtui("log", "check", *logs))
        analyze = _process_seconds(
            _lfdtui("analyze", str(folder), "--out", str(Path(scratch) / "out"))
        )
    what = f"{len(logs)} logs, {lines} lines, {size / 1e6:.1f} MB"
    return [
        _row(
            f"analyze ({what})",
            analyze,
            "json.loads of every line",
            parse,
            "<= 15x",
            analyze <= 15 * parse,
        ),
        _row(
            f"log check ({what})",
            check,
            "json.loads of every line",
            parse,
            "(the floor of analyze)",
            True,
        ),
    ]


def _fit(learner: Any, size: int, trace: bool = True) -> dict[str, Any]:
    """One timed fit on the `size` x `size` bench map, and with `trace` one more under
    tracemalloc for the peak memory (tracing slows allocations, so it is not the timed one).
    Also the objective's work per evaluation, T x S x A (horizon, states, actions), and the
    performance of the fitted reward planned with the discount that looks as far in map widths
    as the study's 0.9 does on the 48 x 48 map (`scaled_discount`: not judged)."""
    world = GridWorld(open_grid(size))
    demos = bench_demonstrations(world, DEMONSTRATIONS, np.random.default_rng(0))
    start = time.perf_counter()
    result = learner.fit(world, demos)
    seconds = time.perf_counter() - start
    peak = float("nan")
    if trace:
        tracemalloc.start()
        try:
            learner.fit(world, demos)
            peak = tracemalloc.get_traced_memory()[1] / 2**20
        finally:
            tracemalloc.stop()
    terminals = demo_terminals(demos)
    performance = summarise_rollouts(world, result.policy, terminals).performance
    discount = scaled_discount(size)
    scaled = (
        performance
        if discount == learner.discount  # the fit planned with it already
        else _performance_at(world, result.reward, discount, terminals)
    )
    return {
        "seconds": seconds,
        "fit_seconds": result.fit_seconds,
        "iterations": result.iterations,
        "evaluations": int(result.info.get("evaluations", result.iterations)),
        "work": result.info["horizon"] * world.n_states * world.n_actions,
        "performance": performance,
        "scaled_discount": discount,
        "performance_at_scaled_discount": scaled,
        "peak_mib": peak,
    }


def _performance_at(
    world: GridWorld, reward: np.ndarray, discount: float, terminals: frozenset[int]
) -> float:
    """Performance of `reward` (S,) planned by value iteration with `discount`."""
    _, q, _ = value_iteration(world, reward, discount, 1e-8)
    return summarise_rollouts(world, greedy_policy(q), terminals).performance


STUDY_DISCOUNT = MaxEntIRL().discount
"""The planner's discount of the default learner (the paper's 0.9)."""


def scaled_discount(size: int, discount: float = STUDY_DISCOUNT) -> float:
    """`discount` ** (48 / size): its horizon -1 / ln(discount) (about 9.5 moves for 0.9)
    grown in proportion to the map's width from the 48 x 48 map (0.961 at 128)."""
    return discount ** (48 / size)


def _fit_rows(
    label: str,
    reference: dict[str, Any],
    fit48: dict[str, Any],
    fit_large: dict[str, Any],
    large: int,
) -> list[dict[str, Any]]:
    """The two fit rows. The large row also gives what its time is made of against the fit at
    48: the work per evaluation (T x S x A), the evaluations, and the seconds per evaluation."""
    speedup = reference["fit_seconds"] / fit48["fit_seconds"]
    per_evaluation = (fit_large["fit_seconds"] / fit_large["evaluations"]) / (
        fit48["fit_seconds"] / fit48["evaluations"]
    )
    return [
        _row(
            f"fit 48x48{label}",
            fit48["fit_seconds"],
            "reference (L2 0.1, Adam, 200 it.)",
            reference["fit_seconds"],
            ">= 15x faster, perf >= 0.95",
            speedup >= 15 and fit48["performance"] >= 0.95,
            speedup=speedup,
            performance=fit48["performance"],
            iterations=fit48["iterations"],
            peak_mib=fit48["peak_mib"],
            baseline_performance=reference["performance"],
            baseline_peak_mib=reference["peak_mib"],
        ),
        _row(
            f"fit {large}x{large}{label}",
            fit_large["fit_seconds"],
            f"fit 48x48{label}",
            fit48["fit_seconds"],
            "<= 5x, <= 32 MiB, perf >= 0.95",
            fit_large["fit_seconds"] <= 5 * fit48["fit_seconds"]
            and fit_large["peak_mib"] <= 32
            and fit_large["performance"] >= 0.95,
            performance=fit_large["performance"],
            iterations=fit_large["iterations"],
            peak_mib=fit_large["peak_mib"],
            work_ratio=fit_large["work"] / fit48["work"],
            evaluations_ratio=fit_large["evaluations"] / fit48["evaluations"],
            seconds_per_evaluation_ratio=per_evaluation,
            scaled_discount=fit_large["scaled_discount"],
            performance_at_scaled_discount=fit_large["performance_at_scaled_discount"],
        ),
    ]


def learner_rows(large: int = 128) -> list[dict[str, Any]]:
    """The fit at 48 against the reference, and at `large` against the fit at 48: with the
    default settings, then as logs of schema 2 fitted (``precondition=False``,
    ``kernel="numpy"``: the figures before both were made the defaults)."""
    _fit(MaxEntIRL(), 8, trace=False)  # first-use imports, not timed
    reference = _fit(ReferenceMaxEnt(), 48)
    rows = []
    for label, learner in (
        ("", MaxEntIRL()),
        (", as schema 2", MaxEntIRL(precondition=False, kernel="numpy")),
    ):
        rows += _fit_rows(label, reference, _fit(learner, 48), _fit(learner, large), large)
    return rows


_TMUX_SERVERS = itertools.count()


def _tmux_first_screen(
    command: list[str], marker: str, env: dict[str, str], timeout: float = 60.0
) -> float | None:
    """Seconds from starting `command` in a fresh 80x24 tmux server to `marker` on screen;
    None when the command ends (its pane and server are gone) or `timeout` passes first.
    Each call has its own server: one still shutting down would take the next call's
    session with it."""
    socket = f"lfdtui-bench-{os.getpid()}-{next(_TMUX_SERVERS)}"
    env = {k: v for k, v in env.items() if not k.startswith("TMUX")}
    tmux: Callable[..., subprocess.CompletedProcess] = lambda *a: subprocess.run(  # noqa: E731
        ["tmux", "-L", socket, "-f", os.devnull, *a], env=env, capture_output=True, text=True
    )
    start = time.perf_counter()
    try:
        tmux("new-session", "-d", "-x", "80", "-y", "24", shlex.join(command))
        while time.perf_counter() - start < timeout:
            pane = tmux("capture-pane", "-p")
            if marker in pane.stdout:
                return time.perf_counter() - start
            if pane.returncode != 0:
                return None
            time.sleep(0.01)
        return None
    finally:
        tmux("kill-server")


TMUX_BASELINE = [
    sys.executable,
    "-c",
    "import textual.app, time; print('textual-imported'); time.sleep(60)",
]
"""The baseline started and watched the way `lfdtui run` is (tmux and its polling included):
reported beside the target's whole-process baseline, not judged."""
STARTUP_WORK = "run: start to first screen (tmux 80x24)"
WARM_STARTUP_WORK = "run: start to first screen, both from a bytecode cache (tmux 80x24)"


def startup_rows() -> list[dict[str, Any]]:
    """`lfdtui run` to its first screen against `python -c "import textual.app"`, best of 3
    each: as this environment starts both, then with a bytecode cache that both write on a
    first run and read on the timed ones (as an installed copy, whose bytecode pip writes)."""
    if shutil.which("tmux") is None:
        return [
            _row(
                work,
                float("nan"),
                "import textual.app",
                float("nan"),
                "<= 2x",
                False,
                note="tmux not found: not measured",
            )
            for work in (STARTUP_WORK, WARM_STARTUP_WORK)
        ]
    with tempfile.TemporaryDirectory(prefix="lfdtui-bench-") as scratch:
        folder = Path(scratch)
        cached = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        cached["PYTHONPYCACHEPREFIX"] = str(folder / "bytecode")
        note = (
            {
                "note": "lfdtui's modules compiled at every start (no bytecode cache may be "
                "written: PYTHONDONTWRITEBYTECODE)"
            }
            if _compiled_at_start()
            else {}
        )
        return [
            _startup_row(folder, STARTUP_WORK, dict(os.environ), warm_up=False, **note),
            _startup_row(folder, WARM_STARTUP_WORK, cached, warm_up=True),
        ]


def _startup_row(
    folder: Path, work: str, env: dict[str, str], warm_up: bool, **extra: Any
) -> dict[str, Any]:
    """One start-up row in `env`; with `warm_up`, each command runs once untimed first."""
    from lfdtui.tui.pilot import BENCH_STUDY

    study = folder / "bench.toml"
    study.write_text(BENCH_STUDY, encoding="utf-8")
    baseline_command = [sys.executable, "-c", "import textual.app"]
    sessions = folder / ("sessions-warm" if warm_up else "sessions")
    if warm_up:
        _process_seconds(baseline_command, env)
    baseline = min(_process_seconds(baseline_command, env) for _ in range(3))
    in_tmux = [_tmux_first_screen(TMUX_BASELINE, "textual-imported", env) for _ in range(3)]
    extra["baseline_in_tmux_seconds"] = min(
        [t for t in in_tmux if t is not None], default=float("nan")
    )
    times = []
    for run in range(4 if warm_up else 3):
        command = _lfdtui(
            "run",
            "--participant",
            f"bench{run}",
            "--condition",
            "ef",
            "--pilot",
            "--study",
            str(study),
            "--sessions",
            str(sessions),
        )
        times.append(_tmux_first_screen(command, "quit", env))
    timed = [t for t in times[1 if warm_up else 0 :] if t is not None]
    if not timed:
        return _row(
            work,
            float("nan"),
            "import textual.app",
            baseline,
            "<= 2x",
            False,
            note="the first screen did not appear within 60 s",
        )
    first = min(timed)
    return _row(
        work, first, "import textual.app", baseline, "<= 2x", first <= 2 * baseline, **extra
    )


def _compiled_at_start() -> bool:
    """Whether `lfdtui run` compiles lfdtui's modules from source at every start, as it does
    from a source tree (an editable install) under PYTHONDONTWRITEBYTECODE: no bytecode file
    beside them, none written (textual's, compiled when installed, are read)."""
    cached = Path(importlib.util.cache_from_source(str(Path(__file__).with_name("main.py"))))
    return sys.dont_write_bytecode and not cached.exists()


SIMULATE_SESSIONS = 6
"""Sessions of the simulate row: default study, adaptive teacher, default population."""


def _simulate_cpu(run_one: Callable[[int], Any], sessions: int) -> tuple[float, float]:
    """(CPU seconds, wall seconds) per session of `run_one(seed)` for seeds 0..sessions-1."""
    cpu, wall = time.process_time(), time.perf_counter()
    for seed in range(sessions):
        run_one(seed)
    return ((time.process_time() - cpu) / sessions, (time.perf_counter() - wall) / sessions)


def simulate_rows(sessions: int = SIMULATE_SESSIONS) -> list[dict[str, Any]]:
    """The simulate row: writing each session's log against the power path's sessions."""
    from lfdtui.learn.kernels import compile_kernels
    from lfdtui.sim.memory import simulate_in_memory
    from lfdtui.sim.population import load_population
    from lfdtui.sim.teachers import SimulatedClock, drive_session, participant_teacher
    from lfdtui.store.session import Session
    from lfdtui.study.config import load_study

    config, people = load_study(None), load_population(None)
    compile_kernels()  # neither path pays the compiler inside the timing
    simulate_in_memory(config, "warm-up", "ef", 0, "adaptive", people)
    condition = ("ef", "nf")
    with tempfile.TemporaryDirectory(prefix="lfdtui-bench-") as scratch:

        def written(seed: int, write_once: bool) -> None:  # as run_simulated_session does
            teacher, extra = participant_teacher("adaptive", seed, people)
            clock = SimulatedClock()
            session = Session.start(
                config,
                Path(scratch) / str(write_once),
                f"sim-bench-{seed:03d}",
                condition[seed % 2],
                seed=seed,
                clock=clock,
                header_extra=extra,
                warm_start=True,
                write_once=write_once,
            )
            try:
                drive_session(session, teacher, clock=clock)
            finally:
                session.close()

        power_cpu, power_wall = _simulate_cpu(
            lambda seed: simulate_in_memory(
                config, f"sim-bench-{seed:03d}", condition[seed % 2], seed, "adaptive", people
            ),
            sessions,
        )
        once_cpu, once_wall = _simulate_cpu(lambda seed: written(seed, True), sessions)
        lines_cpu, lines_wall = _simulate_cpu(lambda seed: written(seed, False), sessions)
    return [
        _row(
            f"simulate, {sessions} sessions, each log written once (CPU s / session)",
            once_cpu,
            "the power path, logs in memory (CPU s / session)",
            power_cpu,
            "<= 2x",
            once_cpu <= 2 * power_cpu,
            wall_seconds=once_wall,
            baseline_wall_seconds=power_wall,
            line_by_line_cpu_seconds=lines_cpu,
            line_by_line_wall_seconds=lines_wall,
        )
    ]


def run_targets(study_logs: Path | None = None) -> dict[str, Any]:
    """Every target row, with the machine and its load while measuring."""
    load_before = os.getloadavg()
    rows = startup_rows() + analysis_rows(study_logs) + learner_rows() + simulate_rows()
    return {
        "cpus": os.cpu_count(),
        "cpu_model": _cpu_model(),
        "load_before": list(load_before),
        "load_after": list(os.getloadavg()),
        "rows": rows,
    }


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"
