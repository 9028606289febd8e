"""Study configuration: the default is the paper's protocol; overrides merge; errors name
the file and the key."""

from __future__ import annotations

import json
import textwrap
import tomllib
from pathlib import Path

import pytest

from lfdtui.errors import LfdError, MapError
from lfdtui.study.config import (
    BudgetRule,
    PracticeConfig,
    StudyConfig,
    default_study,
    default_study_path,
    default_study_text,
    load_study,
    study_from_text,
)
from lfdtui.study.config_check import StudyError
from lfdtui.study.templating import reflow


def write(tmp_path: Path, text: str, name: str = "study.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def error_of(path: Path) -> LfdError:
    with pytest.raises(LfdError) as info:
        load_study(path)
    return info.value


# --------------------------------------------------------------------------- the default


def test_default_reproduces_the_paper_protocol():
    c = default_study()
    assert c.name == "default"
    assert c.map == "default"
    assert c.slip == 0.2 and c.discount == 0.9
    assert c.learner == "maxent" and c.learner_settings == {}
    assert (c.demos_per_set, c.explanations_shown, c.action_predictions, c.goal_predictions) == (
        5,
        5,
        5,
        5,
    )
    assert c.performance_threshold == 0.95 and c.max_sets == 10
    assert c.condition == "auto" and c.animation == "full"
    assert c.budget == BudgetRule(
        preferred_reach=23, slack=1.5, extra=2, rule="preferred_distance", min_chance=0.5
    )
    assert (c.min_sets, c.allow_continue_after_max, c.performance, c.prediction_cells) == (
        4,
        True,
        "t_u",
        "independent",
    )
    assert (c.show_target_hint, c.show_chance) == (False, False)
    assert c.practice == PracticeConfig(map="open", policy="shortest_path")
    assert c.source == "<default>"
    assert c.text == default_study_text()
    assert load_study(None) == c


def test_default_texts():
    t = default_study().texts
    assert "30" in t.explanatory_statement and "45 minutes" in t.explanatory_statement
    assert "voluntary" in t.explanatory_statement
    assert t.consent.strip().endswith("?")
    assert 4 <= len(t.instructions) <= 6
    everything = "\n".join(t.instructions)
    for phrase in (
        "{preferred_look}",
        "{non_preferred_look}",
        "80%",
        "10%",
        "budget",
        "5 valid",
        "95%",
        "1 (not at all certain) to 7",
        "PREFERRED goal if it can be reached",
    ):
        assert phrase in everything, phrase
    # every placeholder filled but the goals' looks, which the app fills from how it draws
    left = everything.replace("{preferred_look}", "").replace("{non_preferred_look}", "")
    assert "{" not in left
    assert [i.id for i in t.demographics] == ["robotics_experience", "ml_experience"]
    assert [(i.id, i.text, i.reverse) for i in t.survey] == [
        ("q1", "I feel satisfied with the robot's behaviour.", False),
        ("q2", "I understand what the robot learnt.", False),
        ("q3", "How would you rate your teaching?", False),
        ("q4", "How mentally demanding was the task?", True),
    ]
    assert [i.label for i in t.survey] == [
        "Robot Satisfaction",
        "Understanding Perception",
        "Teaching Perception",
        "Mental Demand",
    ]
    q4 = t.survey[3]
    assert "low" in q4.low.lower() and "high" in q4.high.lower()
    assert t.debrief and t.feedback and t.practice_notice


def test_default_toml_documents_every_key():
    text = default_study_text()
    data = tomllib.loads(text)
    lines = text.splitlines()
    for section, table in data.items():
        for key in table:
            if key in ("settings", "demographics", "survey"):
                continue
            index = next(i for i, line in enumerate(lines) if line.startswith(f"{key} = "))
            assert lines[index - 1].startswith("#"), f"{section}.{key} has no comment"
    assert default_study_path().name == "default.toml"


def test_sha256_and_to_dict_roundtrip():
    c = default_study()
    import hashlib

    assert c.sha256 == hashlib.sha256(c.text.encode("utf-8")).hexdigest()
    d = c.to_dict()
    json.dumps(d)  # JSON-able
    assert d["sha256"] == c.sha256 and d["budget"] == {
        "preferred_reach": 23,
        "slack": 1.5,
        "extra": 2,
        "rule": "preferred_distance",
        "min_chance": 0.5,
    }
    assert d["texts"]["survey"][3]["reverse"] is True
    assert StudyConfig.from_dict(json.loads(json.dumps(d))) == c
    assert "text" not in c.to_dict(include_text=False)


# --------------------------------------------------------------------------- overriding


def test_override_one_key_keeps_the_rest(tmp_path):
    path = write(
        tmp_path,
        """
        [demonstrations]
        per_set = 3
    """,
    )
    c = load_study(path)
    assert c.demos_per_set == 3
    assert c.max_sets == 10 and c.budget.slack == 1.5 and c.map == "default"
    assert c.source == str(path)
    assert c.text == path.read_text(encoding="utf-8")
    assert c.sha256 != default_study().sha256
    # the instructions follow the number
    assert "sets of 3 valid demonstrations" in c.texts.instructions[4]


def test_learner_settings_and_bc(tmp_path):
    c = load_study(
        write(
            tmp_path,
            """
        [learner.settings]
        l2 = 0.5
        max_iterations = 50
    """,
        )
    )
    assert c.learner_settings == {"l2": 0.5, "max_iterations": 50}
    c = load_study(write(tmp_path, '[learner]\nname = "bc"\n'))
    assert c.learner == "bc" and c.learner_settings == {}


def test_relative_map_path_resolves_against_the_study_folder(tmp_path, monkeypatch):
    folder = tmp_path / "studies"
    folder.mkdir()
    (folder / "tiny.txt").write_text("..P\n.#.\nN..\n", encoding="utf-8")
    path = write(folder, '[world]\nmap = "tiny.txt"\n')
    monkeypatch.chdir(tmp_path)
    c = load_study(path)
    assert c.map == str((folder / "tiny.txt").resolve())
    assert c.load_map().shape == (3, 3)


def test_survey_arrays_replace_the_default(tmp_path):
    c = load_study(
        write(
            tmp_path,
            """
        [[texts.survey]]
        id = "only"
        text = "Was it fun?"
        low = "No"
        high = "Yes"
    """,
        )
    )
    assert [i.id for i in c.texts.survey] == ["only"]
    assert c.texts.survey[0].reverse is False
    assert len(c.texts.demographics) == 2


def test_reflow():
    assert reflow("\na\nb\n\n  - x\n  - y\nc\n") == "a b\n\n  - x\n  - y c"


# --------------------------------------------------------------------------- errors


def test_unknown_key_is_named(tmp_path):
    path = write(tmp_path, "[protocol]\nmax_set = 3\n")
    err = error_of(path)
    assert isinstance(err, StudyError)
    assert err.where == f"{path}: protocol.max_set"
    assert "unknown key" in err.message
    assert "max_sets" in err.hint


def test_unknown_table_is_named(tmp_path):
    path = write(tmp_path, "[protocl]\nmax_sets = 3\n")
    err = error_of(path)
    assert err.where == f"{path}: protocl" and "protocol" in err.hint


def test_unknown_survey_item_key(tmp_path):
    path = write(
        tmp_path,
        """
        [[texts.survey]]
        id = "q1"
        text = "t"
        low = "l"
        high = "h"
        revers = true
    """,
    )
    err = error_of(path)
    assert err.where == f"{path}: texts.survey[0].revers"


def test_wrong_type(tmp_path):
    path = write(tmp_path, '[demonstrations]\nper_set = "five"\n')
    err = error_of(path)
    assert err.where == f"{path}: demonstrations.per_set"
    assert "whole number" in err.message and "'five'" in err.message
    assert "Traceback" not in str(err)


def test_float_for_an_integer_key(tmp_path):
    err = error_of(write(tmp_path, "[protocol]\nmax_sets = 2.5\n"))
    assert err.where.endswith(": protocol.max_sets")


def test_threshold_out_of_range(tmp_path):
    path = write(tmp_path, "[protocol]\nperformance_threshold = 1.5\n")
    err = error_of(path)
    assert err.where == f"{path}: protocol.performance_threshold"
    assert "out of range" in err.message
    assert "0 < performance_threshold <= 1" in err.hint


def test_bad_learner_name(tmp_path):
    path = write(tmp_path, '[learner]\nname = "gail"\n')
    err = error_of(path)
    assert err.where == f"{path}: learner.name"
    assert "maxent" in err.hint and "bc" in err.hint


def test_bad_learner_setting(tmp_path):
    err = error_of(write(tmp_path, "[learner.settings]\nl2 = -1\n"))
    assert err.where.endswith(": learner.settings.l2") and "out of range" in err.message
    err = error_of(write(tmp_path, "[learner.settings]\nlr = 1\n"))
    assert err.where.endswith(": learner.settings.lr") and "smoothness" in err.hint
    err = error_of(write(tmp_path, '[learner]\nname = "bc"\n[learner.settings]\nl2 = 1\n'))
    assert err.where.endswith(": learner.settings.l2") and "no settings" in err.hint


def test_bad_choice_lists_allowed_values(tmp_path):
    err = error_of(write(tmp_path, '[study]\ncondition = "both"\n'))
    assert err.where.endswith(": study.condition")
    assert '"ef"' in err.hint and '"nf"' in err.hint and '"auto"' in err.hint


def test_toml_syntax_error_names_line_and_column(tmp_path):
    path = write(tmp_path, '[study]\nname = "x"\nslip = \n')
    err = error_of(path)
    assert err.where == f"{path}:3:8"
    assert "TOML syntax error" in err.message


def test_missing_map_file(tmp_path):
    path = write(tmp_path, '[world]\nmap = "nowhere.txt"\n')
    err = error_of(path)
    assert isinstance(err, MapError)
    assert err.where == str((tmp_path / "nowhere.txt").resolve())
    assert "world.map" in err.hint and "default" in err.hint


def test_invalid_map_file_keeps_its_own_location(tmp_path):
    (tmp_path / "bad.txt").write_text("..P\n.x.\n", encoding="utf-8")
    err = error_of(write(tmp_path, '[practice]\nmap = "bad.txt"\n'))
    assert isinstance(err, MapError)
    assert err.where.endswith("bad.txt:2:2") and "practice.map" in err.hint


def test_missing_study_file(tmp_path):
    err = error_of(tmp_path / "nope.toml")
    assert isinstance(err, StudyError) and err.where == str(tmp_path / "nope.toml")


def test_unknown_placeholder(tmp_path):
    err = error_of(write(tmp_path, '[texts]\ndebrief = "Thanks, {name}!"\n'))
    assert err.where.endswith(": texts.debrief") and "{demos_per_set}" in err.hint


def test_more_predictions_than_start_cells(tmp_path):
    (tmp_path / "tiny.txt").write_text("P..N\n", encoding="utf-8")  # 2 start cells
    err = error_of(write(tmp_path, '[world]\nmap = "tiny.txt"\n'))
    assert err.where.endswith(": protocol.action_predictions") and "at most 2" in err.hint


def test_study_name_must_suit_file_names(tmp_path):
    err = error_of(write(tmp_path, '[study]\nname = "../x"\n'))
    assert err.where.endswith(": study.name")


def test_section_must_be_a_table(tmp_path):
    err = error_of(write(tmp_path, "budget = 3\n"))
    assert err.where.endswith(": budget") and "table" in err.message


def test_study_from_text_matches_load_study(tmp_path):
    path = write(tmp_path, "[protocol]\nmax_sets = 4\n")
    assert study_from_text(path.read_text(encoding="utf-8"), str(path)) == load_study(path)
    assert study_from_text(default_study_text(), "<default>") == default_study()


def test_study_from_text_can_skip_map_checks(tmp_path):
    text = '[world]\nmap = "gone.txt"\n'
    source = str(tmp_path / "study.toml")
    with pytest.raises(MapError):
        study_from_text(text, source)
    c = study_from_text(text, source, check_maps=False)
    assert c.map == str((tmp_path / "gone.txt").resolve())


@pytest.mark.parametrize(
    "key, toml",
    [
        ("texts.debrief", 'debrief = "Thanks\\u001bc"'),
        ("texts.instructions[1]", 'instructions = ["one", "two\\u0007"]'),
        (
            "texts.survey[0].label",
            '[[texts.survey]]\nid = "q1"\ntext = "t"\nlow = "l"\nhigh = "h"\nlabel = "L\\u009b31m"',
        ),
    ],
)
def test_a_participant_text_with_a_terminal_control_character_is_refused(tmp_path, key, toml):
    """A text shown to participants must not hold a character their terminal acts on (ESC c
    resets it); tab, newline and the direction marks of right-to-left scripts stay allowed."""
    study = tmp_path / "s.toml"
    study.write_text(f"[texts]\n{toml}\n", encoding="utf-8")
    with pytest.raises(LfdError) as info:
        load_study(study)
    assert info.value.where.endswith(key) and "control character" in info.value.message
    assert "\\x" in info.value.message and "\x1b" not in info.value.message


@pytest.mark.parametrize(
    "key, toml, char",
    [
        ("texts.debrief", 'debrief = "pay \\u202e0001$"', "\u202e"),  # shown as "pay $1000"
        ("texts.instructions[0]", 'instructions = ["a\\u2067b"]', "\u2067"),
        ("texts.consent", 'consent = "x\\u202ay"', "\u202a"),
        ("texts.consent", 'consent = "x\\u2069y"', "\u2069"),
    ],
)
def test_a_participant_text_with_a_bidirectional_override_is_refused(tmp_path, key, toml, char):
    """An override, embedding or isolate reorders what the participant reads after it."""
    study = tmp_path / "s.toml"
    study.write_text(f"[texts]\n{toml}\n", encoding="utf-8")
    with pytest.raises(LfdError) as info:
        load_study(study)
    assert info.value.where.endswith(key)
    assert f"\\u{ord(char):04x}" in info.value.message and char not in str(info.value)


def test_tabs_and_right_to_left_marks_in_texts_are_kept(tmp_path):
    study = tmp_path / "s.toml"
    study.write_text(
        '[texts]\ndebrief = "\\u05ea\\u05d5\\u05d3\\u05d4\\u200f\\u200e\\u061c\\tthanks"\n',
        encoding="utf-8",
    )
    assert "\u200f\u200e\u061c" in load_study(study).texts.debrief
