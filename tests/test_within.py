"""Within-participant designs: the study file's [design], the blocks of one participant as
logs of their own, the between-blocks screen, and the paired analysis and power."""

from __future__ import annotations

import csv
import itertools
import subprocess
import sys

import pytest
import scipy.stats

from helpers import SMALL_STUDY
from lfdtui.errors import LfdError
from lfdtui.store.blocks import block_state, state_problem
from lfdtui.store.integrity import verify_log
from lfdtui.store.ledger import Ledger
from lfdtui.store.log_reader import find_sessions, read_log
from lfdtui.store.session import Session, replay
from lfdtui.study.config import load_study, study_from_text
from lfdtui.study.design import BlockRecord, block_of, williams_square

WITHIN_TABLE = """
[design]
kind = "within"
blocks = [{condition = "ef", map = "default"}, {condition = "nf", map = "default180"}]
order = "all"
"""
WITHIN_STUDY = SMALL_STUDY + WITHIN_TABLE


def lfdtui(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "lfdtui", *args],
        capture_output=True,
        text=True,
        timeout=600,
        stdin=subprocess.DEVNULL,
    )


@pytest.fixture(scope="module")
def within_config():
    return study_from_text(WITHIN_STUDY)


# ------------------------------------------------------------------ the study file


@pytest.mark.parametrize(
    "table, key, words",
    [
        ('kind = "mixed"', "design.kind", "not one of the allowed values"),
        (
            'kind = "within"\nblocks = [{condition = "ef", map = "default"}]\norder = "all"',
            "design.blocks",
            "needs 2 to 6 blocks, got 1",
        ),
        (
            'kind = "within"\nblocks = [{condition = "ef", map = "default"}, '
            '{condition = "ef", map = "default180"}]\norder = "all"',
            "design.blocks[1].condition",
            "condition 'ef' is in two blocks",
        ),
        (
            'kind = "within"\nblocks = [{condition = "ef", map = "default"}, '
            '{condition = "nf", map = "default"}]\norder = "all"',
            "design.blocks[1].map",
            "map 'default' is in two blocks",
        ),
        (
            'kind = "within"\nblocks = [{condition = "ef", map = "default"}, '
            '{condition = "xf", map = "default180"}]\norder = "all"',
            "design.blocks[1].condition",
            "'xf' is not a condition of this study",
        ),
        (
            'kind = "within"\nblocks = [{condition = "ef", map = "default"}, '
            '{condition = "nf", map = "default180", colour = 1}]\norder = "all"',
            "design.blocks[1].colour",
            "unknown key",
        ),
        (
            'kind = "within"\nblocks = [{condition = "ef", map = "default"}, '
            '{condition = "nf", map = "default180"}]\norder = "random"',
            "design.order",
            "not one of the allowed values",
        ),
    ],
)
def test_a_bad_design_names_its_key(table, key, words):
    with pytest.raises(LfdError) as caught:
        study_from_text(SMALL_STUDY + "[design]\n" + table + "\n")
    text = str(caught.value) + " " + str(getattr(caught.value, "where", ""))
    assert key in text and words in text


def test_permuted_blocks_must_hold_every_order_equally_often():
    from lfdtui.study.design import Block, WithinDesign, check_block_size

    three = WithinDesign(tuple(Block(c, m) for c, m in zip("abc", ("m1", "m2", "m3"), strict=True)))

    def fail(key, message, hint):
        return LfdError(f"{key}: {message}", hint=hint)

    check_block_size(three, "permuted_blocks", 12, fail)
    with pytest.raises(
        LfdError, match="study.block_size: 8 is not a multiple of the design's 6 block orders"
    ):
        check_block_size(three, "permuted_blocks", 8, fail)
    check_block_size(three, "alternation", 8, fail)  # alternation has no blocks


@pytest.mark.parametrize("k", [2, 3, 4, 5, 6])
def test_a_williams_square_balances_positions_and_carry_over(k):
    rows = williams_square(k)
    assert len(rows) == (k if k % 2 == 0 else 2 * k)
    for row in rows:
        assert sorted(row) == list(range(k))
    per_position = {(pos, t) for row in rows for pos, t in enumerate(row)}
    assert len(per_position) == k * k  # every treatment in every position
    counts = [
        sum(row[i] == a and row[i + 1] == b for row in rows for i in range(k - 1))
        for a, b in itertools.permutations(range(k), 2)
    ]
    assert len(set(counts)) == 1 and counts[0] >= 1  # each ordered pair adjacent alike


