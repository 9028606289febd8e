"""Populations, the null teacher, simulated labelling, and the ledger's one balancing rule."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from helpers import SMALL_STUDY
from lfdtui.analysis.metrics import load_sessions, provenance, select_sessions
from lfdtui.sim.memory import simulate_in_memory
from lfdtui.sim.population import PARAMETERS, PopulationError, load_population, parse_population
from lfdtui.sim.teachers import run_simulated_session
from lfdtui.store.ledger import Ledger, next_condition
from lfdtui.store.log_reader import SessionLog, read_log
from lfdtui.store.session import Session, replay
from lfdtui.study.config import study_from_text
from lfdtui.study.engine import StudyEngine
from lfdtui.study.schema import LOG_SCHEMA_VERSION

pytestmark = pytest.mark.slow  # among the suite's longest modules: it starts first

ENV = {**os.environ, "PYTHONPATH": os.environ.get("PYTHONPATH", "")}


def lfdtui(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "lfdtui", *args],
        capture_output=True,
        text=True,
        env=ENV,
        cwd=cwd,
        timeout=600,
    )


@pytest.fixture(scope="module")
def config():
    return study_from_text(SMALL_STUDY)


# ------------------------------------------------------------------------ populations


def test_default_population_draws_per_participant_reproducibly():
    people = load_population(None)
    first, again, other = people.draw(7), people.draw(7), people.draw(8)
    assert first == again and first != other
    assert list(first) == list(PARAMETERS)
    assert isinstance(first["home_radius"], int) and 1 <= first["home_radius"] <= 6
    assert all(0 <= first[k] <= 1 for k in ("explore", "uptake", "lapse_initial", "lapse_final"))


def test_bounds_are_respected_and_a_partial_file_keeps_the_defaults():
    people = parse_population(
        '[population]\nname = "narrow"\n[parameters.beta]\n'
        'dist = "normal"\nmean = 3.0\nsd = 5.0\nmin = 2.5\nmax = 3.5\n',
        "p.toml",
    )
    draws = [people.draw(seed)["beta"] for seed in range(300)]
    assert min(draws) >= 2.5 and max(draws) <= 3.5 and np.std(draws) > 0.2
    default = load_population(None)
    assert people.parameters["uptake"] == default.parameters["uptake"]
    assert people.name == "narrow" and people.sha256 != default.sha256


@pytest.mark.parametrize(
    "text, where",
    [
        ('[parameters.bta]\ndist = "fixed"\nvalue = 1\n', "parameters.bta"),
        ('[parameters.beta]\ndist = "gamma"\n', "parameters.beta.dist"),
        (
            '[parameters.beta]\ndist = "normal"\nmean = 1\nsd = 1\nmedian = 2\n',
            "parameters.beta.median",
        ),
        ('[parameters.uptake]\ndist = "uniform"\nlow = 2\nhigh = 3\n', "parameters.uptake"),
        ('[parameters.beta]\ndist = "lognormal"\nmedian = -1\nsigma = 1\n', "parameters.beta"),
        ('[parameters.beta]\ndist = "normal"\nmean = "x"\nsd = 1\n', "parameters.beta.mean"),
        ('[populaton]\nname = "x"\n', "populaton"),
    ],
)
def test_bad_population_files_name_the_key(text, where):
    with pytest.raises(PopulationError) as error:
        parse_population(text, "bad.toml")
    assert error.value.where == f"bad.toml: {where}"


def test_population_check_gives_one_error_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[parameters.lapse_final]\ndist = "beta"\na = 0\nb = 1\n')
    result = lfdtui("population", "check", str(bad))
    assert result.returncode == 2 and result.stdout == ""
    assert result.stderr.count("\n") == 1 and result.stderr.startswith(
        f"error: {bad}: parameters.lapse_final"
    )
    ok = lfdtui("population", "check", "default")
    assert ok.returncode == 0 and "ok: population 'default', 21 parameters" in ok.stdout


# ------------------------------------------------------------------------ teachers


def _inputs(log: SessionLog, keep_times: bool = False) -> list:
    """The participant's own events, without the explanation pages only EF sees."""
    out = []
    for event in log.events:
        if event["type"] in ("step", "learned", "demo_end", "end"):
            continue
        if event["type"] == "continue" and event.get("step") == "explanation":
            continue
        out.append(
            {
                k: v
                for k, v in event.items()
                if k not in ("seq", "t_utc", "prev") and (keep_times or k != "t_mono")
            }
        )
    return out


