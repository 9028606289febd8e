"""Session commands: `lfdtui log check`, `resume`, `replay`, `simulate`."""

from __future__ import annotations

import time
from collections import Counter
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from lfdtui.cli.common import (
    CONDITION_METAVAR,
    PilotOption,
    SessionsOption,
    StudyOption,
    assignment_mode,
    check_jobs,
    check_statement_filled,
    check_terminal,
    explainer_name,
    flag,
    sessions_folder,
)
from lfdtui.errors import LfdError
from lfdtui.safetext import one_line, plain, rich_text
from lfdtui.store.chain import KEY_ENV
from lfdtui.store.integrity import ALLOW_OLD_FLAG, verify_log
from lfdtui.store.log_reader import NeverStarted
from lfdtui.study.config import load_study
from lfdtui.study.vocab import AUTO, ChainAlgorithm, EventType, condition_label

PopulationOption = Annotated[
    Path | None,
    typer.Option(
        "--population",
        help="Population file the simulated teachers draw their parameters from "
        "(default: the shipped default population).",
    ),
]
"""``--population`` of `resume --teacher` and `simulate`."""
AllowOldLogs = Annotated[
    bool,
    flag(
        ALLOW_OLD_FLAG,
        f"With ${KEY_ENV} set: accept logs without a hash chain "
        "(schema 1) and ledger records written before the ledger was keyed, where "
        "nothing in the folder contradicts their age (a key cannot vouch for them).",
    ),
]
"""The option that accepts old, unkeyed logs under a key (`verify_log`'s `allow_old`)."""
NO_KEY_NOTE = (
    f"no ${KEY_ENV}: anyone who can write these files can recompute the chain and "
    "the ledger; with a key set before the study starts, an edit by someone without "
    "the key is detected (see the log format: docs/reference/log-format.md)"
)

log_app = typer.Typer(
    no_args_is_help=True,
    rich_markup_mode=None,
    help="Check session logs.\n\n"
    "Example: lfdtui log check sessions/P01_default_20261212T101500Z.jsonl",
)


@log_app.command("check")
def log_check(
    files: list[Path] = typer.Argument(
        ..., metavar="FILE", help="One or more session logs (.jsonl)."
    ),
    allow_old: AllowOldLogs = False,
) -> None:
    """Validate session logs against their JSON Schema and the protocol, and summarise them.

    Exit 0 when every log is valid (an incomplete session is valid: it can be resumed; an
    empty or header-less log is reported as "never started"), 1 when problems are found
    (also a log that the ledger beside the files names but that is missing), 2 when a log
    cannot be read at all.

    Example: lfdtui log check sessions/P01_default_20261212T101500Z.jsonl
    """
    gone = _missing_logs(files)
    if len(files) == 1:
        try:
            ok = _check_one_log(files[0], allow_old)
        except NeverStarted as error:
            typer.echo(one_line(error))
            ok = True
        if not ok or gone:
            raise typer.Exit(1)
        return
    unreadable = bad = 0
    for file in files:
        try:
            bad += not _check_one_log(file, allow_old)
        except NeverStarted as error:  # nothing was logged: not a problem of the others
            typer.echo(one_line(error))
        except LfdError as error:  # one unreadable log does not stop the others
            unreadable += 1
            typer.echo(f"error: {one_line(error)}", err=True)
    if unreadable:
        raise typer.Exit(2)
    if bad or gone:
        raise typer.Exit(1)


def _missing_logs(files: list[Path]) -> int:
    """Print, for each folder of `files`, every log its ledger names that is gone (a problem:
    deleted or moved); returns how many."""
    from lfdtui.store.integrity import folder_inventory, missing_log_problem

    gone = 0
    for folder in sorted({file.parent for file in files}):
        names = [p.name for p in folder.glob("*.jsonl")] if folder.is_dir() else []
        inventory = folder_inventory(folder, names)
        for record in inventory.missing if inventory else ():
            typer.echo(f"problem: {plain(folder)}/{plain(missing_log_problem(record))}")
            gone += 1
    return gone


