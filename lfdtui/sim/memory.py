"""A simulated session whose log stays in memory: the records a `SessionWriter` would write
(same header, seq, simulated-clock ``t_mono``, JSON round-trip), without a file or an fsync.

`lfdtui power` runs thousands of sessions and keeps only per-participant summaries; this is
how it runs them unless ``--keep-logs`` asks for real (crash-safe) log files.
"""

from __future__ import annotations

from pathlib import Path

from lfdtui.sim.teachers import SimulatedClock, drive_session, participant_teacher
from lfdtui.store.log import format_utc, make_header, utc_now
from lfdtui.store.log_reader import SessionLog
from lfdtui.store.log_writer import as_logged
from lfdtui.store.session import logged_explainer
from lfdtui.study.config import StudyConfig
from lfdtui.study.engine import StudyEngine
from lfdtui.study.schema import current_header


class MemorySession:
    """The `Session` interface (`step`, `engine`, `submit`, `participant`) over a list."""

    def __init__(self, engine: StudyEngine, header: dict, clock: SimulatedClock):
        self.engine = engine
        self.header = header
        self.clock = clock
        self.events: list[dict] = []
        self._t_utc = format_utc(utc_now())
        self._write([("step", {"name": engine.step.name})])

    @property
    def step(self):
        return self.engine.step

    @property
    def participant(self) -> str:
        return self.header["participant"]

    def submit(self, event_type: str, data: dict | None = None) -> list[dict]:
        return self._write(self.engine.handle(event_type, data))

    def _write(self, records: list[tuple[str, dict]]) -> list[dict]:
        out = []
        for kind, data in records:
            last = self.events[-1]["t_mono"] if self.events else 0.0
            event = {
                "type": kind,
                "seq": len(self.events) + 1,
                "t_utc": self._t_utc,
                "t_mono": round(max(self.clock(), last), 6),
                **data,
            }
            event = as_logged(event)  # exactly what a log file would hold
            self.events.append(event)
            out.append(event)
        return out

    def log(self) -> SessionLog:
        return SessionLog(Path(f"{self.participant}.jsonl"), self.header, self.events)


def simulate_in_memory(
    config: StudyConfig,
    participant: str,
    condition: str,
    seed: int,
    teacher_name: str,
    population,
    explainer: str | None = None,
) -> SessionLog:
    """One whole simulated session of `condition` (one of the study's), explained by
    `explainer` (None: the condition's own), its log kept in memory."""
    teacher, extra = participant_teacher(teacher_name, seed, population, explainer)
    extra.update(logged_explainer(config, condition, explainer, simulated=True))
    map_text, practice_text = _map_texts(config)
    engine = StudyEngine(
        config, condition, seed, map_text, practice_text, warm_start=True, explainer=explainer
    )
    fields = make_header(
        participant,
        config,
        condition,
        seed,
        map_text,
        condition_mode=condition,
        practice_map_text=practice_text,
        learner_warm_start=True,
        **extra,
    )
    header = current_header(fields)
    clock = SimulatedClock()
    session = MemorySession(engine, header, clock)
    drive_session(session, teacher, clock=clock)
    return session.log()


def simulate_blocks_in_memory(
    config: StudyConfig,
    participant: str,
    order: int,
    seed: int,
    teacher_name: str,
    population,
    explainer: str | None = None,
) -> list[SessionLog]:
    """A simulated within participant's blocks in order number `order` of the design, their
    logs in memory: one person (parameters drawn by `seed`), a seed per block
    (`lfdtui.sim.teachers.block_seeds`), each block on its map with its header's ``block``
    record; stops after a block that does not complete."""
    from lfdtui.sim.teachers import block_seeds
    from lfdtui.study.design import block_config, block_header, design_of
    from lfdtui.study.steps import EndedInfo
    from lfdtui.study.vocab import SessionEnd

    design, logs = design_of(config), []
    for index, block_seed in enumerate(block_seeds(seed, design.count), start=1):
        study = block_config(config, order, index)
        condition = design.block_at(order, index).condition
        teacher, extra = participant_teacher(
            teacher_name, block_seed, population, explainer, person_seed=seed
        )
        extra.update(logged_explainer(study, condition, explainer, simulated=True))
        map_text, practice_text = _map_texts(study)
        engine = StudyEngine(
            study,
            condition,
            block_seed,
            map_text,
            practice_text,
            warm_start=True,
            explainer=explainer,
        )
        fields = make_header(
            participant,
            study,
            condition,
            block_seed,
            map_text,
            condition_mode="auto",
            practice_map_text=practice_text,
            learner_warm_start=True,
            **extra,
            block=block_header(design, order, index),
        )
        clock = SimulatedClock()
        session = MemorySession(engine, current_header(fields), clock)
        drive_session(session, teacher, clock=clock)
        logs.append(session.log())
        info = engine.step.info
        if not isinstance(info, EndedInfo) or info.how != SessionEnd.COMPLETED:
            break
    return logs


_MAP_TEXTS: dict[tuple[str, str], tuple[str, str]] = {}


def _map_texts(config: StudyConfig) -> tuple[str, str]:
    """The study's map and practice-map texts, read once per process, study and map (a
    within design's blocks share the study's text, each on its own map)."""
    key = (config.sha256, str(config.map))  # the practice map is the study text's
    if key not in _MAP_TEXTS:
        _MAP_TEXTS[key] = (config.load_map().text, config.load_practice_map().text)
    return _MAP_TEXTS[key]
