"""The paper's design: minimum sets, the three performance definitions, the named budget
rules with their exact chances, and schema-1 logs read with schema-1 defaults."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from lfdtui.cli.main import app
from lfdtui.explain import summarise_rollouts
from lfdtui.sim.teachers import run_simulated_session
from lfdtui.store.log_check import check_log
from lfdtui.store.log_reader import read_log
from lfdtui.store.session import replay
from lfdtui.study.budget import BudgetTable, chance_within
from lfdtui.study.config import BudgetRule, default_study, default_study_path, load_study
from lfdtui.study.config_check import StudyError
from lfdtui.study.performance import policy_performances, rates, success_masks
from lfdtui.world import ACTIONS, GridWorld, load_map, parse_map

runner = CliRunner()
SCHEMA1 = Path(__file__).parent / "data" / "schema1"
SCHEMA2 = Path(__file__).parent / "data" / "schema2"
CORRIDOR = "P....N\n"
"""One row: P at column 0, N at column 5; starts 1-4 with d_P = 1..4 and d_N = 4..1."""
LEFT, RIGHT, UP = (ACTIONS.index(a) for a in ("left", "right", "up"))


def study(tmp_path: Path, protocol: str, map_text: str = "P......\n", extra: str = "") -> Path:
    (tmp_path / "tiny.txt").write_text(map_text, encoding="utf-8")
    path = tmp_path / "s.toml"
    path.write_text(
        f'[world]\nmap = "tiny.txt"\n[demonstrations]\nper_set = 1\n'
        f"[protocol]\n{protocol}\n{extra}",
        encoding="utf-8",
    )
    return path


def learned(path: Path) -> list[dict]:
    return [e for e in read_log(path).events if e["type"] == "learned"]


# ------------------------------------------------------------------------- min_sets
def test_default_study_goes_on_to_set_4_after_100_percent_in_set_1(tmp_path):
    config = load_study(study(tmp_path, "max_sets = 10"))
    assert config.min_sets == 4
    path = run_simulated_session(config, tmp_path / "sessions", "M01", "ef", seed=4)
    records = learned(path)
    assert records[0]["performance"] == 1.0 and records[0]["threshold_reached"]
    assert [r["task_ended"] for r in records] == [False, False, False, True]
    events = read_log(path).events
    steps = [e["name"] for e in events if e["type"] == "step"]
    assert steps.count("after_task") == 1
    after = next(e for e in events if e["type"] == "after_task")
    assert after["set"] == 4 and after["choice"] == "finish"
    assert check_log(path).problems == [] and replay(path).differences == []


def test_the_choice_comes_exactly_at_min_sets(tmp_path):
    config = load_study(study(tmp_path, "max_sets = 5\nmin_sets = 3"))
    path = run_simulated_session(config, tmp_path / "sessions", "M02", "nf", seed=4)
    assert [r["task_ended"] for r in learned(path)] == [False, False, True]


def test_continue_after_max_offers_the_choice_at_max_sets(tmp_path):
    config = load_study(
        study(
            tmp_path,
            "max_sets = 2\nmin_sets = 2\nperformance_threshold = 1.0\n"
            "allow_continue_after_max = true",
        )
    )
    path = run_simulated_session(config, tmp_path / "sessions", "M03", "ef", seed=4)
    records = learned(path)
    assert [r["threshold_reached"] for r in records] == [False, False]
    assert [
        (e["choice"], e["set"]) for e in read_log(path).events if e["type"] == "after_task"
    ] == [("finish", 2)]


@pytest.mark.parametrize(
    "protocol, key",
    [
        ("min_sets = 1", "protocol.min_sets"),
        ("max_sets = 3", "protocol.min_sets"),  # the default min_sets 4 > max_sets 3
        ('performance = "goal"', "protocol.performance"),
        ('prediction_cells = "paired"', "protocol.prediction_cells"),
        ("allow_continue_after_max = 1", "protocol.allow_continue_after_max"),
    ],
)
def test_bad_protocol_values_name_the_key(tmp_path, protocol, key):
    with pytest.raises(StudyError) as caught:
        load_study(study(tmp_path, protocol))
    assert key in str(caught.value.where)


# ------------------------------------------------------------------ performance
@pytest.fixture()
def corridor() -> tuple[GridWorld, BudgetTable]:
    world = GridWorld(parse_map(CORRIDOR), slip=0.2)
    rule = BudgetRule(
        preferred_reach=2, slack=1.5, extra=1, rule="preferred_distance", min_chance=0.5
    )
    return world, BudgetTable(world, rule)


def corridor_policy(*actions: int) -> np.ndarray:
    return np.array([UP, *actions, UP])  # the goals' entries are not used


def test_three_definitions_on_a_hand_made_policy(corridor):
    world, budgets = corridor
    # start 1 goes left to P; starts 2, 3, 4 go right to N. The rule targets P from 1, 2
    # (near: d_P <= 2) and N from 3, 4.
    policy = corridor_policy(LEFT, RIGHT, RIGHT, RIGHT)
    assert policy_performances(world, policy, {0}, budgets) == {
        "t_u": 0.25,
        "any_goal": 1.0,
        "rule_target": 0.75,
    }
    assert policy_performances(world, policy, {0, 5}, budgets)["t_u"] == 1.0
    # start 2 bumps the wall above it: no goal from there
    stuck = corridor_policy(LEFT, UP, RIGHT, RIGHT)
    assert policy_performances(world, stuck, {0, 5}, budgets) == {
        "t_u": 0.75,
        "any_goal": 0.75,
        "rule_target": 0.75,
    }
    masks = success_masks(summarise_rollouts(world, stuck, frozenset({5})), budgets)
    assert [m.tolist() for m in masks.values()] == [
        [False, False, True, True],
        [True, False, True, True],
        [True, False, True, True],
    ]
    assert rates({k: v[:0] for k, v in masks.items()}) == {
        "t_u": 0.0,
        "any_goal": 0.0,
        "rule_target": 0.0,
    }


@pytest.mark.parametrize("definition", ["t_u", "any_goal", "rule_target"])
def test_learned_records_carry_all_three_and_the_configured_one_drives(tmp_path, definition):
    config = load_study(
        study(
            tmp_path,
            f'max_sets = 2\nmin_sets = 2\nperformance = "{definition}"',
            map_text="P....N\n.#.#..\n",
        )
    )
    path = run_simulated_session(config, tmp_path / "sessions", "D01", "ef", seed=2)
    world = GridWorld(config.load_map(), config.slip)
    budgets = BudgetTable(world, config.budget)
    for record in learned(path):
        policy = np.zeros(world.n_states, dtype=np.int64)
        for s in world.start_states:
            r, c = world.map.cell(int(s))
            policy[s] = ACTIONS.index(record["policy"][r][c])
        terminals = {world.map.state(tuple(c)) for c in record["terminals"]}
        assert record["performances"] == policy_performances(world, policy, terminals, budgets)
        assert record["performance_definition"] == definition
        assert record["performance"] == record["performances"][definition]
        assert record["threshold_reached"] == (record["performance"] > 0.95)


# ------------------------------------------------------------------- budget rules
def test_preferred_distance_rule_on_the_corridor(corridor):
    world, table = corridor
    starts = [1, 2, 3, 4]
    # near (d_P <= 2): ceil(1.5 d_P) + 1 = 3, 4 moves to P; far: d_P - 1 = 2, 3 moves to N
    assert table.moves[starts].tolist() == [3, 4, 2, 3]
    assert table.targets_preferred[starts].tolist() == [True, True, False, False]
    # in one row a slip bumps the border: each move succeeds with 0.8, independently
    expected = [1 - 0.2**3, 1 - 0.2**4 - 4 * 0.8 * 0.2**3, 0.8**2, 1 - 0.2**3]
    assert table.chance[starts] == pytest.approx(expected, abs=1e-12)
    assert table.below_floor().tolist() == []
    assert BudgetTable(
        world, dataclasses.replace(table.rule, min_chance=0.65)
    ).below_floor().tolist() == [3]


def test_target_distance_caps_only_where_the_cap_keeps_min_chance():
    world = GridWorld(parse_map(CORRIDOR), slip=0.2)
    rule = BudgetRule(preferred_reach=2, slack=1.5, extra=1, rule="target_distance", min_chance=0.5)
    # start 3: ceil(1.5 * 2) + 1 = 4 moves would include P (3 away): capped at 2 (chance 0.64)
    table = BudgetTable(world, rule)
    assert table.moves[[1, 2, 3, 4]].tolist() == [3, 4, 2, 3]
    assert table.targets_preferred[[1, 2, 3, 4]].tolist() == [True, True, False, False]
    # with min_chance 0.7 the cap would leave 0.64: start 3 is treated as near instead
    strict = BudgetTable(world, dataclasses.replace(rule, min_chance=0.7))
    assert (int(strict.moves[3]), bool(strict.targets_preferred[3])) == (6, True)
    assert strict.chance[3] == pytest.approx(
        1 - sum(math.comb(6, k) * 0.8**k * 0.2 ** (6 - k) for k in range(3)), abs=1e-12
    )


def test_schema1_rule_on_the_default_map_has_the_practically_impossible_starts():
    world = GridWorld(load_map("default"), slip=0.2)
    legacy = BudgetTable(world, BudgetRule(preferred_reach=7, slack=1.5, extra=2))
    chance = {cell: legacy.chance[world.map.state(cell)] for cell in ((0, 12), (1, 12), (2, 12))}
    assert [round(c, 3) for c in chance.values()] == [0.413, 0.141, 0.012]
    assert int(legacy.moves[world.map.state((2, 12))]) == 20


@pytest.mark.parametrize("rule, reach", [("preferred_distance", 23), ("target_distance", 7)])
def test_shipped_rules_give_every_default_start_half_a_chance(rule, reach):
    world = GridWorld(load_map("default"), slip=0.2)
    table = BudgetTable(
        world, dataclasses.replace(default_study().budget, rule=rule, preferred_reach=reach)
    )
    assert table.chance[world.start_states].min() > 0.70 and table.below_floor().size == 0


def test_chance_is_zero_when_the_other_goal_comes_first():
    world = GridWorld(parse_map("N.P\n"), slip=0.0)
    target = np.zeros(world.n_states, dtype=bool)
    target[world.map.preferred] = True
    assert chance_within(world, target, np.array([0, 1, 0]))[1] == 1.0
    assert chance_within(world, target, np.array([0, 0, 0]))[1] == 0.0


def test_study_budget_and_check_commands(tmp_path):
    result = runner.invoke(app, ["study", "budget"])
    assert result.exit_code == 0, result.output
    assert "budget rule preferred_distance (preferred_reach 23" in result.output
    assert (
        "32 target the preferred goal; lowest chance 70.8% at (0, 11); 0 below min_chance 50%"
        in result.output
    )
    result = runner.invoke(app, ["study", "check", str(default_study_path())])
    assert result.exit_code == 0, result.output
    assert (
        "budget rule preferred_distance (every start has at least 71%)"
        in result.output.splitlines()[-1]
    )
    first = tmp_path / "t.toml"
    first.write_text('[budget]\nrule = "target_distance"\npreferred_reach = 7\n', encoding="utf-8")
    result = runner.invoke(app, ["study", "budget", str(first)])
    assert "budget rule target_distance (preferred_reach 7" in result.output
    assert "lowest chance 70.8% at (0, 11); 0 below min_chance 50%" in result.output
    bad = tmp_path / "b.toml"
    bad.write_text('[budget]\nrule = "preferred_distance"\npreferred_reach = 7\n', encoding="utf-8")
    result = runner.invoke(app, ["study", "check", str(bad)])
    assert result.exit_code == 1
    assert "19 start(s) below min_chance 50%" in result.output and "(2, 12) 1.2%" in result.output


# ------------------------------------------------------------------ older schemas' logs
def checked_old_logs(folder: Path, schema: int) -> list:
    """The two shipped logs of `schema` in `folder`, each checked clean and replayed without a
    difference; their parsed logs."""
    paths = sorted(folder.glob("*.jsonl"))
    assert len(paths) == 2
    logs = [read_log(path) for path in paths]
    for path, log in zip(paths, logs, strict=True):
        assert log.header["schema"] == schema and check_log(path).problems == []
        assert replay(path).differences == []
    return logs


def analysed_copy(folder: Path, tmp_path: Path) -> str:
    """`lfdtui analyze` of a copy of `folder` (exit 0); its report's text."""
    shutil.copytree(folder, tmp_path / "in")
    result = runner.invoke(app, ["analyze", str(tmp_path / "in"), "--out", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    return (tmp_path / "out" / "report.md").read_text(encoding="utf-8")


def test_schema1_logs_check_replay_and_analyse(tmp_path):
    for log in checked_old_logs(SCHEMA1, 1):
        assert all("performances" not in e for e in log.events if e["type"] == "learned")
    assert "* analysed: **2** participants (EF 1, NF 1)" in analysed_copy(SCHEMA1, tmp_path)


def test_schema2_logs_check_replay_and_analyse_as_fitted(tmp_path):
    # written by lfdtui before schema 3: plain L-BFGS, NumPy kernel, neither logged
    for log in checked_old_logs(SCHEMA2, 2):
        settings = [e["learner_settings"] for e in log.events if e["type"] == "learned"]
        assert settings and all("kernel" not in s and "precondition" not in s for s in settings)
    first = sorted(SCHEMA2.glob("*.jsonl"))[0]
    result = runner.invoke(app, ["replay", str(first), "--headless", "--verify"])
    assert result.exit_code == 0 and "verified" in result.output, result.output
    assert "* analysed: **2** participants (EF 1, NF 1)" in analysed_copy(SCHEMA2, tmp_path)


def test_schema1_header_reads_with_schema1_defaults():
    header = json.loads((sorted(SCHEMA1.glob("*.jsonl"))[0]).read_text().splitlines()[0])
    from lfdtui.study.config import StudyConfig

    config = StudyConfig.from_dict(header["study"])
    assert (
        config.min_sets,
        config.allow_continue_after_max,
        config.performance,
        config.prediction_cells,
    ) == (1, False, "t_u", "independent")
    assert (config.budget.rule, config.budget.min_chance) == ("target_distance", 0.0)


@pytest.mark.parametrize("folder", [SCHEMA1, SCHEMA2])
def test_old_headers_read_with_the_lines_and_the_end_they_ran_with(folder):
    # written before the display options and before continuing after max_sets was the default
    from lfdtui.study.config import StudyConfig

    for path in sorted(folder.glob("*.jsonl")):
        study = json.loads(path.read_text().splitlines()[0])["study"]
        assert "show_target_hint" not in study and "show_chance" not in study
        config = StudyConfig.from_dict(study)
        assert (config.show_target_hint, config.show_chance) == (True, True)
        assert config.allow_continue_after_max is False


# ------------------------------------------------------------------ prediction cells
def prediction_cells(path: Path) -> dict[tuple[str, str], list]:
    out: dict[tuple[str, str], list] = {}
    for e in read_log(path).events:
        if e["type"] in ("predict_action", "predict_goal"):
            out.setdefault((e["type"][8:], e["phase"]), []).append(
                (tuple(e["cell"]), e["correct_answer"])
            )
    return out


@pytest.mark.parametrize("mode", ["independent", "same", "stratified"])
def test_prediction_cell_modes(tmp_path, mode):
    config = load_study(
        study(
            tmp_path,
            f'max_sets = 2\nmin_sets = 2\nprediction_cells = "{mode}"',
            map_text="P....N\n.#.#..\n",
        )
    )
    path = run_simulated_session(config, tmp_path / "sessions", "C01", "nf", seed=5)
    cells = prediction_cells(path)
    same = [
        [c for c, _ in cells[(k, "initial")]] == [c for c, _ in cells[(k, "final")]]
        for k in ("action", "goal")
    ]
    assert same == ([True, True] if mode == "same" else [False, False])
    if mode == "stratified":
        world = GridWorld(config.load_map(), config.slip)
        for phase in ("initial", "final"):
            answers = {a for _, a in cells[("goal", phase)]}
            record = learned(path)[0 if phase == "initial" else -1]
            present = {kind for row in record["outcome"] for kind in row if kind}
            assert answers == present and len(cells[("goal", phase)]) == 5
        assert len(world.start_states) == 8
    assert replay(path).differences == []
