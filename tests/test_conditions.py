"""Conditions defined in the study file: [conditions.NAME] arms, checked with errors naming the
key; the default study keeps the paper's EF and NF, byte for byte; the ledger balances every
arm; the engine runs a participant in any arm with the arm's explainer and timing."""

from __future__ import annotations

import hashlib
from collections import Counter

import pytest

from lfdtui.errors import LfdError
from lfdtui.sim.memory import simulate_in_memory
from lfdtui.store.ledger import Ledger, permuted_block_condition
from lfdtui.store.session import Session
from lfdtui.study.conditions import DEFAULT_CONDITIONS, ConditionSpec
from lfdtui.study.config import StudyConfig, default_study, load_study, study_from_text
from lfdtui.study.header import LogHeader
from lfdtui.study.vocab import EventType, StepName

THREE = """
[conditions.adaptive]
label = "Adaptive"
explainer = "adaptive"
explain = "every_set"

[conditions.random]
label = "Random"
explainer = "random"
explain = "every_set"

[conditions.none]
label = "None"
explainer = "none"
explain = "never"
"""

DEFAULT_STUDY_SHA256 = "af53007620fe05dc931e3ee7e0a3a127fb7ae213fef2d1abe1828a8505477e3b"
"""The packaged default study's SHA-256 before studies defined conditions and designs."""
DESIGN_TABLE = "\n# ---------------------------------------------------------------- the design\n"
"""Where the default study's ``[design]`` table (between participants, documented) begins:
the one addition to its text since then, at its end."""


def arms(n: int, explainer: str = "adaptive", extra: str = "") -> str:
    return "".join(
        f'[conditions.c{i}]\nlabel = "C{i}"\nexplainer = "{explainer}"\n'
        f'explain = "every_set"\n{extra}\n'
        for i in range(n)
    )


def error(text: str) -> LfdError:
    with pytest.raises(LfdError) as info:
        study_from_text(text, "study.toml")
    return info.value


# --------------------------------------------------------------------------- the study file


def test_the_default_study_is_the_papers_ef_and_nf_unchanged():
    study = default_study()
    before, _, added = study.text.partition(DESIGN_TABLE)
    assert hashlib.sha256(before.encode("utf-8")).hexdigest() == DEFAULT_STUDY_SHA256
    assert added.startswith("[design]\n") and 'kind = "between"' in added
    assert study.design is None and "design" not in study.to_dict()  # between, as before
    assert study.conditions == DEFAULT_CONDITIONS
    assert study.condition_names == ("ef", "nf")
    assert study.condition_labels == {"ef": "EF", "nf": "NF"}
    assert study.condition_spec("ef") == ConditionSpec("ef", "EF", "adaptive", "every_set")
    assert study.condition_spec("nf").explains_at_end
    assert "conditions" not in study.to_dict()  # the record logged before conditions
    assert StudyConfig.from_dict(study.to_dict()) == study


def test_an_old_record_without_conditions_loads_as_ef_and_nf():
    record = default_study().to_dict()
    assert StudyConfig.from_dict(record).condition_names == ("ef", "nf")
    header = LogHeader(
        "P01",
        "s",
        {"name": "s"},
        "a" * 64,
        "#",
        "b" * 64,
        7,
        "nf",
        None,
        "2026-12-24T00:00:00Z",
        {"lfdtui": "0"},
    )
    assert header.explainer == "adaptive"


def test_three_arms_from_the_file_in_file_order_with_blocks_of_six():
    study = study_from_text(THREE)
    assert study.condition_names == ("adaptive", "random", "none")
    assert study.condition_labels == {"adaptive": "Adaptive", "random": "Random", "none": "None"}
    assert study.block_size == 6  # the smallest multiple of 3 that is >= 4
    assert study.condition_spec("none").explain == "never"
    record = study.to_dict()
    assert record["conditions"][1] == {
        "name": "random",
        "label": "Random",
        "explainer": "random",
        "explain": "every_set",
    }
    assert StudyConfig.from_dict(record) == study
    with pytest.raises(ValueError, match="adaptive, random, none"):
        study.condition_spec("ef")


