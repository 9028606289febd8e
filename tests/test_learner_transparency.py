"""The learner, transparent: effective settings, convergence, objective and gradient norm in
every learned record; the `paper` preset; `lfdtui learn --sweep`; non-converged fits shown."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from helpers import make_demo, make_world
from lfdtui.cli.main import app
from lfdtui.learn import MaxEntIRL
from lfdtui.learn.maxent import MaxEntObjective, flatten_demonstrations
from lfdtui.sim.teachers import run_simulated_session
from lfdtui.store.log_reader import read_log
from lfdtui.study.config import load_study
from lfdtui.study.config_check import StudyError
from lfdtui.world import ACTIONS

runner = CliRunner()
TINY = """
....N
.#...
P....
"""


def tiny():
    world = make_world(TINY)
    demos = [
        make_demo(world, [(1, 0), (2, 0)], "d"),
        make_demo(world, [(0, 2), (0, 3), (0, 4)], "rr"),
        make_demo(world, [(2, 3), (2, 2), (2, 1), (2, 0)], "lll"),
    ]
    return world, demos


def test_paper_preset_takes_plain_gradient_steps_without_a_prior():
    world, demos = tiny()
    learner = MaxEntIRL(preset="paper", steps=1, learning_rate=0.5, l2=5.0, smoothness=5.0)
    assert (learner.l2, learner.smoothness) == (0.0, 0.0)
    reward, result = learner.fit_reward(world, demos)
    objective = MaxEntObjective(world, flatten_demonstrations(demos, world.n_states), 0.0, 0.0)
    _, gradient0 = objective(np.zeros(world.n_states))
    np.testing.assert_allclose(reward, -0.5 / 3 * gradient0, rtol=0, atol=1e-15)
    value1, gradient1 = objective(reward)
    assert result.fun == value1 and result.nit == 1
    assert result.success == bool(np.abs(gradient1).max() < 1e-3) == False  # noqa: E712
    fitted = learner.fit(world, demos)
    assert fitted.info["settings"] == {
        "preset": "paper",
        "l2": 0.0,
        "smoothness": 0.0,
        "discount": 0.9,
        "vi_tolerance": 1e-8,
        "gradient_tolerance": 1e-3,
        "kernel": "compiled",
        "steps": 1,
        "learning_rate": 0.5,
    }
    assert fitted.info["converged"] is False
    assert fitted.info["gradient_norm"] == pytest.approx(float(np.abs(gradient1).max()))


def test_regularised_fit_reports_a_converged_gradient():
    world, demos = tiny()
    result = MaxEntIRL().fit(world, demos)
    assert result.info["converged"] is True and result.info["gradient_norm"] < 1e-3
    assert result.info["settings"] == {
        "preset": "regularised",
        "l2": 0.3,
        "smoothness": 10.0,
        "discount": 0.9,
        "vi_tolerance": 1e-8,
        "gradient_tolerance": 1e-3,
        "kernel": "compiled",
        "max_iterations": 300,
        "precondition": True,
    }


def write_study(tmp_path: Path, settings: str) -> Path:
    (tmp_path / "tiny.txt").write_text(TINY.strip() + "\n", encoding="utf-8")
    path = tmp_path / "s.toml"
    path.write_text(
        '[world]\nmap = "tiny.txt"\n[demonstrations]\nper_set = 1\n'
        "[protocol]\nmax_sets = 2\nmin_sets = 2\n"
        f"[learner.settings]\n{settings}\n",
        encoding="utf-8",
    )
    return path


def test_learned_records_carry_the_fit_and_log_check_flags_non_convergence(tmp_path):
    config = load_study(write_study(tmp_path, 'preset = "paper"\nsteps = 3'))
    path = run_simulated_session(config, tmp_path / "sessions", "L01", "ef", seed=3)
    learned = [e for e in read_log(path).events if e["type"] == "learned"]
    for record in learned:
        assert record["learner_settings"]["preset"] == "paper"
        assert record["learner_settings"]["steps"] == 3 and record["converged"] is False
        assert record["iterations"] == 3
        assert isinstance(record["objective"], float) and record["gradient_norm"] > 1e-3
    result = runner.invoke(app, ["log", "check", str(path)])
    assert result.exit_code == 0, result.output
    assert "the learner did not converge in set(s) 1 (gradient norm" in result.output
    out = tmp_path / "analysis"
    result = runner.invoke(app, ["analyze", str(path.parent), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "the learner did not converge in 2 fit(s) of 1 participant(s) (L01)" in (
        out / "report.md"
    ).read_text(encoding="utf-8")


def test_bad_preset_names_the_key(tmp_path):
    with pytest.raises(StudyError) as caught:
        load_study(write_study(tmp_path, 'preset = "ziebart"'))
    assert "learner.settings.preset" in caught.value.where and "paper" in caught.value.hint


def test_learn_sweep_prints_every_combination(tmp_path):
    world, demos = tiny()
    (tmp_path / "tiny.txt").write_text(TINY.strip() + "\n", encoding="utf-8")
    demos_file = tmp_path / "d.json"
    demos_file.write_text(
        json.dumps(
            {
                "demonstrations": [
                    {
                        "states": [list(world.map.cell(s)) for s in d.states],
                        "actions": [ACTIONS[a] for a in d.actions],
                    }
                    for d in demos
                ]
            }
        )
    )
    args = [
        "learn",
        "--map",
        str(tmp_path / "tiny.txt"),
        "--demos",
        str(demos_file),
        "--sweep",
        "l2=0.1,0.3",
        "--sweep",
        "smoothness=0,3",
        "--json",
    ]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    rows = json.loads(result.output)["rows"]
    assert [(r["l2"], r["smoothness"]) for r in rows] == [
        (0.1, 0.0),
        (0.1, 3.0),
        (0.3, 0.0),
        (0.3, 3.0),
    ]
    assert all(set(r) >= {"t_u", "any_goal", "rule_target", "converged"} for r in rows)
    bad = runner.invoke(app, args[:5] + ["--sweep", "gamma=1"])
    assert bad.exit_code == 2 and "'gamma=1'" in " ".join(bad.output.split())


def test_study_file_sets_kernel_and_precondition_and_bad_values_name_the_key(tmp_path):
    config = load_study(write_study(tmp_path, 'kernel = "numpy"\nprecondition = false'))
    assert config.learner_settings == {"kernel": "numpy", "precondition": False}
    path = run_simulated_session(config, tmp_path / "sessions", "L02", "ef", seed=3)
    learned = [e for e in read_log(path).events if e["type"] == "learned"]
    assert [
        (e["learner_settings"]["kernel"], e["learner_settings"]["precondition"]) for e in learned
    ] == [("numpy", False)] * len(learned) and learned
    for text, hint in (('kernel = "fast"', '"compiled"'), ("precondition = 1", "true or false")):
        with pytest.raises(StudyError) as caught:
            load_study(write_study(tmp_path, text))
        key = text.split(" ")[0]
        assert (
            caught.value.where.endswith(f"learner.settings.{key}")
            or f"learner.settings.{key}" in caught.value.where
        )
        assert hint in f"{caught.value} {caught.value.hint}"


def test_a_sweep_of_a_named_or_true_false_setting_reads_its_values_as_the_study_file_does():
    """kernel takes one of its names and precondition true or false: swept, they parse as in
    a study file (not by calling the setting's kind: a tuple of names is not callable, and
    bool("false") is True); a value outside them is a BadParameter naming the sweep."""
    import typer

    from lfdtui.cli.learn_cmd import parse_sweeps

    assert parse_sweeps(["kernel=numpy, compiled", "precondition=true,false"], "maxent") == [
        ("kernel", ["numpy", "compiled"]),
        ("precondition", [True, False]),
    ]
    for bad, hint in (
        ("kernel=fast", "one of auto, compiled, numpy"),
        ("precondition=1", "true or false"),
    ):
        with pytest.raises(typer.BadParameter) as caught:
            parse_sweeps([bad], "maxent")
        assert repr(bad) in str(caught.value) and hint in str(caught.value)