def test_the_example_study_checks_and_shows_its_blocks():
    config = load_study("within-ef-nf")
    assert [(b.condition, b.map) for b in config.design.blocks] == [
        ("ef", "default"),
        ("nf", "default180"),
    ]
    assert config.design.orders == ((0, 1), (1, 0))
    result = lfdtui("study", "check", "within-ef-nf")
    assert result.returncode == 0, result.stdout + result.stderr


def test_default180_is_the_default_map_turned_half_a_turn():
    from lfdtui.world.grid import load_map

    default, turned = load_map("default").text.splitlines(), load_map("default180").text
    assert turned.splitlines() == [line[::-1] for line in reversed(default)]


# ------------------------------------------------------------------ the blocks of one participant


def run_participant(config, folder, participant, seed):
    from lfdtui.sim.teachers import run_simulated_participant

    return run_simulated_participant(config, folder, participant, seed, "adaptive")


def test_each_block_is_a_log_of_its_own_in_a_balanced_order(within_config, tmp_path):
    orders = []
    for i in range(4):
        paths = run_participant(within_config, tmp_path, f"W{i}", 40 + i)
        assert [p.name.split("_")[2] for p in paths] == ["b1", "b2"]
        logs = [read_log(p) for p in paths]
        records = [block_of(log.header) for log in logs]
        assert [r.index for r in records] == [1, 2] and {r.count for r in records} == {2}
        assert records[0].order == records[1].order
        assert [log.header["condition"] for log in logs] == list(records[0].order)
        maps = {"ef": "default", "nf": "default180"}
        assert [log.header["study"]["map"] for log in logs] == [maps[c] for c in records[0].order]
        assert logs[0].header["map_sha256"] != logs[1].header["map_sha256"]
        assert [log.events[-1]["how"] for log in logs] == ["completed", "completed"]
        orders.append(records[0].order)
        for path in paths:
            assert verify_log(path).problems == []
            assert replay(path).differences == []
    assert sorted(orders) == [("ef", "nf")] * 2 + [("nf", "ef")] * 2  # permuted blocks of 2
    assert len(Ledger(tmp_path).records()) == 8


def test_block_two_needs_block_one_completed_and_a_block_is_not_run_twice(within_config, tmp_path):
    with pytest.raises(LfdError, match="has not completed block 1"):
        Session.start(within_config, tmp_path, "P01", "auto", seed=1, block=2)
    with pytest.raises(LfdError, match="condition auto"):
        Session.start(within_config, tmp_path, "P01", "ef", seed=1)
    first = Session.start(within_config, tmp_path, "P01", "auto", seed=1)
    first.close()
    state = block_state(tmp_path, "P01", within_config)
    assert (state.latest, state.how, state.resumable, state.next_block) == (1, None, True, None)
    assert "is in block 1 of 2; continue it with" in state_problem(state, "P01", "RESUME")
    with pytest.raises(LfdError, match="has not completed block 1"):
        Session.start(within_config, tmp_path, "P01", "auto", seed=1, block=2)
    with pytest.raises(LfdError, match="already has a session"):
        Session.start(within_config, tmp_path, "P01", "auto", seed=1, block=1)


def test_a_within_study_of_its_own_conditions_runs_both_blocks(tmp_path):
    """The ledger of a within study whose arms are its own records them, so it reads back
    what it wrote, and a folder balancing other conditions is refused before anything is
    written."""
    arms = (
        '[conditions.shown]\nlabel = "Shown"\nexplainer = "adaptive"\nexplain = "every_set"\n'
        '[conditions.hidden]\nlabel = "Hidden"\nexplainer = "none"\nexplain = "never"\n'
    )
    design = (
        '[design]\nkind = "within"\norder = "all"\nblocks = [{condition = "shown", '
        'map = "default"}, {condition = "hidden", map = "default180"}]\n'
    )
    study = SMALL_STUDY.replace("[study]\n", "[study]\nblock_size = 2\n")
    config = study_from_text(study + arms + design)
    paths = run_participant(config, tmp_path / "own", "K1", 3)
    logs = [read_log(p) for p in paths]
    assert sorted(log.header["condition"] for log in logs) == ["hidden", "shown"]
    assert [r["block"] for r in Ledger(tmp_path / "own").records()] == [1, 2]
    for path in paths:
        assert verify_log(path).problems == []
    Session.start(load_study(None), tmp_path / "efnf", "E1", "ef", seed=1).close()
    with pytest.raises(LfdError, match="balances the conditions"):
        Session.start(config, tmp_path / "efnf", "K2", "auto", seed=1)
    assert len(Ledger(tmp_path / "efnf").records()) == 1


