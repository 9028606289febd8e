"""simulate -> analyze end to end: tables, data dictionary, figures, report, exclusions."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import matplotlib.image
import pytest
from typer.testing import CliRunner

from helpers import follow_in_ledger, rechain_log
from lfdtui.cli.main import app
from lfdtui.store.ledger import Ledger
from test_analysis_metrics import LogBuilder

runner = CliRunner()
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
FIGURES = (
    "fig5_performance",
    "fig6_performance_metrics",
    "fig7_prediction_accuracy",
    "fig8_certainty_time",
    "fig9_survey",
)
TABLES = (
    "sessions",
    "participants",
    "sets",
    "predictions",
    "demonstrations",
    "events",
    "descriptives",
    "normality",
    "mann_whitney",
    "wilcoxon",
)


def read_csv(path: Path) -> tuple[list[str], list[dict]]:
    with open(path, newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        rows = list(reader)
        return list(reader.fieldnames or []), rows


def log_events(folder: Path) -> dict[str, list[dict]]:
    out = {}
    for path in sorted(folder.glob("*.jsonl")):
        lines = [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines()]
        out[lines[0]["participant"]] = lines[1:]
    return out


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("sessions")
    pairs = tmp_path_factory.mktemp("study") / "pairs.toml"  # blocks of 2: 6 sessions are 3/3
    pairs.write_text("[study]\nblock_size = 2\n", encoding="utf-8")
    result = runner.invoke(
        app,
        [
            "simulate",
            "--participants",
            "6",
            "--seed",
            "3",
            "--out",
            str(folder),
            "--study",
            str(pairs),
        ],
    )
    assert result.exit_code == 0, result.output
    assert len(list(folder.glob("*.jsonl"))) == 6
    return folder


@pytest.fixture(scope="module")
def analysed(study, tmp_path_factory) -> tuple[Path, object]:
    out = tmp_path_factory.mktemp("analysis")
    result = runner.invoke(app, ["analyze", str(study), "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out, result


def test_tables_have_the_expected_rows_and_columns(study, analysed):
    out, _ = analysed
    events = log_events(study)
    for table in TABLES:
        assert (out / "tables" / f"{table}.csv").stat().st_size > 0
    columns, people = read_csv(out / "tables" / "participants.csv")
    assert len(people) == 6
    for column in (
        "participant",
        "condition",
        "final_performance",
        "n_demonstrations",
        "teaching_efficiency",
        "early_teaching_efficiency",
        "action_initial_accuracy",
        "goal_final_certainty",
        "action_time_s",
        "q1",
        "q4",
        "q4_reversed",
        "reached_threshold",
        "voluntary_continuation",
        "invalid_demonstrations",
    ):
        assert column in columns
    assert sorted(p["condition"] for p in people) == ["ef"] * 3 + ["nf"] * 3
    for person in people:
        records = events[person["participant"]]
        learned = [e for e in records if e["type"] == "learned"]
        assert int(person["sets"]) == len(learned)
        assert int(person["n_demonstrations"]) == learned[-1]["demonstrations"]
        assert float(person["final_performance"]) == pytest.approx(100 * learned[-1]["performance"])
        assert float(person["teaching_efficiency"]) == pytest.approx(
            100 * learned[-1]["performance"] / learned[-1]["demonstrations"]
        )
        assert int(person["q4"]) + int(person["q4_reversed"]) == 8
        final_action = [
            e for e in records if e["type"] == "predict_action" and e["phase"] == "final"
        ]
        assert int(person["action_final_accuracy"]) == sum(e["correct"] for e in final_action)
    _, predictions = read_csv(out / "tables" / "predictions.csv")
    assert len(predictions) == 6 * 20
    _, sets = read_csv(out / "tables" / "sets.csv")
    assert len(sets) == sum(int(p["sets"]) for p in people)
    _, demos = read_csv(out / "tables" / "demonstrations.csv")
    assert len(demos) == sum(
        1 for records in events.values() for e in records if e["type"] == "demo_end"
    )
    _, event_rows = read_csv(out / "tables" / "events.csv")
    assert len(event_rows) == sum(len(r) for r in events.values())
    _, mwu = read_csv(out / "tables" / "mann_whitney.csv")
    assert {
        "final_performance",
        "n_demonstrations",
        "teaching_efficiency",
        "early_teaching_efficiency",
        "goal_initial_accuracy",
        "action_final_certainty",
        "goal_time_s",
        "q4",
    } <= {r["metric"] for r in mwu}
    assert all(r["n_ef"] == "3" and r["n_nf"] == "3" for r in mwu)
    _, wil = read_csv(out / "tables" / "wilcoxon.csv")
    assert [(r["condition"], r["metric"]) for r in wil] == [
        ("ef", "action_accuracy"),
        ("ef", "goal_accuracy"),
        ("nf", "action_accuracy"),
        ("nf", "goal_accuracy"),
    ]
    _, sessions = read_csv(out / "tables" / "sessions.csv")
    assert len(sessions) == 6 and all(s["included"] == "TRUE" for s in sessions)


def test_data_dictionary_describes_every_column(analysed):
    out, _ = analysed
    _, entries = read_csv(out / "tables" / "data_dictionary.csv")
    documented = {
        (e["file"], e["column"])
        for e in entries
        if e["description"] and e["description"] != "(undocumented)"
    }
    for table in TABLES:
        columns, _ = read_csv(out / "tables" / f"{table}.csv")
        for column in columns:
            assert (f"{table}.csv", column) in documented, (table, column)
    assert (out / "tables" / "data_dictionary.md").read_text().count("## ") == len(TABLES)


def test_figures_are_valid_png_and_svg(analysed):
    out, _ = analysed
    for name in FIGURES:
        png = out / "figures" / f"{name}.png"
        data = png.read_bytes()
        assert data[:8] == PNG_SIGNATURE and len(data) > 1000
        image = matplotlib.image.imread(png)
        assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
        assert image.std() > 0  # not a blank canvas
        svg = (out / "figures" / f"{name}.svg").read_text(encoding="utf-8")
        assert svg.lstrip().startswith("<?xml") and "<svg" in svg


def test_figures_drawn_in_parallel_are_the_sequential_figures(study, analysed, tmp_path):
    # analyze draws its figures in forked processes (--jobs 0: one per CPU); --jobs 1 draws
    # them one after the other in its own process: the same bytes either way
    out, _ = analysed
    result = runner.invoke(app, ["analyze", str(study), "--out", str(tmp_path), "--jobs", "1"])
    assert result.exit_code == 0, result.output
    for name in FIGURES:
        for suffix in (".png", ".svg"):
            assert (tmp_path / "figures" / f"{name}{suffix}").read_bytes() == (
                out / "figures" / f"{name}{suffix}"
            ).read_bytes(), name + suffix


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the figure process needs fork")
def test_analyze_draws_its_figures_without_loading_matplotlib_itself(study, tmp_path):
    # a process forked before the logs are read imports matplotlib and draws the figures
    code = (
        "import sys\nfrom lfdtui.cli.main import main\ntry:\n    main(sys.argv[1:])\n"
        "except SystemExit:\n    pass\nprint('matplotlib' in sys.modules)"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, "analyze", str(study), "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        check=True,
    )
    assert done.stdout.strip().splitlines()[-1] == "False"
    assert len(list((tmp_path / "figures").glob("*.png"))) == len(FIGURES)


def test_report_links_every_table_and_figure_and_no_absolute_path(study, analysed):
    out, result = analysed
    report = (out / "report.md").read_text(encoding="utf-8")
    for table in TABLES:
        assert f"(tables/{table}.csv)" in report
    assert "(tables/data_dictionary.csv)" in report
    for name in FIGURES:
        assert f"(figures/{name}.png)" in report and f"(figures/{name}.svg)" in report
    for linked in [
        line.split("](")[1].split(")")[0] for line in report.splitlines() if "](" in line
    ]:
        assert (out / linked).exists(), linked
    for path in [
        out / "report.md",
        *sorted((out / "tables").iterdir()),
        *sorted((out / "figures").glob("*.svg")),
    ]:
        text = path.read_text(encoding="utf-8")
        assert str(study) not in text and str(out) not in text, path
    assert "Mann-Whitney" in result.output and "Wilcoxon" in result.output


def test_one_condition_gives_descriptives_and_a_note(tmp_path):
    sessions = tmp_path / "ef_only"
    result = runner.invoke(
        app,
        [
            "simulate",
            "--participants",
            "2",
            "--condition",
            "ef",
            "--seed",
            "5",
            "--out",
            str(sessions),
        ],
    )
    assert result.exit_code == 0, result.output
    out = tmp_path / "analysis"
    result = runner.invoke(app, ["analyze", str(sessions), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "only one condition" in result.output
    _, mwu = read_csv(out / "tables" / "mann_whitney.csv")
    assert all(r["p"] == "" and r["note"] for r in mwu)
    assert all(
        r["n_ef"] == "2" and r["median_ef"] != "" for r in mwu if r["metric"] == "final_performance"
    )
    _, desc = read_csv(out / "tables" / "descriptives.csv")
    assert {r["condition"] for r in desc} == {"ef", "all"}
    assert "only one condition" in (out / "report.md").read_text()
    assert (out / "figures" / "fig5_performance.png").stat().st_size > 0


def test_garbled_and_incomplete_logs_are_reported_and_left_out(study, tmp_path):
    folder = tmp_path / "mixed"
    shutil.copytree(study, folder)
    logs = sorted(folder.glob("*.jsonl"))
    garbled = folder / "garbled.jsonl"
    lines = logs[0].read_text(encoding="utf-8").splitlines()
    lines[3] = lines[3][: len(lines[3]) // 2]  # a broken line 4
    garbled.write_text("\n".join(lines) + "\n", encoding="utf-8")
    ledger = Ledger(folder)  # each log with the ledger record its session had
    ledger.assign(json.loads(lines[0])["participant"], "ef", log_name=garbled.name)
    # an incomplete session: a copy of another log under a new id, cut off after 60 lines
    lines = logs[1].read_text(encoding="utf-8").splitlines()
    header = json.loads(lines[0])
    header["participant"] = "cut-off-01"
    ledger.assign("cut-off-01", header["condition"], log_name="cut.jsonl")
    (folder / "cut.jsonl").write_text(
        "\n".join([json.dumps(header)] + lines[1:60]) + "\n", encoding="utf-8"
    )
    rechain_log(folder / "cut.jsonl")  # its chain made whole again: only the cut remains
    follow_in_ledger(folder / "cut.jsonl")  # and its head, as a kill leaves it
    declined = LogBuilder("said-no-01", "ef")  # an old (schema 1) log: a folder of its own
    declined.preamble(consent=False)
    (folder / "old").mkdir()
    declined.write(folder / "old", "declined.jsonl")
    out = tmp_path / "analysis"
    result = runner.invoke(app, ["analyze", str(folder), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "garbled.jsonl" in result.output and "not valid JSON" in result.output
    assert "declined consent (not analysed): said-no-01" in result.output
    assert "cut.jsonl" in result.output and "--include-incomplete" in result.output
    _, people = read_csv(out / "tables" / "participants.csv")
    assert len(people) == 6 and "cut-off-01" not in {p["participant"] for p in people}
    _, sessions = read_csv(out / "tables" / "sessions.csv")
    status = {s["file"]: (s["status"], s["included"]) for s in sessions}
    assert status["garbled.jsonl"] == ("invalid", "FALSE")
    assert status["cut.jsonl"] == ("incomplete", "FALSE")
    assert status["declined.jsonl"] == ("declined", "FALSE")
    report = (out / "report.md").read_text()
    assert "garbled.jsonl" in report and "line 4" in report and "cut.jsonl" in report
    assert "### Declined consent" in report and "said-no-01" in report
    # --strict turns an invalid log into exit status 1; --include-incomplete takes the cut one in
    result = runner.invoke(
        app,
        [
            "analyze",
            str(folder),
            "--out",
            str(out),
            "--strict",
            "--include-incomplete",
            "--no-figures",
        ],
    )
    assert result.exit_code == 1, result.output
    _, people = read_csv(out / "tables" / "participants.csv")
    assert "cut-off-01" in {p["participant"] for p in people}


def test_no_logs_is_a_one_line_error(tmp_path):
    result = runner.invoke(app, ["analyze", str(tmp_path), "--out", str(tmp_path / "a")])
    assert result.exit_code == 2
    assert "no session logs" in result.output


def test_only_bad_logs_exit_1_with_the_reasons(tmp_path):
    (tmp_path / "x.jsonl").write_text('{"type": "header"}\nnot json\n')
    result = runner.invoke(app, ["analyze", str(tmp_path), "--out", str(tmp_path / "a")])
    assert result.exit_code == 1
    assert "x.jsonl" in result.output and "no participant could be analysed" in result.output
    assert (tmp_path / "a" / "report.md").exists()


def test_the_analysis_layer_does_not_import_textual():
    code = (
        "import sys, lfdtui.analysis.metrics, lfdtui.analysis.stats, lfdtui.analysis.exports, "
        "lfdtui.analysis.figures, lfdtui.analysis.report, lfdtui.cli.analyze_cmd; "
        "sys.exit('textual' in sys.modules)"
    )
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_the_analysis_imports_no_scipy():
    code = (
        "import sys; import lfdtui.cli.analyze_cmd, lfdtui.analysis.stats, "
        "lfdtui.analysis.exports, lfdtui.analysis.report, lfdtui.analysis.figures; "
        "print(sorted(m for m in sys.modules if m == 'scipy' or m.startswith('scipy.')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