def test_the_example_study_ships_three_arms():
    study = load_study("adaptive-vs-random")
    assert study.name == "adaptive-vs-random"
    assert [(c.name, c.explainer, c.explain) for c in study.conditions] == [
        ("adaptive", "adaptive", "every_set"),
        ("random", "random", "every_set"),
        ("none", "none", "never"),
    ]
    assert (study.assignment, study.block_size) == ("permuted_blocks", 6)


@pytest.mark.parametrize("count", [1, 7])
def test_two_to_six_arms(count):
    err = error(arms(count))
    assert "conditions" in err.where and f"got {count}" in str(err)
    assert len(study_from_text(arms(6)).conditions) == 6


@pytest.mark.parametrize(
    "text, key, words",
    [
        (
            arms(2).replace('explain = "every_set"', 'explain = "sometimes"', 1),
            "conditions.c0.explain",
            "'sometimes' is not one of",
        ),
        (
            arms(2).replace('explainer = "adaptive"', 'explainer = "magic"', 1),
            "conditions.c0.explainer",
            "'magic' is not one of",
        ),
        (arms(2).replace('label = "C1"', 'label = "C0"'), "conditions.c1.label", "label 'C0'"),
        (arms(2).replace("[conditions.c0]", "[conditions.auto]"), "conditions.auto", "cannot"),
        (arms(2).replace("[conditions.c0]", "[conditions.all]"), "conditions.all", "cannot"),
        (arms(2).replace('label = "C0"\n', ""), "conditions.c0.label", "missing key"),
        (
            arms(2).replace('label = "C0"', 'label = "C0"\ncolour = "red"'),
            "conditions.c0",
            "colour",
        ),
        (arms(3) + "[study]\nblock_size = 4\n", "study.block_size", "not a multiple of 3"),
        (arms(2) + '[study]\ncondition = "ef"\n', "study.condition", "'ef' is not one of"),
    ],
)
def test_a_bad_condition_names_its_key(text, key, words):
    err = error(text)
    assert key in err.where, err
    assert words in str(err)
    assert "study.toml" in err.where


def test_sham_for_people_needs_the_arms_ethics_approval():
    sham = arms(2).replace('explainer = "adaptive"', 'explainer = "sham"', 1)
    err = error(sham)
    assert "conditions.c0.explainer" in err.where and "ethics approval" in str(err)
    assert "ethics_approval" in err.hint
    approved = sham.replace(
        'explain = "every_set"', 'explain = "every_set"\nethics_approval = "IRB-2026-041"', 1
    )
    study = study_from_text(approved)
    assert study.condition_spec("c0").ethics_approval == "IRB-2026-041"
    assert study.to_dict()["conditions"][0]["ethics_approval"] == "IRB-2026-041"
    assert "ethics_approval" not in study.to_dict()["conditions"][1]
    assert StudyConfig.from_dict(study.to_dict()) == study
    needless = arms(2).replace(
        'explain = "every_set"', 'explain = "every_set"\nethics_approval = "IRB-1"', 1
    )
    assert "conditions.c0.ethics_approval" in error(needless).where


# --------------------------------------------------------------------------- the ledger


def test_permuted_blocks_balance_every_arm_in_each_block():
    names = ("adaptive", "random", "none")
    for secret in (b"a", b"b", b"c"):
        for block in range(3):
            got = Counter(
                permuted_block_condition(secret, 6, 6 * block + slot, names) for slot in range(6)
            )
            assert got == {"adaptive": 2, "random": 2, "none": 2}


def test_the_ledger_balances_three_arms_by_each_rule(tmp_path):
    names = ("adaptive", "random", "none")
    ledger = Ledger(tmp_path / "blocks")
    given = [ledger.assign(f"P{i:02d}", "auto", block_size=6, conditions=names) for i in range(12)]
    assert Counter(given[:6]) == Counter(given[6:]) == {"adaptive": 2, "random": 2, "none": 2}
    alternating = Ledger(tmp_path / "alternation")
    assert [
        alternating.assign(f"P{i:02d}", "auto", rule="alternation", conditions=names)
        for i in range(5)
    ] == ["adaptive", "random", "none", "adaptive", "random"]
    assert alternating.counts(names)["none"] == {"assigned": 1, "completed": 0}
    with pytest.raises(LfdError, match="adaptive, random, none or auto"):
        alternating.assign("P99", "ef", conditions=names)
    with pytest.raises(LfdError, match="multiple of 3"):
        Ledger(tmp_path / "bad").assign("P01", "auto", block_size=4, conditions=names)