def test_an_order_the_design_does_not_have_is_a_clear_error(within_config, tmp_path):
    import json

    ledger = Ledger(tmp_path)
    ledger.assign_block("P05", within_config.design, 1, log_name="P05_b1.jsonl")
    data = json.loads(ledger.path.read_text(encoding="utf-8"))
    data["records"][0]["order"] = 7  # an unkeyed folder, edited by hand
    ledger.path.write_text(json.dumps(data), encoding="utf-8")
    with pytest.raises(LfdError, match="order 7 is not one of the design's 2 orders"):
        Ledger(tmp_path).assign_block("P05", within_config.design, 2, log_name="P05_b2.jsonl")


def test_a_later_block_refuses_a_study_edited_since_the_first(within_config, tmp_path):
    """The order read back at block 2 means what it meant at block 1 only under the same
    study: an edited [design] (here its blocks swapped) would give the participant the same
    condition twice, so block 2 is refused."""
    import numpy as np

    from lfdtui.sim.teachers import BasicTeacher, drive_session

    first = Session.start(within_config, tmp_path, "P06", "auto", seed=1)
    drive_session(first, BasicTeacher(np.random.default_rng(1)))
    first.close()
    swapped = study_from_text(
        WITHIN_STUDY.replace(
            '{condition = "ef", map = "default"}, {condition = "nf", map = "default180"}',
            '{condition = "nf", map = "default180"}, {condition = "ef", map = "default"}',
        )
    )
    assert swapped.sha256 != within_config.sha256
    with pytest.raises(LfdError, match="block 1 ran another version of the study"):
        Session.start(swapped, tmp_path, "P06", "auto", seed=2, block=2)
    second = Session.start(within_config, tmp_path, "P06", "auto", seed=2, block=2)
    assert second.header["condition"] != first.header["condition"]
    second.close()


def test_a_finished_participant_is_told_their_part_is_over(within_config, tmp_path):
    run_participant(within_config, tmp_path, "P02", 5)
    state = block_state(tmp_path, "P02", within_config)
    assert (state.latest, state.how, state.finished) == (2, "completed", True)
    assert state_problem(state, "P02", "R") == (
        "participant P02 already took part (block 2 of 2 completed); give this participant a new id"
    )


def test_a_between_log_has_no_block_record():
    assert block_of({"participant": "P1"}) is None
    assert BlockRecord.of({"index": 2, "count": 2, "order": ["nf", "ef"]}).condition == "ef"
    assert BlockRecord.of({"index": True, "count": 2, "order": []}) is None


# ------------------------------------------------------------------ analysis and power


@pytest.fixture(scope="module")
def within_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("within")
    config = load_study("within-ef-nf")
    for i in range(8):
        run_participant(config, folder, f"W{i:02d}", 700 + i)
    return folder


def read_csv(path):
    with open(path, encoding="utf-8", newline="") as handle:
        return list(csv.DictReader(handle))