def test_null_teacher_behaves_identically_in_ef_and_nf(config):
    people = load_population(None)
    ef = simulate_in_memory(config, "n1", "ef", 21, "null", people)
    nf = simulate_in_memory(config, "n2", "nf", 21, "null", people)
    assert any(e["type"] == "explanation" or e.get("name") == "explanation" for e in ef.events)
    assert _inputs(ef) == _inputs(nf)
    # the adaptive teacher with the same seed does take the feedback in
    ad_ef = simulate_in_memory(config, "a1", "ef", 21, "adaptive", people)
    ad_nf = simulate_in_memory(config, "a2", "nf", 21, "adaptive", people)
    assert _inputs(ad_ef) != _inputs(ad_nf)


def test_simulated_log_header_clock_and_replay(tmp_path, config):
    people = load_population(None)
    path = run_simulated_session(
        config, tmp_path, "sim-5-000", "ef", 5, "adaptive", population=people
    )
    log = read_log(path)
    header = log.header
    assert (
        header["schema"] == LOG_SCHEMA_VERSION
        and header["simulated"] is True
        and header["learner_warm_start"] is True
    )
    assert header["teacher"] == {
        "name": "adaptive",
        "population": "default",
        "population_sha256": people.sha256,
        "parameters": people.draw(5),
    }
    moves = [e for e in log.events if e["type"] == "move"]
    gaps = np.diff([e["t_mono"] for e in moves])
    # the simulated clock: keys pressed about rt_move apart (0.1-5 s), not compute times
    assert 0.1 < float(np.median(gaps[gaps > 0])) < 5.0
    assert replay(path).differences == []
    memory = simulate_in_memory(config, "sim-5-000", "ef", 5, "adaptive", people)
    assert _inputs(memory, keep_times=True) == _inputs(log, keep_times=True)


# ------------------------------------------------------------------------ labelling


def _human_session(folder: Path, config, participant: str, seed: int) -> Path:
    from lfdtui.sim.teachers import drive_session, make_teacher

    session = Session.start(config, folder, participant, "nf", seed=seed)
    drive_session(session, make_teacher("basic", seed))
    session.close()
    return session.path


def test_resume_with_a_teacher_is_logged_and_left_out_of_the_human_analysis(tmp_path, config):
    folder = tmp_path / "s"
    study = tmp_path / "study.toml"
    study.write_text(SMALL_STUDY)
    for i, participant in enumerate(("P01", "P02", "P03")):
        _human_session(folder, config, participant, 30 + i)
    session = Session.start(config, folder, "P04", "ef", seed=40)
    session.submit("continue", {})
    session.submit("quit", {})
    session.close()
    result = lfdtui(
        "resume", "P04", "--sessions", str(folder), "--study", str(study), "--teacher", "ironing"
    )
    assert result.returncode == 0, result.stderr
    log = read_log(session.path)
    resumed = [e for e in log.events if e["type"] == "resumed"]
    assert resumed[0]["teacher"]["name"] == "ironing" and resumed[0]["teacher"]["parameters"]
    assert provenance(log) == ("partly simulated", "ironing")
    assert replay(session.path).differences == []
    loaded = load_sessions(sorted(folder.glob("*.jsonl")), with_events=False)
    human = select_sessions(loaded)
    assert [i.participant for i in human.included] == ["P01", "P02", "P03"]
    assert any("1 simulated or partly simulated session(s)" in n for n in human.notes)
    assert "left out of the human analysis" in human.excluded[0].reason
    everyone = select_sessions(
        load_sessions(sorted(folder.glob("*.jsonl")), with_events=False), include_simulated=True
    )
    assert len(everyone.included) == 4 and [i.participant for i in everyone.simulated] == ["P04"]


def test_schema_1_logs_are_human_unless_the_id_says_simulated(tmp_path, config):
    path = _human_session(tmp_path, config, "P09", 3)
    log = read_log(path)
    old_header = {
        k: v
        for k, v in log.header.items()
        if k not in ("simulated", "teacher", "learner_warm_start")
    }
    old = SessionLog(path, {**old_header, "schema": 1}, log.events)
    assert provenance(old) == ("human", "")
    renamed = SessionLog(path, {**old_header, "schema": 1, "participant": "sim-3-000"}, log.events)
    assert provenance(renamed) == ("simulated", "unknown")