def _check_one_log(file: Path, allow_old: bool = False) -> bool:
    """Check and summarise one log; False when it has problems (LogError if unreadable)."""
    result = verify_log(file, allow_old)
    log = result.log
    header = log.header
    kinds = Counter(e["type"] for e in log.events)
    learned = [e for e in log.events if e["type"] == EventType.LEARNED]
    ends = [e for e in log.events if e["type"] == EventType.END]
    console = Console(soft_wrap=True)  # piped: whole lines, no wrapping at 80 columns
    safe = {
        key: rich_text(header.get(key))
        for key in ("participant", "condition", "study_name", "seed", "started_utc")
    }
    console.print(f"[bold]{rich_text(file)}[/]")
    console.print(
        f"participant {safe['participant']}  condition {safe['condition']}  "
        f"study {safe['study_name']}  seed {safe['seed']}  "
        f"started {safe['started_utc']}",
        highlight=False,
    )
    demos = [e for e in log.events if e["type"] == EventType.DEMO_END and not e.get("practice")]
    console.print(
        f"{len(log.events)} events; {sum(1 for d in demos if d.get('valid') is True)} "
        f"valid and {sum(1 for d in demos if d.get('valid') is False)} invalid "
        f"demonstrations; {len(learned)} sets; {kinds.get('resumed', 0)} resumes"
    )
    if learned and not result.problems:
        console.print(
            "performance by set: "
            + ", ".join(  # numbers: checked by verify_log
                f"{e['set']}: {e['performance']:.0%}" for e in learned
            )
        )
        unconverged = [e for e in learned if e.get("converged") is False]
        if unconverged:
            console.print(
                "[yellow]warning:[/] the learner did not converge in set(s) "
                + ", ".join(
                    f"{e['set']} (gradient norm {_gradient_norm(e)} after "
                    f"{e.get('iterations')} iterations)"
                    for e in unconverged
                ),
                highlight=False,
            )
    console.print(
        f"ended: {rich_text(ends[-1].get('how'))}"
        if ends and log.complete
        else "ended: no (resumable)"
    )
    chain = header.get("chain")
    notes = result.notes + (
        [NO_KEY_NOTE]
        if isinstance(chain, dict) and chain.get("alg") == ChainAlgorithm.PLAIN
        else []
    )
    for note in notes:
        console.print(f"note: {rich_text(note)}", highlight=False)
    for problem in result.problems:
        console.print(f"[red]problem:[/] {rich_text(problem)}", highlight=False)
    if result.problems:
        return False
    console.print("[green]ok[/]")
    return True


def resume(
    participant: str = typer.Argument(
        ..., metavar="PARTICIPANT", help="The participant id whose session to continue."
    ),
    sessions: SessionsOption = None,
    study: Annotated[
        Path | None,
        typer.Option(
            "--study",
            help="The study file the session was started with (default: the packaged "
            "default study).",
        ),
    ] = None,
    teacher: str | None = typer.Option(
        None,
        "--teacher",
        help="Finish the session headless with "
        "a simulated teacher instead of the terminal app "
        "(logged in the resume record; analysis then counts "
        "the session as partly simulated).",
    ),
    population: PopulationOption = None,
    ascii_only: bool = typer.Option(
        False,
        "--ascii",
        help="Plain ASCII characters only (a "
        "session started with --ascii resumes in ASCII anyway).",
    ),
    pilot: PilotOption = False,
) -> None:
    """Continue a session from its log: rebuild the state, log a resume, go on where it stopped.

    Refuses when the study configuration's hash differs from the logged one. A demonstration
    cut off mid-way is logged as interrupted and restarts.

    Example: lfdtui resume P01
    """
    from lfdtui.learn.maxent import INTERACTIVE_KERNEL
    from lfdtui.store.session import Session

    if teacher:
        _check_teacher(teacher)
    config = load_study(study)
    folder = sessions_folder(sessions)
    if teacher:
        _resume_with_teacher(folder, participant, config, teacher, population)
        return
    if _resumable(folder, participant) or _next_block(folder, participant, config):
        check_statement_filled(config, study, pilot)  # else Session.resume says why not
    block = _next_block(folder, participant, config)
    if block is not None:  # a within design, between two blocks
        from lfdtui.study.design import design_of

        session = Session.start(
            config, folder, participant, "auto", block=block, kernel=INTERACTIVE_KERNEL
        )
        notes = [f"block {block} of {design_of(config).count} begins"]
    else:
        session, notes = Session.resume(folder, participant, config, kernel=INTERACTIVE_KERNEL)
    _tell_resumed(session.path, notes)
    from lfdtui.tui.app import run_app

    try:
        check_terminal()
    except LfdError:
        session.close()  # the log stays resumable: a 'resumed' record with nothing after it
        raise
    run_app(session, notes=notes, ascii_only=ascii_only, sessions_dir=sessions)


