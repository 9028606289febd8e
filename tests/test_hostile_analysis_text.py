"""Hostile text in analysis inputs and outputs is contained (a probe found: `analyze --out` and
`power --out` paths printed as rich markup (a "[/]" crashed, an OSC reached the terminal); a
survey label's `$\\cmd$` crashed the figures as mathtext and an ESC (or U+FFFE) made the SVG
ill-formed; a label reached data_dictionary.md as HTML and a link; a log's survey id reached
the CSV header row as a formula; `population check` printed its file name raw; a power
folder's bad result files or missing power-run.json gave tracebacks in `population
calibrate`)."""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys
import xml.dom.minidom
from pathlib import Path

import pytest

from helpers import SMALL_STUDY
from lfdtui.analysis.exports import write_csv, write_data_dictionary

OSC = "\x1b]0;pwned\x07"
MARKUP = "[/] [link=https://evil.example]x[/link]"
LABEL = "Robot $\\undefinedcmd$ <img src=x onerror=alert(1)> [click](https://evil.example) \ufffe"
"""A survey label a study file may hold (a study refuses terminal controls in its texts, not
U+FFFE, which XML refuses)."""
OSC_SHOWN = r"\x1b]0;pwned\x07"
"""`OSC` as lfdtui prints it: each control character as its Python escape, in plain text."""
LABEL_IN_MARKDOWN = (
    r"Robot $\\undefinedcmd$ &lt;img src=x onerror=alert(1)&gt; "
    r"\[click\](https://evil.example) \\ufffe"
)
"""`LABEL` as a Markdown table cell: a backslash, HTML, a link's brackets all literal text."""
CONTROL = re.compile("[\x00-\x09\x0b-\x1f\x7f-\x9f]")


def lfdtui(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "lfdtui", *args],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "COLUMNS": "2000"},
    )


def _ok(result: subprocess.CompletedProcess) -> None:
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Traceback" not in result.stderr
    assert not CONTROL.search(result.stdout + result.stderr)


def _one_error_line(result: subprocess.CompletedProcess) -> str:
    assert result.returncode == 2, result.stdout + result.stderr
    assert "Traceback" not in result.stderr and len(result.stderr.splitlines()) == 1
    return result.stderr.strip()


@pytest.fixture(scope="module")
def sessions(tmp_path_factory) -> Path:
    """Two simulated sessions of the default study whose first survey item's label is hostile."""
    folder = tmp_path_factory.mktemp("hostile-label")
    shown = lfdtui("study", "show", "--toml")
    assert shown.returncode == 0, shown.stderr
    toml_label = LABEL.replace("\\", "\\\\").replace("\ufffe", "\\ufffe")
    text = shown.stdout.replace('label = "Robot Satisfaction"', f'label = "{toml_label}"', 1)
    assert toml_label in text
    study = folder / "study.toml"
    study.write_text(text, encoding="utf-8")
    result = lfdtui(
        "simulate",
        "--participants",
        "2",
        "--seed",
        "1",
        "--study",
        str(study),
        "--out",
        str(folder / "sessions"),
    )
    assert result.returncode == 0, result.stderr
    return folder / "sessions"