def test_analyze_pairs_the_blocks_as_scipy_wilcoxon_does(within_folder, tmp_path):
    out = tmp_path / "analysis"
    result = lfdtui("analyze", str(within_folder), "--out", str(out), "--no-figures")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "within participants: 8 paired (ef vs nf)" in result.stdout
    people = read_csv(out / "tables" / "participants.csv")
    assert len(people) == 16 and {p["block"] for p in people} == {"1", "2"}
    omnibus = {row["metric"]: row for row in read_csv(out / "tables" / "design_omnibus.csv")}
    order = {row["metric"]: row for row in read_csv(out / "tables" / "design_order.csv")}
    for metric in ("n_demonstrations", "final_performance_t_u", "q1", "goal_final_accuracy"):
        by_id = {}
        for p in people:
            by_id.setdefault(p["participant"], {})[p["condition"]] = float(p[metric])
        diffs = [v["ef"] - v["nf"] for v in by_id.values()]
        row = omnibus[metric]
        assert row["test"] == "wilcoxon" and row["n"] == "8"
        if all(d == 0 for d in diffs):
            assert row["p"] == ""
            continue
        expected = scipy.stats.wilcoxon(
            [v["ef"] for v in by_id.values()], [v["nf"] for v in by_id.values()]
        ).pvalue
        assert float(row["p"]) == pytest.approx(expected, rel=1e-9), metric
        firsts = {p["participant"]: p["block_order"].split(">")[0] for p in people}
        groups = [
            [by_id[pid]["ef"] - by_id[pid]["nf"] for pid in by_id if firsts[pid] == c]
            for c in ("ef", "nf")
        ]
        assert order[metric]["n_groups"] == f"{len(groups[0])} | {len(groups[1])}"
        mw = scipy.stats.mannwhitneyu(groups[0], groups[1])
        if order[metric]["p"]:
            assert float(order[metric]["p"]) == pytest.approx(mw.pvalue, rel=1e-9)
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "## Within participants: paired tests" in report
    dictionary = read_csv(out / "tables" / "data_dictionary.csv")
    assert {"block", "block_order"} <= {
        r["column"] for r in dictionary if r["table"] == "participants"
    }


def test_analyze_of_a_within_study_of_its_own_arms_pairs_them_in_study_order(tmp_path):
    """Its design tables are the paired ones (not between-arm tests of the blocks as if they
    were independent, under the same file names), over the study's arms in its order."""
    arms = (
        '[conditions.shown]\nlabel = "Shown"\nexplainer = "adaptive"\nexplain = "every_set"\n'
        '[conditions.hidden]\nlabel = "Hidden"\nexplainer = "none"\nexplain = "never"\n'
    )
    design = (
        '[design]\nkind = "within"\norder = "all"\nblocks = [{condition = "shown", '
        'map = "default"}, {condition = "hidden", map = "default180"}]\n'
    )
    study = SMALL_STUDY.replace("[study]\n", "[study]\nblock_size = 2\n")
    config = study_from_text(study + arms + design)
    for i in range(4):
        run_participant(config, tmp_path / "logs", f"K{i}", 60 + i)
    out = tmp_path / "analysis"
    result = lfdtui("analyze", str(tmp_path / "logs"), "--out", str(out), "--no-figures")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "within participants: 4 paired (shown vs hidden)" in result.stdout
    pairwise = read_csv(out / "tables" / "design_pairwise.csv")
    assert pairwise and {(r["arm_a"], r["arm_b"]) for r in pairwise} == {("shown", "hidden")}
    assert "W" in pairwise[0] and "U_a" not in pairwise[0]  # paired, not between arms
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "Kruskal-Wallis" not in report and "## Within participants: paired tests" in report


def test_a_participant_without_every_block_is_left_out_of_the_pairs(within_folder, tmp_path):
    from lfdtui.analysis.metrics import metric_specs
    from lfdtui.analysis.within import within_study

    rows = [
        {"participant": f"P{i}", "condition": c, "block": b, "n_demonstrations": v}
        for i, (c, b, v) in enumerate([("ef", 1, 3), ("nf", 2, 5)] * 1)
    ]
    rows = [{**r, "participant": "P0"} for r in rows]
    rows += [{"participant": "P1", "condition": "nf", "block": 1, "n_demonstrations": 4}]
    rows += [
        {"participant": f"Q{i}", "condition": c, "block": b, "n_demonstrations": v}
        for i in range(5)
        for c, b, v in (("ef", 1, 10 + i), ("nf", 2, 13 + 2 * i))
    ]
    specs = [s for s in metric_specs() if s.column == "n_demonstrations"]
    paired = within_study(rows, specs)
    assert paired.participants == ["P0", "Q0", "Q1", "Q2", "Q3", "Q4"]
    assert "1 participant(s) without every block analysed are left out" in paired.notes[0]
    [row] = paired.stats.omnibus
    expected = scipy.stats.wilcoxon([3, 10, 11, 12, 13, 14], [5, 13, 15, 17, 19, 21]).pvalue
    assert row["p"] == pytest.approx(expected, rel=1e-12)