def _next_block(folder: Path, participant: str, config) -> int | None:
    """The block of a within design `participant` starts now (the last one completed, more
    to come), or None (a between study, a block to resume, or their part is over)."""
    from lfdtui.store.blocks import block_state
    from lfdtui.study.ids import check_participant_id

    if config.design is None or not folder.is_dir():
        return None
    state = block_state(folder, check_participant_id(participant), config)
    return state.next_block if state.latest else None  # no block yet: run starts block 1


def _resumable(folder: Path, participant: str) -> bool:
    """Whether `participant` has a session in `folder` that resume would continue."""
    from lfdtui.store.session import session_state
    from lfdtui.study.ids import check_participant_id

    try:
        return (
            folder.is_dir()
            and session_state(folder, check_participant_id(participant))[0] == "resumable"
        )
    except LfdError:
        return False


def _gradient_norm(learned: dict) -> str:
    """A checked learned record's gradient norm (a number, or null as BC logs it)."""
    norm = learned.get("gradient_norm")
    return "n/a" if norm is None else f"{norm:.3g}"


def _tell_resumed(path: Path, notes: list[str]) -> None:
    typer.echo(f"resuming {plain(path)}", err=True)
    for note in notes:
        typer.echo(f"note: {plain(note)}", err=True)


def _resume_with_teacher(
    folder: Path, participant: str, config, teacher: str, population: Path | None
) -> None:
    """`lfdtui resume --teacher`: a simulated teacher, drawn from the session's seed, plays
    the rest of the session headless."""
    from lfdtui.sim.population import load_population
    from lfdtui.sim.teachers import drive_session, participant_teacher
    from lfdtui.store.integrity import require_valid_header
    from lfdtui.store.log_reader import latest_session, read_log
    from lfdtui.store.session import Session

    path = latest_session(folder, participant)
    header = read_log(path).header if path is not None else {"seed": 0}
    if path is not None:
        require_valid_header(path, header)  # a bad seed is an error line, not a traceback
    model, extra = participant_teacher(teacher, int(header["seed"]), load_population(population))
    session, notes = Session.resume(folder, participant, config, teacher=extra["teacher"])
    _tell_resumed(session.path, notes)
    try:
        drive_session(session, model)
    finally:
        session.close()
    typer.echo(f"resumed and finished: {plain(session.path)}")


def _check_teacher(name: str) -> None:
    """An unknown --teacher is a one-line error, not a traceback from make_teacher."""
    from lfdtui.sim.teachers import teachers

    known = teachers()
    if name not in known:
        raise LfdError(
            f"unknown teacher {name!r}", where="--teacher", hint="one of " + ", ".join(known)
        )


def replay(
    log_file: Path = typer.Argument(..., metavar="LOG", help="A session log (.jsonl)."),
    headless: bool = typer.Option(
        False, "--headless", help="Replay through the engine only, no screen."
    ),
    verify: bool = typer.Option(
        False,
        "--verify",
        help="Compare every logged learner result and "
        "drawn state with what the engine produces now; exit 1 on any difference.",
    ),
    through_app: bool = typer.Option(
        False,
        "--through-app",
        help="With --headless: drive the real app with the logged keys and compare the logs.",
    ),
    speed: float = typer.Option(
        1.0, "--speed", help="Playback speed in the app (2 = twice as fast)."
    ),
    ascii_only: bool = typer.Option(
        False,
        "--ascii",
        help="Plain ASCII characters only (a session drawn in ASCII replays in ASCII anyway).",
    ),
    allow_old: AllowOldLogs = False,
) -> None:
    """Replay a recorded session: headless through the engine, or visibly in the app.

    Example: lfdtui replay sessions/P01_default_20261212T101500Z.jsonl --headless --verify
    """
    from lfdtui.store.session import replay as replay_log

    if not headless:
        from lfdtui.tui.app import replay_in_app

        replay_in_app(log_file, speed=speed, ascii_only=ascii_only)
        return
    if through_app:
        from lfdtui.tui.pilot import replay_through_app

        differences = replay_through_app(log_file)
        _report_differences(log_file, differences, "the app's log")
        return
    if verify:
        checked = verify_log(log_file, allow_old)  # every `log check` check first
        if checked.problems:
            _report_differences(
                log_file,
                checked.problems,
                "the log checks",
                what_failed="problem(s) found by the log checks",
            )
    result = replay_log(log_file)
    typer.echo(
        f"{plain(log_file)}: {result.events} events, {result.inputs} inputs replayed"
        + ("; a half-written last line was ignored" if result.truncated_tail else "")
    )
    if result.unlogged:
        typer.echo(
            f"note: the log ends part-way through its last event (interrupted); "
            f"missing: {', '.join(result.unlogged)} (lfdtui resume writes them)"
        )
    if verify:
        _report_differences(log_file, result.differences, "the engine")