def test_analyze_marks_simulated_outputs(tmp_path, config):
    folder = tmp_path / "pilot"
    people = load_population(None)
    for i in range(3):
        for condition in ("ef", "nf"):
            run_simulated_session(
                config,
                folder,
                f"sim-1-{condition}{i}",
                condition,
                50 + i,
                "adaptive",
                population=people,
            )
    result = lfdtui("analyze", str(folder), "--out", str(tmp_path / "out"), "--no-events")
    assert result.returncode == 0, result.stderr
    assert "SIMULATED DATA: 6 of 6" in " ".join(result.stdout.split())
    report = (tmp_path / "out" / "report.md").read_text()
    assert "> **Simulated data.** 6 of 6" in report and "Action pred. time (simulated)" in report
    participants = (tmp_path / "out" / "tables" / "participants.csv").read_text().splitlines()
    columns = participants[0].split(",")
    assert all(
        row.split(",")[columns.index("provenance")] == "simulated" for row in participants[1:]
    )


# ------------------------------------------------------------------------ balancing


def test_next_condition_is_the_ledgers_rule():
    def counts(ea, ec, na, nc):
        return {"ef": {"assigned": ea, "completed": ec}, "nf": {"assigned": na, "completed": nc}}

    assert next_condition(counts(0, 0, 0, 0)) == "ef"
    assert next_condition(counts(1, 0, 0, 0)) == "nf"
    assert next_condition(counts(2, 2, 2, 1)) == "nf"  # tie on assigned: fewer completed
    assert next_condition(counts(2, 1, 2, 2)) == "ef"


def test_concurrent_simulate_runs_stay_balanced_and_log_auto(tmp_path):
    study = tmp_path / "study.toml"
    study.write_text(SMALL_STUDY.replace("[study]\n", "[study]\nblock_size = 2\n"))  # 6 = 3 blocks
    folder = tmp_path / "s"
    runs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "lfdtui",
                "simulate",
                "-n",
                "3",
                "--seed",
                str(s),
                "--study",
                str(study),
                "--out",
                str(folder),
                "--condition",
                "auto",
            ],
            env=ENV,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        for s in (100, 200)
    ]
    for run in runs:
        assert run.wait(timeout=600) == 0, run.stderr.read()
    counts = Ledger(folder).counts()
    assert counts["ef"]["assigned"] == counts["nf"]["assigned"] == 3
    assert counts["ef"]["completed"] == counts["nf"]["completed"] == 3
    assert {r["mode"] for r in Ledger(folder).records()} == {"auto"}
    headers = [json.loads(p.read_text().splitlines()[0]) for p in folder.glob("*.jsonl")]
    assert {h["condition_mode"] for h in headers} == {"auto"} and len(headers) == 6


def test_the_teacher_registry_names_each_class_and_whether_it_draws_from_a_population():
    """The registry is data (no import of the models from lfdtui.sim.teachers);
    its population flag is what the classes are."""
    from lfdtui.sim.models import AdaptiveTeacher, IroningTeacher, ModelTeacher, NullTeacher
    from lfdtui.sim.teachers import TEACHER_MODELS, BasicTeacher, teachers, uses_population

    assert teachers() == {
        "basic": BasicTeacher,
        "ironing": IroningTeacher,
        "adaptive": AdaptiveTeacher,
        "null": NullTeacher,
    }
    for name, cls in teachers().items():
        assert uses_population(name) == issubclass(cls, ModelTeacher) == TEACHER_MODELS[name][1]


def test_population_show_prints_a_hostile_name_and_description_as_plain_text(tmp_path):
    """A population file's name and description reach the terminal literally: no rich markup
    acts, no control character reaches the screen."""
    text = (
        Path(__file__).resolve().parent.parent / "lfdtui/sim/data/default_population.toml"
    ).read_text()
    text = text.replace('name = "default"', 'name = "[bold red]evil\\u001b[2J"')
    text = text.replace(
        'description = "Novices', 'description = "[link=http://e]click[/link] Novices'
    )
    path = tmp_path / "evil.toml"
    path.write_text(text, encoding="utf-8")
    shown = lfdtui("population", "show", str(path))
    assert shown.returncode == 0, shown.stderr
    assert "\x1b" not in shown.stdout
    assert "[bold red]evil" in shown.stdout and "[link=http://e]click[/link]" in shown.stdout