def test_power_of_a_within_study_simulates_every_block(tmp_path):
    from lfdtui.analysis.power import PAIRED, StudyTask, run_study, within_plan
    from lfdtui.sim.population import load_population

    config = load_study("within-ef-nf")
    task = StudyTask(config, load_population(None), "adaptive", 4, 0, 1)
    assert [order for _, order, _ in within_plan(task)] == [0, 1, 0, 1]
    result = run_study(task)
    people = result["participants"]
    assert len(people) == 8 and sorted((p["participant"], p["block"]) for p in people) == [
        (f"sim-n4-s0000-{j:03d}", b) for j in range(4) for b in (1, 2)
    ]
    assert {t["test"] for t in result["tests"]} == {PAIRED}
    by_id = {}
    for p in people:
        by_id.setdefault(p["participant"], {})[p["condition"]] = p["n_demonstrations"]
    [test] = [t for t in result["tests"] if t["metric"] == "n_demonstrations"]
    diffs = [v["ef"] - v["nf"] for v in by_id.values()]
    if any(diffs):
        assert test["p"] == pytest.approx(
            scipy.stats.wilcoxon(
                [v["ef"] for v in by_id.values()], [v["nf"] for v in by_id.values()]
            ).pvalue
        )


def test_lfdtui_power_reports_a_within_study(tmp_path):
    out = tmp_path / "power"
    result = lfdtui(
        "power",
        "--study",
        "within-ef-nf",
        "--n",
        "4,6",
        "--studies",
        "2",
        "--teacher",
        "adaptive",
        "--jobs",
        "1",
        "--out",
        str(out),
    )
    assert result.returncode == 0, result.stdout + result.stderr
    rows = read_csv(out / "power.csv")
    assert {r["test"] for r in rows} == {"wilcoxon_paired"}
    assert {(r["n_per_group"], r["studies"]) for r in rows} == {("4", "2"), ("6", "2")}
    summary = (out / "power.md").read_text(encoding="utf-8")
    assert "smallest n" in summary and "n is the number of participants, each doing" in summary


# ------------------------------------------------------------------ the between-blocks screen


async def test_the_between_blocks_screen_starts_block_two_in_the_same_run(within_config, tmp_path):
    from lfdtui.study.vocab import StepName
    from lfdtui.tui.app import LfdApp
    from lfdtui.tui.pilot import prepare_session, press_key, settle
    from test_tui_screens import screen_text

    session = prepare_session(within_config, tmp_path, "S1", "auto", 3, StepName.DEBRIEF, block=1)
    app = LfdApp(session, sessions_dir=tmp_path)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot, app)
        await press_key(pilot, app, "enter")  # the debrief read
        assert session.step.name == StepName.ENDED
        text = screen_text(app)
        assert "Part 1 of 2 is complete" in text and "new map, with a new robot" in text
        assert "Part 1 done" in text and "begin part 2" in text
        assert "close the program" not in text
        await press_key(pilot, app, "enter")  # into block 2
        second = app.session
        assert second is not session and block_of(second.header).index == 2
        assert second.step.name == StepName.STATEMENT
        assert second.header["condition"] != session.header["condition"]
        assert "Explanatory statement" in screen_text(app)
        second.close()
    names = sorted(p.name.split("_")[2] for p in find_sessions(tmp_path, "S1"))
    assert names == ["b1", "b2"]
    assert read_log(session.path).events[-1]["how"] == "completed"


async def test_a_served_participant_is_told_no_command_when_block_two_cannot_start(
    within_config, tmp_path, monkeypatch
):
    import lfdtui.tui.app as app_module
    from lfdtui.study.vocab import StepName
    from lfdtui.tui.app import NEXT_PART_FAILED, LfdApp
    from lfdtui.tui.pilot import prepare_session, press_key, settle
    from test_tui_screens import screen_text

    def refuse(*args, **kwargs):
        raise LfdError("the ledger is corrupt", where=str(tmp_path), hint="lfdtui resume S2")

    monkeypatch.setattr(app_module, "start_next_block", refuse)
    session = prepare_session(within_config, tmp_path, "S2", "auto", 3, StepName.DEBRIEF, block=1)
    app = LfdApp(session, sessions_dir=tmp_path, remote=True)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot, app)
        await press_key(pilot, app, "enter")  # the debrief read: the between-blocks screen
        await press_key(pilot, app, "enter")  # block 2 refused
        text = " ".join(screen_text(app).split())
        assert NEXT_PART_FAILED in text
        assert "lfdtui" not in text and str(tmp_path) not in text