def _report_differences(
    log_file: Path, differences: list[str], what: str, what_failed: str | None = None
) -> None:
    if differences:
        typer.echo(
            f"{len(differences)} "
            + (what_failed or f"difference(s) between the log and {what}")
            + ":"
        )
        for line in differences[:50]:
            typer.echo(f"  {plain(line)}")
        if len(differences) > 50:
            typer.echo(f"  ... and {len(differences) - 50} more")
        raise typer.Exit(1)
    typer.echo(f"verified: {what} reproduces every logged event of {plain(log_file)}")


MAX_SIMULATED = 10_000
"""simulate --participants: at most this many sessions (logs written to disk) in one run."""


def simulate(
    participants: int = typer.Option(..., "--participants", "-n", min=1, help="How many sessions."),
    teacher: str = typer.Option(
        "basic",
        "--teacher",
        help="The simulated teacher model: basic, ironing, adaptive or null "
        "(docs/guide/piloting.md).",
    ),
    condition: str = typer.Option(
        AUTO,
        "--condition",
        metavar=CONDITION_METAVAR,
        help="ef, nf, or auto (balanced by the ledger); a study file "
        "with its own [conditions.NAME] takes their names instead "
        "of ef and nf.",
    ),
    seed: int = typer.Option(
        0,
        "--seed",
        help="Seed of the whole run; the sessions' seeds are "
        "spawned from it (different seeds share no participant).",
    ),
    explainer: str | None = typer.Option(
        None,
        "--explainer",
        help="Replaces every condition's explainer (default: each "
        "condition's own, adaptive for EF and NF): adaptive (the paper's explainer), random (the "
        "robot's trajectories from uniformly random starts), none (nothing) or sham (a decoy "
        "robot's trajectories with the same counts and labels: a control, simulation only).",
    ),
    out: Path | None = typer.Option(
        None, "--out", help="Folder for the logs (default: the sessions folder)."
    ),
    study: StudyOption = None,
    population: PopulationOption = None,
    jobs: int = typer.Option(
        1,
        "--jobs",
        "-j",
        min=1,
        help="Worker processes of the embedded Dask cluster (1: run here, no cluster).",
    ),
    scheduler: str | None = typer.Option(
        None,
        "--scheduler",
        help="Run on an existing Dask cluster, e.g. tcp://HOST:8786 (then --jobs is ignored).",
    ),
    pace: float = typer.Option(
        0.0, "--pace", min=0.0, help="Seconds to wait between events (a slow, watchable pilot)."
    ),
) -> None:
    """Run whole sessions with simulated participants through the study engine.

    The logs are ordinary session logs, flagged as simulated in their header (with the
    teacher, its population and the participant's drawn parameters): check, replay and
    analyse them like real ones. Participant ids are sim-SEED-NNN. Every session's condition
    is assigned through the ledger (mode auto: the study's balancing rule) in participant
    order before any session runs, so the same command gives the same sessions whatever
    --jobs is, and concurrent simulate runs into one folder stay balanced. Each log is
    written once, whole, when its session ends (a --pace run line by line, for lfdtui
    monitor): the same command again after a killed run runs only the missing sessions.
    Of a within study each participant does every block, in the order the ledger gives,
    participant after participant (--jobs and --scheduler do not apply).

    Example: lfdtui simulate --participants 26 --teacher adaptive --seed 1 --jobs 2 --out pilot/
    """
    from lfdtui.sim.batch import participant_ids, plan_sessions, run_simulation
    from lfdtui.sim.population import load_population
    from lfdtui.store.ledger import BatchReservation
    from lfdtui.store.log_reader import find_sessions

    _check_teacher(teacher)
    if explainer is not None:
        explainer_name(explainer)
    if participants > MAX_SIMULATED:
        raise LfdError(
            f"{participants} sessions; at most {MAX_SIMULATED} in one run",
            where="--participants",
            hint="run several seeds into the folder",
        )
    check_jobs(jobs)
    config = load_study(study)
    condition = assignment_mode(condition, config)
    people = load_population(population)
    folder = sessions_folder(out)
    if config.design is not None:
        if condition != AUTO:
            raise LfdError(
                f"{condition!r} is not for a within design: its blocks take "
                "their conditions from the order the ledger assigns",
                where="--condition",
                hint="leave --condition out (auto)",
            )
        started = time.perf_counter()
        paths = _simulate_within(
            config, folder, participants, seed, teacher, pace, people, explainer
        )
        typer.echo(simulation_summary(paths, teacher, time.perf_counter() - started, explainer))
        return
    with BatchReservation(folder) as batch:  # a kill before a session leaves no ghost
        plan = plan_sessions(
            folder,
            participants,
            condition,
            seed,
            teacher,
            rule=config.assignment,
            block_size=config.block_size,
            batch=batch,
            conditions=config.condition_names,
        )
        planned = {item.participant for item in plan}
        earlier = [
            find_sessions(folder, p)[-1]
            for p in participant_ids(participants, seed)
            if p not in planned
        ]
        if earlier:
            typer.echo(
                f"{len(earlier)} of the {participants} sessions are here already (an "
                f"earlier run of this command); running the other {len(plan)}",
                err=True,
            )
        console = Console(stderr=True)
        shown = f"{rich_text(explainer)} explainer" if explainer else "each condition's explainer"
        title = f"[bold]simulate[/] ({rich_text(teacher)}, {shown})"
        with Progress(
            TextColumn(title),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("sessions"),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=console,
            disable=not console.is_terminal,
        ) as progress:
            bar = progress.add_task("sessions", total=len(plan))

            def done(path: Path) -> None:
                progress.advance(bar)
                typer.echo(f"wrote {plain(path)}")

            started = time.perf_counter()
            paths = run_simulation(
                config,
                folder,
                plan,
                teacher,
                jobs=jobs,
                pace=pace,
                population=people,
                scheduler=scheduler,
                on_done=done,
                explainer=explainer,
            )
    typer.echo(
        simulation_summary(
            earlier + paths,
            teacher,
            time.perf_counter() - started,
            explainer,
            config.condition_labels,
        )
    )