def test_a_session_of_the_study_gets_one_of_its_arms(tmp_path):
    study = study_from_text(THREE)
    session = Session.start(study, tmp_path, "P01", "random", seed=3)
    session.close()
    assert session.header["condition"] == "random"
    assert "explainer" not in session.header  # the arm's own: not named
    with pytest.raises(LfdError, match="adaptive, random, none or auto"):
        Session.start(study, tmp_path, "P02", "nf")


# --------------------------------------------------------------------------- the engine


def run_arm(condition: str, seed: int = 5) -> list[dict]:
    study = study_from_text(THREE + "[protocol]\nmax_sets = 2\nmin_sets = 2\n")
    return simulate_in_memory(study, "sim-1", condition, seed, "basic", None).events


def steps(events: list[dict], name: str) -> list[dict]:
    return [e for e in events if e["type"] == EventType.STEP and e.get("name") == name]


def test_each_arm_explains_with_its_own_explainer_and_timing():
    adaptive, random, none = (run_arm(name) for name in ("adaptive", "random", "none"))
    assert steps(none, StepName.EXPLANATION) == []
    for shown in (adaptive, random):
        assert (
            len(steps(shown, StepName.EXPLANATION)) == len(steps(shown, StepName.PERFORMANCE)) >= 1
        )
    learned = [
        [e for e in events if e["type"] == EventType.LEARNED] for events in (adaptive, random, none)
    ]
    assert learned[0][0]["policy"] == learned[1][0]["policy"] == learned[2][0]["policy"]
    first = [sets[0]["explanations"] for sets in learned]
    assert len(first[0]) == len(first[1]) == 5 and first[2] == []
    assert [t["start"] for t in first[0]] != [t["start"] for t in first[1]]


def test_the_ledger_names_its_conditions_and_refuses_another_studys(tmp_path):
    import json

    names = ("adaptive", "random", "none")
    Ledger(tmp_path / "paper").assign("P01", "auto")
    paper = json.loads((tmp_path / "paper" / "assignments.json").read_text())
    assert "conditions" not in paper  # an EF/NF ledger as before
    with pytest.raises(LfdError, match="balances the conditions ef or nf, not the study's"):
        Ledger(tmp_path / "paper").assign("P02", "auto", block_size=6, conditions=names)
    arms = Ledger(tmp_path / "arms")
    arms.assign("P01", "random", conditions=names)
    data = json.loads(arms.path.read_text())
    assert data["conditions"] == list(names)
    assert Ledger(tmp_path / "arms").records()[0]["condition"] == "random"
    data["records"][0]["condition"] = "ef"  # hand-edited into another study's arm
    arms.path.write_text(json.dumps(data))
    with pytest.raises(LfdError, match="record 0: 'condition' is 'ef', not adaptive or random"):
        Ledger(tmp_path / "arms").records()


def test_a_keyed_ledger_authenticates_the_arms_it_balances(tmp_path, monkeypatch):
    """Under the key, the ledger's list of conditions is covered by its authentication code:
    reordering or renaming it without the key fails every read (it decides which study may
    use the folder)."""
    import json

    monkeypatch.setenv("LFDTUI_LOG_KEY", "k" * 32)
    names = ("adaptive", "random", "none")
    ledger = Ledger(tmp_path)
    ledger.assign("P01", "random", conditions=names)
    assert Ledger(tmp_path).records()[0]["condition"] == "random"
    data = json.loads(ledger.path.read_text())
    data["conditions"] = ["random", "adaptive", "none"]
    ledger.path.write_text(json.dumps(data))
    with pytest.raises(LfdError, match="changed without the key"):
        Ledger(tmp_path).records()