async def test_the_last_block_ends_as_a_session_does(within_config, tmp_path):
    from lfdtui.study.vocab import StepName
    from lfdtui.tui.app import LfdApp
    from lfdtui.tui.pilot import prepare_session, press_key, settle
    from test_tui_screens import screen_text

    prepare_session(within_config, tmp_path, "S2", "auto", 4, StepName.ENDED, block=1).close()
    session = prepare_session(within_config, tmp_path, "S2", "auto", 5, StepName.DEBRIEF, block=2)
    app = LfdApp(session, sessions_dir=tmp_path)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot, app)
        await press_key(pilot, app, "enter")
        text = screen_text(app)
        assert "The session is complete" in text and "close the program" in text
        assert "begin part" not in text
    session.close()


def test_a_participant_goes_on_to_block_two_in_a_real_terminal(tmp_path):
    """In tmux at 80 x 24: block 1 resumed at its debrief (`lfdtui resume`), finished, the
    between-blocks screen, Enter, block 2's statement; two logs."""
    import os

    from helpers import Tmux, need_program
    from lfdtui.study.vocab import StepName
    from lfdtui.tui.pilot import prepare_session

    sessions, study = tmp_path / "sessions", tmp_path / "study.toml"
    study.write_text(WITHIN_STUDY, encoding="utf-8")
    config = study_from_text(WITHIN_STUDY, source=str(study))
    prepare_session(config, sessions, "T01", "auto", 7, StepName.DEBRIEF, block=1).close()
    tmux = Tmux(need_program("tmux"), f"lfdtui-within-{os.getpid()}")
    command = f"{sys.executable} -m lfdtui resume T01 --pilot --sessions {sessions} --study {study}"
    tmux.start(command)
    try:
        tmux.wait_for("Thank you", timeout=60)
        tmux.keys("Enter")
        screen = tmux.wait_for("Part 1 of 2 is complete", timeout=60)
        assert "begin part 2" in screen
        tmux.keys("Enter")
        tmux.wait_for("Explanatory statement", timeout=60)
        tmux.wait_until(lambda _: len(find_sessions(sessions, "T01")) == 2, "block 2's log")
    finally:
        tmux("kill-server")
    first, second = (read_log(p) for p in find_sessions(sessions, "T01"))
    assert first.events[-1]["how"] == "completed"
    assert [block_of(log.header).index for log in (first, second)] == [1, 2]
    assert {first.header["condition"], second.header["condition"]} == {"ef", "nf"}


def test_monitor_shows_each_sessions_block(within_folder):
    from lfdtui.store.progress import folder_progress
    from lfdtui.tui.monitor import row_cells

    rows, problems = folder_progress(within_folder)
    assert problems == [] and len(rows) == 16
    assert sorted(r.block for r in rows) == ["1/2"] * 8 + ["2/2"] * 8
    row = next(r for r in rows if r.block == "2/2")
    assert row_cells(row)[1] == f"{row.condition} 2/2"


def test_the_integrity_check_knows_blocks(within_config, tmp_path):
    import copy

    from lfdtui.study.design import block_problems

    [first, second] = [
        read_log(p).header for p in run_participant(within_config, tmp_path, "I01", 9)
    ]
    assert block_problems(first) == [] == block_problems(second)
    swapped = {**copy.deepcopy(second), "condition": first["condition"]}
    assert block_problems(swapped) == [
        f"block: condition {first['condition']!r} is not block 2's in the order "
        f"{'>'.join(second['block']['order'])}"
    ]
    wrong_map = copy.deepcopy(second)
    wrong_map["study"]["map"] = first["study"]["map"]
    assert block_problems(wrong_map)[0].startswith(
        f"block: map {first['study']['map']!r} is not the map of the"
    )
    beyond = {**second, "block": {**second["block"], "index": 3}}
    assert block_problems(beyond)[0] == "block: 3/2 is not a block of the study's 2"
    odd = {**second, "block": {**second["block"], "order": ["ef", "ef"]}}
    assert "is not one of each of the study's conditions" in block_problems(odd)[0]
    assert block_problems({k: v for k, v in second.items() if k != "block"}) == [
        "block: missing (the study is a within design)"
    ]
    between = read_log(run_simulated_between(tmp_path)).header
    assert block_problems(between) == []
    assert block_problems({**between, "block": second["block"]}) == [
        "block: the logged study is not a within design"
    ]
    problems = verify_log_header({**second, "condition": first["condition"]})
    assert any("line 1 (header): block: condition" in p for p in problems)