def _simulate_within(
    config,
    folder: Path,
    participants: int,
    seed: int,
    teacher: str,
    pace: float,
    people,
    explainer: str | None,
) -> list[Path]:
    """Simulated participants of a within design (ids sim-SEED-NNN, seeds as a between run's),
    one after another in participant order (so the ledger gives the same orders on every
    run), each doing every block (`run_simulated_participant`); a run killed part-way is
    finished by the same command (the blocks logged already are kept). The logs' paths."""
    from lfdtui.sim.batch import participant_ids, session_seeds
    from lfdtui.sim.teachers import run_simulated_participant
    from lfdtui.store.log_reader import find_sessions

    paths: list[Path] = []
    for pid, person_seed in zip(
        participant_ids(participants, seed), session_seeds(seed, participants), strict=True
    ):
        written = run_simulated_participant(
            config, folder, pid, person_seed, teacher, pace, people, explainer
        )
        for path in written:
            typer.echo(f"wrote {plain(path)}")
        paths += find_sessions(folder, pid)
    return paths


def simulation_summary(
    paths: list[Path],
    teacher: str,
    seconds: float,
    explainer: str | None = None,
    labels: dict[str, str] | None = None,
) -> str:
    """One line: how many sessions per condition (in the order of `labels`, name -> label,
    then by name) reached the threshold, how many valid demonstrations those sessions had
    given when they reached it (mean), and how long the run took (naming an explainer that
    replaced the conditions' own other than adaptive)."""
    from lfdtui.store.log_reader import read_log

    by_condition: dict[str, list[int | None]] = {}
    for path in paths:
        log = read_log(path)
        reached = next(
            (
                e["demonstrations"]
                for e in log.events
                if e["type"] == EventType.LEARNED and e.get("threshold_reached")
            ),
            None,
        )
        by_condition.setdefault(log.header["condition"], []).append(reached)
    parts = []
    order = list(labels or {})
    for condition in sorted(
        by_condition, key=lambda c: (c not in order, order.index(c) if c in order else 0, c)
    ):
        runs = by_condition[condition]
        demos = [d for d in runs if d is not None]
        mean = (
            f" (with {sum(demos) / len(demos):.1f} valid demonstrations given by then, on average)"
            if demos
            else ""
        )
        parts.append(
            f"{condition_label(condition, labels)} {len(demos)}/{len(runs)} reached "
            f"the threshold{mean}"
        )
    shown = "" if explainer in (None, "adaptive") else f", {explainer} explainer"
    return f"simulated {len(paths)} sessions ({teacher}{shown}) in {seconds:.1f} s: " + "; ".join(
        parts
    )
