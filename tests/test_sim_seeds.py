"""Independent simulated participants: every run's session seeds are spawned from its seed,
so runs of different seeds share no participant; `simulate --explainer` is logged."""

from __future__ import annotations

from typer.testing import CliRunner

from helpers import SMALL_STUDY
from lfdtui.analysis.power import participant_seeds
from lfdtui.cli.main import app
from lfdtui.sim.batch import plan_sessions, session_seeds
from lfdtui.store.log_reader import read_log
from lfdtui.store.session import replay

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def test_different_seeds_give_disjoint_participants():
    runs = {seed: set(session_seeds(seed, 26)) for seed in range(1, 6)}
    assert all(len(seeds) == 26 for seeds in runs.values())
    for a in runs:
        for b in runs:
            if a < b:
                assert not runs[a] & runs[b], (a, b)


def test_a_run_is_reproducible_and_a_longer_run_begins_with_the_shorter():
    assert session_seeds(7, 10) == session_seeds(7, 10)
    assert session_seeds(7, 26)[:10] == session_seeds(7, 10)
    assert all(0 <= s < 2**63 for s in session_seeds(7, 26))


def test_the_power_path_spawns_its_seeds_the_same_way():
    assert participant_seeds(1, 13, 4) == session_seeds([1, 13, 4], 26)
    assert not set(participant_seeds(1, 13, 4)) & set(participant_seeds(1, 13, 5))


def test_planned_sessions_use_the_spawned_seeds(tmp_path):
    plan = plan_sessions(tmp_path, 4, "auto", 3)
    assert [s.participant for s in plan] == [f"sim-3-{i:03d}" for i in range(4)]
    assert [s.seed for s in plan] == session_seeds(3, 4)
    assert 3 + 1 not in [s.seed for s in plan]  # no longer seed + i


def test_simulate_logs_the_explainer_and_a_rerun_with_another_seed_adds_new_people(tmp_path):
    study = tmp_path / "small.toml"
    study.write_text(SMALL_STUDY, encoding="utf-8")
    out = tmp_path / "pilot"
    first = invoke(
        "simulate",
        "-n",
        2,
        "--seed",
        1,
        "--teacher",
        "adaptive",
        "--explainer",
        "sham",
        "--study",
        study,
        "--out",
        out,
    )
    assert first.exit_code == 0, first.output
    assert "(adaptive, sham explainer)" in first.stdout.strip().splitlines()[-1]
    again = invoke("simulate", "-n", 2, "--seed", 1, "--study", study, "--out", out)
    assert again.exit_code == 2 and "already has a session" in again.output
    second = invoke("simulate", "-n", 2, "--seed", 2, "--study", study, "--out", out)
    assert second.exit_code == 0, second.output
    logs = sorted(out.glob("*.jsonl"))
    headers = [read_log(p).header for p in logs]
    assert [h["explainer"] for h in headers] == ["sham", "sham", "adaptive", "adaptive"]
    assert len({h["seed"] for h in headers}) == 4
    assert [h["seed"] for h in headers] == session_seeds(1, 2) + session_seeds(2, 2)
    assert all(replay(p).differences == [] for p in logs)  # the sham replays as logged


def test_an_unknown_explainer_is_a_one_line_error(tmp_path):
    result = invoke("simulate", "-n", 1, "--explainer", "placebo", "--out", tmp_path)
    assert result.exit_code == 2
    assert "unknown explainer 'placebo'" in result.stderr and "Traceback" not in result.output