@pytest.fixture(scope="module")
def analysis(sessions, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("analysis") / "out"
    _ok(lfdtui("analyze", str(sessions), "--include-simulated", "--jobs", "1", "--out", str(out)))
    return out


def test_analyze_prints_a_hostile_out_path_escaped(sessions, tmp_path):
    out = tmp_path / f"an{MARKUP}{OSC}"
    result = lfdtui(
        "analyze", str(sessions), "--include-simulated", "--no-figures", "--out", str(out)
    )
    _ok(result)
    shown = str(out).replace(OSC, OSC_SHOWN)
    assert f"wrote {shown}/report.md, 11 tables in {shown}/tables" in result.stdout.splitlines()
    assert (out / "report.md").exists()


def test_a_hostile_survey_label_is_drawn_as_text_and_the_svg_is_well_formed(analysis):
    svg = analysis / "figures" / "fig9_survey.svg"
    xml.dom.minidom.parse(str(svg))
    text = svg.read_text(encoding="utf-8")
    assert not CONTROL.search(text.replace("\n", ""))
    assert "Q1 Robot $\\undefinedcmd$ &lt;img src=x onerror=alert(1)&gt;" in text
    assert "\\ufffe" in text


def test_a_hostile_survey_label_is_plain_text_in_the_data_dictionary(analysis):
    lines = (analysis / "tables" / "data_dictionary.md").read_text(encoding="utf-8").splitlines()
    (q1,) = [line for line in lines if line.startswith("| `q1` | integer |")]
    assert f"survey item ({LABEL_IN_MARKDOWN})" in q1
    assert "<img" not in q1 and not re.search(r"(?<!\\)\]\(https", q1) and "\x1b" not in q1


def test_the_data_dictionary_escapes_every_cell(tmp_path):
    columns = {
        "participants": [(f"q`{OSC}|", "integer", "<b>1-7</b>", f"[a](https://e) {OSC} | x")]
    }
    write_data_dictionary(tmp_path, columns, ["participants"])
    lines = (tmp_path / "data_dictionary.md").read_text(encoding="utf-8").splitlines()
    assert (
        r"| `q\`\\x1b\]0;pwned\\x07\|` | integer | &lt;b&gt;1-7&lt;/b&gt; | "
        r"\[a\](https://e) \\x1b\]0;pwned\\x07 \| x |"
    ) in lines
    (row,) = [line for line in lines if line.startswith("| `q")]
    assert "<b>" not in row and "\x1b" not in row and "\\x1b" in row
    assert not re.search(r"(?<!\\)\]\(", row)  # no live link
    assert len(re.findall(r"(?<!\\)\|", row)) == 5  # four cells, no more


def test_a_hostile_column_name_is_a_text_cell_in_the_csv_header(tmp_path):
    hostile = f'=HYPERLINK("x"){OSC}'
    path = tmp_path / "t.csv"
    write_csv(path, [{"participant": "P01", hostile: 4}], ["participant", hostile])
    assert (
        path.read_text(encoding="utf-8").splitlines()[0]
        == f'participant,"\'=HYPERLINK(""x""){OSC_SHOWN}"'
    )


def test_the_usual_column_names_are_unchanged_in_the_csv_header(analysis):
    with open(analysis / "tables" / "participants.csv", newline="", encoding="utf-8") as handle:
        header = next(csv.reader(handle))
    assert {"participant", "q1", "action_final_time_s", "final_performance"} <= set(header)
    raw = (analysis / "tables" / "participants.csv").read_text(encoding="utf-8").splitlines()[0]
    assert raw == ",".join(header)  # no cell quoted or prefixed
    assert all(re.fullmatch(r"[a-z][a-z0-9_]*", name) for name in header), header


def test_population_check_prints_a_hostile_file_name_escaped(tmp_path):
    path = tmp_path / f"p{OSC}[link=https:evil.example]x.toml"
    path.write_text('[population]\nname = "x"\n', encoding="utf-8")
    result = lfdtui("population", "check", str(path))
    _ok(result)
    assert result.stdout.splitlines()[0].startswith(
        f"{str(path).replace(OSC, OSC_SHOWN)}: ok: population 'x', "
    )


@pytest.fixture()
def power_folder(tmp_path) -> Path:
    """A power folder with two n = 13 study results of teacher adaptive that lack everything."""
    studies = tmp_path / "pw" / "studies" / "adaptive" / "n013"
    studies.mkdir(parents=True)
    for i in (1, 2):
        (studies / f"study-000{i}.json").write_text('{"version": 1}\n', encoding="utf-8")
    return tmp_path / "pw"


def test_calibrate_from_power_without_a_run_description_is_an_error(power_folder):
    line = _one_error_line(lfdtui("population", "calibrate", "--from-power", str(power_folder)))
    assert line == f"error: {power_folder / 'power-run.json'}: cannot read the run description"


def test_calibrate_from_power_names_a_result_file_without_participants(power_folder):
    (power_folder / "power-run.json").write_text('{"population": "x"}', encoding="utf-8")
    line = _one_error_line(lfdtui("population", "calibrate", "--from-power", str(power_folder)))
    first = power_folder / "studies" / "adaptive" / "n013" / "study-0001.json"
    assert line == f"error: {first}: not a power study result: no 'participants' list"


def test_calibrate_from_power_names_a_bad_test_record(power_folder):
    (power_folder / "power-run.json").write_text('{"population": "x"}', encoding="utf-8")
    first = power_folder / "studies" / "adaptive" / "n013" / "study-0001.json"
    first.write_text(
        json.dumps(
            {
                "version": 1,
                "participants": [{"condition": "ef"}],
                "tests": [{"test": "mann_whitney", "metric": "m", "p": "low"}],
            }
        )
    )
    line = _one_error_line(lfdtui("population", "calibrate", "--from-power", str(power_folder)))
    assert line == (
        f"error: {first}: not a power study result: tests[0]: not a record with "
        "'test', 'metric' and a number 'p'"
    )


def test_power_prints_a_hostile_out_path_escaped(tmp_path):
    """A resumed run whose one study is already finished: nothing is simulated, both lines
    naming the folder are printed."""
    study = tmp_path / "small.toml"
    study.write_text(SMALL_STUDY, encoding="utf-8")
    out = tmp_path / f"power{MARKUP}{OSC}"
    result_file = out / "studies" / "null" / "n003" / "study-0000.json"
    result_file.parent.mkdir(parents=True)
    result_file.write_text(
        json.dumps(
            {
                "version": 1,
                "teacher": "null",
                "n": 3,
                "study": 0,
                "seed": 3,
                "participants": [],
                "tests": [
                    {
                        "test": "mann_whitney",
                        "metric": "n_demonstrations",
                        "condition": "ef_vs_nf",
                        "p": 0.5,
                    }
                ],
            }
        ),
        encoding="utf-8",
    )
    result = lfdtui(
        "power",
        "--n",
        "3",
        "--studies",
        "1",
        "--teacher",
        "null",
        "--seed",
        "3",
        "--study",
        str(study),
        "--out",
        str(out),
        "--jobs",
        "1",
    )
    _ok(result)
    shown = str(out).replace(OSC, OSC_SHOWN)
    lines = result.stderr.splitlines()
    assert f"resuming: 1 of 1 studies already finished in {shown}" in lines
    assert (
        f"wrote {shown}/power.csv, {shown}/power.md, {shown}/power_curve.png, "
        f"{shown}/power_curve.svg"
    ) in lines
