"""The typer CLI: maps, learn, bench, error handling and help."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from lfdtui.cli import render
from lfdtui.cli.main import app, main
from lfdtui.glyphs import ASCII, COLOUR_NAMES, PALETTE, UNICODE
from lfdtui.world import ACTIONS, GridWorld, load_map, parse_map, shipped_maps

runner = CliRunner()

OPEN_DEMOS = {
    "demonstrations": [
        {"states": [[3, 3], [3, 4], [3, 5], [3, 6]], "actions": ["right", "right", "right"]},
        {"states": [[0, 6], [1, 6], [2, 6], [3, 6]], "actions": ["down", "down", "down"]},
        {"states": [[6, 3], [6, 2], [6, 1]], "actions": ["left", "left"]},
        {
            "states": [[7, 7], [6, 7], [5, 7], [5, 6], [4, 6], [3, 6]],
            "actions": ["up", "up", "left", "up", "up"],
        },
        # a real slip: 'up' from (1, 2) slid right to (1, 3)
        {
            "states": [[1, 2], [1, 3], [1, 4], [1, 5], [1, 6], [2, 6], [3, 6]],
            "actions": ["up", "right", "right", "right", "down", "down"],
        },
    ]
}

LEARN_KEYS = {
    "learner",
    "map",
    "reward",
    "policy",
    "outcome",
    "performance",
    "goal_reach_rate",
    "iterations",
    "fit_seconds",
}
BENCH_KEYS = {
    "map",
    "states",
    "fit_seconds",
    "plan_seconds",
    "explain_seconds",
    "total_seconds",
    "iterations",
    "peak_mib",
    "performance",
}


def write_json(path: Path, data: object) -> Path:
    path.write_text(json.dumps(data), encoding="utf-8")
    return path


def assert_one_line_error(result, *fragments: str) -> str:
    """Exit status 2, exactly one `error:` line on stderr naming every fragment, no traceback."""
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: ")
    for fragment in fragments:
        assert fragment in lines[0]
    return lines[0]


def grid_rows(output: str, n_rows: int) -> dict[int, str]:
    """The labelled grid lines of a rich drawing ('r cell cell ...'), by row index."""
    found: dict[int, str] = {}
    for line in output.splitlines():
        head, _, rest = line.partition(" ")
        if head.isdigit() and int(head) < n_rows and int(head) not in found:
            found[int(head)] = rest
    return found


# ---------------------------------------------------------------- maps


def test_maps_list_shows_every_shipped_map_with_its_states():
    result = runner.invoke(app, ["maps", "list"])
    assert result.exit_code == 0, result.output
    maps = shipped_maps()
    assert {"default", "open", "maze"} <= set(maps)
    for name, text in maps.items():
        grid_map = parse_map(text, source=f"{name}.txt")
        line = next(out for out in result.output.splitlines() if f" {name} " in out)
        rows, cols = grid_map.shape
        assert f"{rows} x {cols}" in line
        assert str(grid_map.n_states) in line
        assert f"P {grid_map.cell(grid_map.preferred[0])}" in line
        assert f"N {grid_map.cell(grid_map.non_preferred[0])}" in line


def test_maps_show_draws_goals_and_walls_with_distinct_glyphs():
    result = runner.invoke(app, ["maps", "show", "default"])
    assert result.exit_code == 0, result.output
    rows = grid_rows(result.output, 10)
    assert sorted(rows) == list(range(10))
    # two columns per cell: row 3 has the preferred goal at column 10, row 8 the non-preferred
    # at column 2, row 1 a wall at column 1 (see lfdtui/world/maps/default.txt)
    assert rows[3][2 * 10] == UNICODE.preferred == "⬟"
    assert rows[8][2 * 2] == UNICODE.non_preferred == "★"
    assert rows[1][2 * 1 : 2 * 1 + 2] == "██"
    assert rows[0][0] == "·"
    grid_text = "".join(rows.values())
    assert grid_text.count("⬟") == 1 and grid_text.count("★") == 1


def test_maps_show_colours_the_two_goals_differently():
    text = render.map_grid(load_map("default"))

    def styles_at(glyph: str) -> str:
        i = text.plain.index(glyph)
        return " ".join(str(span.style) for span in text.spans if span.start <= i < span.end)

    # the app's colours (lfdtui.glyphs), which the study's texts name blue and green; the
    # command line once drew its own ANSI "bold blue" / "bold green" instead
    assert styles_at("⬟") == PALETTE["preferred"] == "bold #3a86ff"
    assert styles_at("★") == PALETTE["non_preferred"] == "bold #1a9850"
    assert COLOUR_NAMES == {"preferred": "blue", "non_preferred": "green"}


def test_command_line_and_app_draw_with_one_palette_and_one_set_of_glyphs():
    assert render.STYLES["wall"] == PALETTE["wall"] == "#8a8a8a"  # was grey50 on the command line
    assert render.STYLES["to_none"] == PALETTE["path-bad"] == "bold #d55e00"  # was bold red
    assert render.glyphs_for(True) is ASCII and render.glyphs_for(False) is UNICODE
    world = GridWorld(parse_map("P..\n.#.\n..N\n", "t"), 0.0)
    ends = {s: "none" for s in range(world.n_states)}
    text = render.outcome_grid(world, ends, ascii_only=True, width=1, labels=False)
    assert text.plain.split("\n")[0] == "P" + ASCII.fail * 2 == "PXX"  # the app's "no goal"


def test_maps_show_ascii_prints_a_valid_map_file(tmp_path):
    result = runner.invoke(app, ["maps", "show", "default", "--ascii"])
    assert result.exit_code == 0, result.output
    assert result.stdout == shipped_maps()["default"]
    assert set(result.stdout) <= set("#.PN\n")
    copy = tmp_path / "copy.txt"
    copy.write_text(result.stdout, encoding="utf-8")
    assert runner.invoke(app, ["maps", "check", str(copy)]).exit_code == 0


def test_maps_show_unknown_map_is_a_one_line_error():
    result = runner.invoke(app, ["maps", "show", "no-such-map"])
    assert_one_line_error(result, "no-such-map", "default")


def test_maps_check_good_file_says_ok(tmp_path):
    path = tmp_path / "good.txt"
    path.write_text("....\n.#P.\nN...\n", encoding="utf-8")
    result = runner.invoke(app, ["maps", "check", str(path)])
    assert result.exit_code == 0, result.output
    assert result.stdout.startswith(f"ok: {path}")
    assert "3 x 4" in result.stdout and "11 states" in result.stdout
    assert "P (1, 2)" in result.stdout and "N (2, 0)" in result.stdout


def test_maps_check_ragged_file_names_file_and_line(tmp_path):
    path = tmp_path / "ragged.txt"
    path.write_text("....\n..P\nN...\n", encoding="utf-8")
    result = runner.invoke(app, ["maps", "check", str(path)])
    line = assert_one_line_error(result, f"{path}:2", "row has 3 cells")
    assert "ok:" not in result.stdout
    assert line.count("\n") == 0


def test_maps_check_unknown_character_names_line_and_column(tmp_path):
    path = tmp_path / "bad_char.txt"
    path.write_text("....\n.xP.\nN...\n", encoding="utf-8")
    assert_one_line_error(runner.invoke(app, ["maps", "check", str(path)]), f"{path}:2:2", "'x'")


def test_main_turns_map_errors_into_exit_2(tmp_path, capsys):
    path = tmp_path / "ragged.txt"
    path.write_text("....\n..P\nN...\n", encoding="utf-8")
    with pytest.raises(SystemExit) as exit_info:
        main(["maps", "check", str(path)])
    assert exit_info.value.code == 2
    captured = capsys.readouterr()
    assert captured.err.startswith(f"error: {path}:2")
    assert "Traceback" not in captured.err and len(captured.err.strip().splitlines()) == 1


# ---------------------------------------------------------------- learn


def learn_json(*args: str) -> dict:
    result = runner.invoke(app, ["learn", *args, "--json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)  # exactly one JSON document, nothing else on stdout


def test_learn_json_has_documented_keys_and_shapes(tmp_path):
    demos = write_json(tmp_path / "demos.json", OPEN_DEMOS)
    report = learn_json("--map", "open", "--demos", str(demos))
    assert LEARN_KEYS <= set(report)
    assert "explanations" not in report
    assert report["learner"] == "maxent" and report["map"] == "open"
    grid_map = load_map("open")
    rows, cols = grid_map.shape
    goals = {grid_map.cell(s) for s in grid_map.goals}
    for key in ("reward", "policy", "outcome"):
        assert len(report[key]) == rows and all(len(row) == cols for row in report[key])
    for r in range(rows):
        for c in range(cols):
            assert isinstance(report["reward"][r][c], float)  # `open` has no walls
            if (r, c) in goals:
                assert report["policy"][r][c] is None and report["outcome"][r][c] is None
            else:
                assert report["policy"][r][c] in ACTIONS
                assert report["outcome"][r][c] in ("preferred", "non_preferred", "none")
    assert 0.0 <= report["performance"] <= 1.0
    assert 0.0 <= report["goal_reach_rate"] <= 1.0
    assert report["iterations"] > 0 and report["fit_seconds"] >= 0.0
    # T_u is both goals here, so performance = share of start cells whose outcome is a goal
    assert sorted(map(tuple, report["terminals"])) == sorted(goals)
    outcomes = [o for row in report["outcome"] for o in row if o is not None]
    reached = sum(o != "none" for o in outcomes) / len(outcomes)
    assert report["performance"] == pytest.approx(reached)
    assert report["goal_reach_rate"] == pytest.approx(reached)
    # next to the preferred goal, on demonstrated paths, the robot does what it was shown
    assert report["policy"][3][5] == "right" and report["policy"][2][6] == "down"
    assert report["outcome"][3][5] == "preferred"
    assert report["reward"][3][6] > max(report["reward"][0][0], report["reward"][7][0])


def test_learn_json_null_on_walls(tmp_path):
    map_path = tmp_path / "walls.txt"
    map_path.write_text(".....\n.##.P\nN....\n", encoding="utf-8")
    demos = write_json(
        tmp_path / "demos.json",
        {
            "demonstrations": [
                {"states": [[0, 4], [1, 4]], "actions": ["down"]},
                {"states": [[2, 1], [2, 0]], "actions": ["left"]},
            ]
        },
    )
    for learner in ("maxent", "bc"):
        report = learn_json("--map", str(map_path), "--demos", str(demos), "--learner", learner)
        assert report["learner"] == learner and report["map"] == "walls"
        for key in ("reward", "policy", "outcome"):
            assert [len(row) for row in report[key]] == [5, 5, 5]
            assert report[key][1][1] is None and report[key][1][2] is None
        assert report["reward"][1][4] is not None and report["reward"][2][0] is not None
        assert report["policy"][1][4] is None and report["outcome"][2][0] is None
        assert report["policy"][0][4] == "down"


def test_learn_explanations_follow_the_policy_and_are_seeded(tmp_path):
    demos = write_json(tmp_path / "demos.json", OPEN_DEMOS)
    args = ("--map", "open", "--demos", str(demos), "--explain", "3", "--seed", "7")
    report = learn_json(*args)
    explanations = report["explanations"]
    assert len(explanations) == 3
    terminals = {tuple(cell) for cell in report["terminals"]}
    deltas = {"up": (-1, 0), "down": (1, 0), "left": (0, -1), "right": (0, 1)}
    for item in explanations:
        assert set(item) == {"start", "states", "successful", "end_reason"}
        assert item["states"][0] == item["start"]
        for (r, c), (r2, c2) in zip(item["states"], item["states"][1:], strict=False):
            dr, dc = deltas[report["policy"][r][c]]
            assert (r + dr, c + dc) == (r2, c2)  # noise-free rollout of the shown policy
        assert item["successful"] == (
            item["end_reason"] == "goal" and tuple(item["states"][-1]) in terminals
        )
    assert learn_json(*args)["explanations"] == explanations


def test_learn_draws_reward_policy_and_outcome(tmp_path):
    demos = write_json(tmp_path / "demos.json", OPEN_DEMOS)
    result = runner.invoke(
        app, ["learn", "--map", "open", "--demos", str(demos), "--explain", "2", "--ascii"]
    )
    assert result.exit_code == 0, result.output
    out = result.stdout
    for title in ("-- reward --", "-- policy --", "-- rollout outcome --"):
        assert title in out
    lines = out.splitlines()
    policy = lines[lines.index("-- policy --") + 1 :][:8]
    assert policy[3][5] == ">" and policy[3][6] == "P" and policy[6][1] == "N"
    assert all(set(row) <= set("^v<>PN") for row in policy)
    outcome = lines[lines.index("-- rollout outcome --") + 1 :][:8]
    assert outcome[3][5] == "p" and all(set(row) <= set("pnxPN") for row in outcome)
    assert "performance" in out and "goal reach rate" in out and "iterations" in out
    assert "explanatory trajectories" in out


def test_learn_impossible_step_names_demonstration_and_step(tmp_path):
    bad = {
        "demonstrations": [
            OPEN_DEMOS["demonstrations"][0],
            {"states": [[3, 3], [3, 2], [3, 1]], "actions": ["right", "left"]},
        ]
    }
    demos = write_json(tmp_path / "bad.json", bad)
    result = runner.invoke(app, ["learn", "--map", "open", "--demos", str(demos), "--json"])
    assert_one_line_error(result, "bad.json", "demonstration 1", "step 0")
    assert result.stdout == ""


def test_learn_rejects_empty_and_missing_demonstration_files(tmp_path):
    empty = write_json(tmp_path / "empty.json", {"demonstrations": []})
    assert_one_line_error(
        runner.invoke(app, ["learn", "--map", "open", "--demos", str(empty)]),
        "empty.json",
        "no demonstrations",
    )
    missing = tmp_path / "missing.json"
    assert_one_line_error(
        runner.invoke(app, ["learn", "--map", "open", "--demos", str(missing)]), "missing.json"
    )


# ---------------------------------------------------------------- bench


def test_bench_json_one_row_per_size_plus_default():
    result = runner.invoke(app, ["bench", "--sizes", "8", "--runs", "1", "--json"])
    assert result.exit_code == 0, result.output
    rows = json.loads(result.stdout)
    assert [row["map"] for row in rows] == ["open8", "default"]
    assert [row["states"] for row in rows] == [64, load_map("default").n_states]
    for row in rows:
        assert BENCH_KEYS <= set(row)
        assert row["demonstrations"] == 20 and row["runs"] == 1
        assert row["iterations"] > 0
        assert 0 < row["fit_seconds"] <= row["total_seconds"]
        assert row["plan_seconds"] > 0 and row["explain_seconds"] > 0
        assert row["peak_mib"] > 0
        assert 0.0 <= row["performance"] <= 1.0


def test_bench_fit_rows_break_the_large_fit_down_against_the_fit_at_48():
    """The large-map row's ratios: work per evaluation, evaluations, seconds per evaluation,
    from known figures; and the scaled discount (0.9 ** (48 / N))."""
    from lfdtui.cli.bench_targets import _fit_rows, scaled_discount

    def fit(seconds, evaluations, work, performance=1.0):
        return {
            "fit_seconds": seconds,
            "evaluations": evaluations,
            "work": work,
            "iterations": evaluations - 3,
            "performance": performance,
            "peak_mib": 8.0,
            "scaled_discount": 0.5,
            "performance_at_scaled_discount": 0.25,
        }

    reference, fit48, fit128 = fit(3.0, 200, 100), fit(0.5, 40, 100), fit(20.0, 64, 1800, 0.78)
    small, large = _fit_rows("", reference, fit48, fit128, 128)
    assert small["speedup"] == pytest.approx(6.0) and not small["met"]
    assert large["ratio"] == pytest.approx(40.0) and not large["met"]
    assert large["work_ratio"] == pytest.approx(18.0)
    assert large["evaluations_ratio"] == pytest.approx(1.6)
    assert large["seconds_per_evaluation_ratio"] == pytest.approx((20.0 / 64) / (0.5 / 40))
    assert (large["scaled_discount"], large["performance_at_scaled_discount"]) == (0.5, 0.25)
    assert scaled_discount(48) == 0.9 and scaled_discount(128) == pytest.approx(0.9**0.375)


READY = [sys.executable, "-c", "import time; print('ready', flush=True); time.sleep(30)"]


@pytest.mark.skipif(shutil.which("tmux") is None, reason="needs tmux")
def test_bench_start_up_samples_each_get_their_own_tmux_server():
    """Back-to-back samples all see their marker: one shared socket name let a sample start
    in the previous sample's tmux server while it shut down, and wait out its whole timeout;
    a command that exits without the marker is given up at once."""
    from lfdtui.cli.bench_targets import _tmux_first_screen

    seen = [_tmux_first_screen(READY, "ready", dict(os.environ), timeout=30) for _ in range(6)]
    assert all(isinstance(seconds, float) for seconds in seen), seen
    start = time.monotonic()
    assert (
        _tmux_first_screen([sys.executable, "-c", "pass"], "ready", dict(os.environ), timeout=60)
        is None
    )
    assert time.monotonic() - start < 30


def test_bench_rejects_bad_sizes():
    result = runner.invoke(app, ["bench", "--sizes", "8,x"])
    assert result.exit_code == 2
    assert "Traceback" not in result.output


# ---------------------------------------------------------------- help


@pytest.mark.parametrize(
    "command",
    [[], ["maps"], ["maps", "list"], ["maps", "show"], ["maps", "check"], ["learn"], ["bench"]],
)
def test_every_help_has_an_example(command):
    result = runner.invoke(app, [*command, "--help"])
    assert result.exit_code == 0, result.output
    assert "Example: lfdtui" in result.output


def test_python_m_lfdtui_help_runs_in_a_subprocess():
    done = subprocess.run(
        [sys.executable, "-m", "lfdtui", "--help"], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    for command in ("maps", "learn", "bench"):
        assert command in done.stdout
    assert "Traceback" not in done.stderr


def test_a_command_imports_only_its_own_module():
    # `lfdtui run` starts the app; it must not wait for the analysis, bench or serve modules,
    # scipy or matplotlib (the first screen needs none of them).
    import subprocess
    import sys

    code = (
        "import sys\nfrom lfdtui.cli.main import build_app\nbuild_app('run')\n"
        "import lfdtui.tui.app\n"
        "print(' '.join(m for m in ('scipy', 'matplotlib', 'lfdtui.cli.bench', "
        "'lfdtui.cli.analyze_cmd', 'lfdtui.cli.serve_cmd') if m in sys.modules) or 'none')"
    )
    loaded = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert loaded.stdout.strip() == "none", loaded.stdout


@pytest.mark.parametrize(
    "args, line",
    [
        (
            ["learn", "--map", "open", "--demos", "d.json", "--learner", "zz"],
            "error: --learner: unknown learner 'zz' (use maxent or bc)",
        ),
        (
            ["run", "--pilot", "--condition", "EF"],
            "error: --condition: unknown condition 'EF' (use ef, nf or auto)",
        ),
        (
            ["join", "--condition", "xx"],
            "error: --condition: unknown condition 'xx' (use ef, nf or auto)",
        ),
    ],
)
def test_a_bad_choice_is_one_error_line_and_help_lists_the_choices(args, line):
    """Conditions and learners are typer Enum options from the study vocabulary
    and the learner registry; a bad value is one line naming the option, no usage screen."""
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert result.stderr.strip().splitlines() == [line]
    assert "Traceback" not in result.output
    shown = runner.invoke(app, [args[0], "--help"]).stdout
    assert ("--learner <maxent|bc>" if args[0] == "learn" else "--condition <ef|nf|auto>") in shown