def test_a_draw_from_the_choice_cdf_is_what_generator_choice_draws():
    from lfdtui.sim.models import choice_cdf, draw_from_cdf

    weights = np.random.default_rng(0).random((2000, 4)) ** 3
    ours, numpy_choice = np.random.default_rng(7), np.random.default_rng(7)
    for w in weights:
        p = w / w.sum()
        assert draw_from_cdf(ours, choice_cdf(p)) == int(numpy_choice.choice(4, p=p))
    assert ours.random() == numpy_choice.random()  # the same stream consumed


def test_a_model_teachers_cached_key_choice_draws_what_the_model_computes_at_every_move(config):
    from types import SimpleNamespace

    from lfdtui.sim.models import AdaptiveTeacher
    from lfdtui.world.dynamics import GridWorld

    world = GridWorld(config.load_map())
    cached = AdaptiveTeacher(np.random.default_rng(11), {"beta": 1.7})
    computed = AdaptiveTeacher(np.random.default_rng(11), {"beta": 1.7})
    walk = np.random.default_rng(5)
    keys = []
    for _ in range(600):  # positions revisited, so most draws come from the cache
        position = int(walk.choice(world.start_states))
        target = ("preferred", "non_preferred")[int(walk.integers(2))]
        demo = SimpleNamespace(position=position, budget=SimpleNamespace(target=target))
        key = cached.next_move(world, demo)
        p = computed._key_probabilities(world, target, position)
        assert key == int(computed.rng.choice(4, p=p))
        keys.append(key)
    assert len(set(keys)) == 4 and len(cached._move_cdfs) < 600


def _longest_invalid_run(log) -> int:
    run = longest = 0
    for event in log.events:
        if event["type"] == "demo_end" and not event["practice"]:
            run = 0 if event["valid"] else run + 1
            longest = max(longest, run)
    return longest


def test_a_noisy_driver_far_from_the_goals_tries_elsewhere_and_finishes():
    # Found by a power run: this participant (beta 1.07, home radius 1, explore 0.006) failed
    # 568 of its first 570 demonstrations from the same region and never ended its session.
    from lfdtui.analysis.power import participant_seeds

    config, people = study_from_text(""), load_population(None)
    seed = participant_seeds(1, 13, 140)[6]
    drawn = people.draw(seed)
    assert round(drawn["beta"], 2) == 1.07 and drawn["home_radius"] == 1
    log = simulate_in_memory(config, "sim-n13-s0140-006", "ef", seed, "null", people)
    assert log.events[-1]["type"] == "end"
    assert log.header["teacher"]["parameters"]["give_up_after"] == drawn["give_up_after"]
    assert 0 < _longest_invalid_run(log) <= 40


def test_a_model_teacher_starts_afresh_after_give_up_after_invalid_demonstrations_in_a_row(config):
    from lfdtui.sim.models import IroningTeacher

    engine = StudyEngine(config, "ef", 0, config.load_map().text, config.load_practice_map().text)
    world, budgets = engine.world, engine.budgets
    teacher = IroningTeacher(np.random.default_rng(3), {"give_up_after": 3, "explore": 0.0})
    first = teacher.choose_start(engine, world, budgets)
    homes = [teacher.home]
    for _ in range(8):  # every demonstration invalid
        teacher.choose_start(engine, world, budgets)
        homes.append(teacher.home)
    assert homes[:3] == [first] * 3  # three starts near the first, all failed
    assert homes[3] != first  # the fourth start is anywhere: a new home
    assert homes[4:6] == [homes[3]] * 2 and homes[6] != homes[3]  # and again
    engine.valid_demos.append(None)  # a valid demonstration ends the run of failures
    teacher.choose_start(engine, world, budgets)
    assert teacher._failures == 0


def test_a_session_that_never_ends_is_a_clear_error_naming_it():
    from lfdtui.errors import SimulationError
    from lfdtui.sim.memory import MemorySession
    from lfdtui.sim.teachers import SimulatedClock, drive_session, make_teacher

    config = study_from_text("")
    engine = StudyEngine(config, "ef", 9, config.load_map().text, config.load_practice_map().text)
    header = {"type": "header", "participant": "P09"}
    session = MemorySession(engine, header, SimulatedClock())
    with pytest.raises(
        SimulationError, match=r"P09 \(seed 9, teacher basic\) did not end in 30 events"
    ):
        drive_session(session, make_teacher("basic", 9), max_events=30)