def run_simulated_between(folder):
    from lfdtui.sim.teachers import run_simulated_session

    return run_simulated_session(study_from_text(SMALL_STUDY), folder / "between", "B01", "ef", 3)


def verify_log_header(header):
    from lfdtui.store.integrity import header_problems

    return header_problems(header)


def test_lfdtui_simulate_runs_every_block_of_each_participant(tmp_path):
    out = tmp_path / "sim"
    result = lfdtui(
        "simulate",
        "--study",
        "within-ef-nf",
        "-n",
        "2",
        "--teacher",
        "adaptive",
        "--seed",
        "3",
        "--out",
        str(out),
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.count("wrote ") == 4 and "simulated 4 sessions" in result.stdout
    for pid in ("sim-3-000", "sim-3-001"):
        logs = [read_log(p) for p in find_sessions(out, pid)]
        assert [block_of(log.header).index for log in logs] == [1, 2]
    again = lfdtui(
        "simulate",
        "--study",
        "within-ef-nf",
        "-n",
        "2",
        "--teacher",
        "adaptive",
        "--seed",
        "3",
        "--out",
        str(out),
    )
    assert again.returncode == 0 and "wrote " not in again.stdout  # every block is there
    refused = lfdtui(
        "simulate", "--study", "within-ef-nf", "-n", "1", "--condition", "ef", "--out", str(out)
    )
    assert refused.returncode != 0 and "--condition" in refused.stderr
    assert "Traceback" not in refused.stderr


def test_an_interrupted_block_resumes_and_the_next_block_follows(within_config, tmp_path):
    import numpy as np

    from lfdtui.sim.teachers import BasicTeacher, drive_session
    from lfdtui.store.blocks import start_next_block
    from lfdtui.study.vocab import StepName
    from lfdtui.tui.pilot import prepare_session

    prepare_session(
        within_config, tmp_path, "R01", "auto", 11, StepName.DEMONSTRATION, block=1
    ).close()  # cut off mid-block
    state = block_state(tmp_path, "R01", within_config)
    assert state.resumable and state.next_block is None
    assert start_next_block(within_config, tmp_path, "R01") is None
    session, _ = Session.resume(tmp_path, "R01", within_config)
    assert block_of(session.header).index == 1
    drive_session(session, BasicTeacher(np.random.default_rng(2)))
    session.close()
    assert read_log(session.path).events[-1]["how"] == "completed"
    assert replay(session.path).differences == []
    state = block_state(tmp_path, "R01", within_config)
    assert (state.resumable, state.next_block) == (False, 2)
    second = start_next_block(within_config, tmp_path, "R01", seed=12)
    try:
        record = block_of(second.header)
        assert record.index == 2 and record.order == block_of(session.header).order
        assert second.header["condition"] == record.order[1]
    finally:
        second.close()


def test_lfdtui_run_refuses_a_condition_for_a_within_study(tmp_path):
    result = lfdtui(
        "run",
        "--study",
        "within-ef-nf",
        "--pilot",
        "--participant",
        "X1",
        "--condition",
        "nf",
        "--sessions",
        str(tmp_path),
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.strip() == (
        "error: --condition: 'nf' is not for a within design: its blocks take their conditions "
        "from the order the ledger assigns (leave --condition out (auto))"
    )


def test_blocks_name_the_studys_own_conditions():
    arms = (
        '[conditions.shown]\nlabel = "Shown"\nexplainer = "adaptive"\nexplain = "every_set"\n'
        '[conditions.hidden]\nlabel = "Hidden"\nexplainer = "none"\nexplain = "never"\n'
    )
    design = (
        '[design]\nkind = "within"\norder = "all"\nblocks = [{condition = "shown", '
        'map = "default"}, {condition = "hidden", map = "default180"}]\n'
    )
    config = study_from_text(SMALL_STUDY + arms + design)
    assert [b.condition for b in config.design.blocks] == ["shown", "hidden"]
    with pytest.raises(LfdError) as caught:
        study_from_text(SMALL_STUDY + arms + design.replace('"hidden"', '"nf"'))
    assert "design.blocks[1].condition" in str(caught.value.where)
    assert "'nf' is not a condition of this study" in str(caught.value)
    assert '"shown", "hidden"' in str(caught.value.hint)
